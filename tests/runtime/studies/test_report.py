"""The HTML run report: self-contained, complete, and it renders in a real browser."""

import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from zenform.cli.main import app

runner = CliRunner()
PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"
URL_ATTRS = {"src", "href", "srcset", "action", "data", "poster", "xlink:href", "formaction", "background",
             "cite", "longdesc", "manifest", "ping", "icon"}


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


class Resources(HTMLParser):
    """Every tag and every URL-bearing attribute of a page."""

    def __init__(self):
        super().__init__()
        self.tags, self.urls, self.images = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for name, value in attrs:
            if name in URL_ATTRS or name.startswith("on"):
                self.urls.append((tag, name, value or ""))
            if tag == "img" and name == "src":
                self.images.append(value or "")


def assert_self_contained(page: str) -> Resources:
    parser = Resources()
    parser.feed(page)
    for tag, name, value in parser.urls:
        assert not name.startswith("on"), f"event handler {name} on <{tag}>"
        assert value.startswith("data:image/png;base64,") or (name == "href" and value.startswith("#")), \
            f"<{tag} {name}={value[:60]!r}> points outside the page"
    assert not {"script", "link", "iframe", "object", "embed", "base", "video", "audio", "source"} & set(parser.tags)
    without_data = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", page)
    for needle in ("http:", "https:", "//", "url(", "@import", "@font-face"):
        assert needle not in without_data, f"{needle!r} in the page"
    return parser


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from tests.conftest import short_sim_run

    return short_sim_run(tmp_path_factory, "report", 0.3)     # no figures: the report must redraw them


@pytest.fixture(scope="module")
def report_page(run_dir):
    r = invoke("report", run_dir)
    assert r.exit_code == 0, r.output
    return run_dir / "report.html"


def test_run_report_is_complete_and_self_contained(run_dir, report_page):
    from zenform.runtime.studies.paper_table import PAPER_TABLE4, ROW_NAMES

    page = report_page.read_text()
    parser = assert_self_contained(page)
    assert len(parser.images) == 5                       # Figures 2-6, redrawn for the report
    assert sorted(p.name for p in (run_dir / "figures").glob("*.png"))[0] == "fig2_trajectories.png"
    from html import escape

    for name in ROW_NAMES.values():                      # Table 4 beside the paper's fixed-time column
        assert escape(name) in page
    assert f"{PAPER_TABLE4['triggers_per_follower'][0]:,}" in page
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert f"{metrics['triggers_total']:,}" in page
    for key in json.loads((run_dir / "traffic.json").read_text()):
        assert key in page or key == "ratio_to_periodic"  # the same number as event_to_periodic_ratio
    for key in ("eps_x", "k9", "phases_deg", "adjacency"):  # the resolved scenario
        assert key in page


def test_run_report_sets_the_papers_count_beside_the_count_per_follower(run_dir, report_page):
    from html import escape

    from zenform.runtime.studies.paper_table import UNIT_NOTE, per_follower_text

    page = report_page.read_text()
    metrics = json.loads((run_dir / "metrics.json").read_text())
    row = page[page.index(escape("Triggering events per follower")):]
    row = row[:row.index("</tr>")]
    assert escape(per_follower_text(metrics)) in row and ">1,265<" in row
    assert escape(UNIT_NOTE) in page


def _section_order(page: str, anchor: str) -> list[str]:
    return [name for _, name in sorted((page.index(f'id="{anchor}-{name}"'), name)
                                       for name in ("metrics", "traffic", "figures", "scenario"))]


def test_run_report_leads_with_the_results(run_dir, report_page):
    page = report_page.read_text()
    # metrics, traffic and figures first; the resolved scenario's fourteen tables after them
    assert _section_order(page, "run-run") == ["metrics", "traffic", "figures", "scenario"]
    assert page.index('id="run-run-metrics"') < page.index("<h4>[controller]</h4>")
    start = page.index('id="run-run-traffic"')
    traffic = re.sub(r"<[^>]+>", " ", page[start:page.index("<h3", start + 1)])
    assert "state_messages_sent" in traffic and "event_to_periodic_ratio" in traffic
    assert not set("{}[]") & set(traffic), traffic                # no dict or list strings
    assert "ratio_to_periodic" not in traffic.replace("event_to_periodic_ratio", "")
    assert "paper (Table 4)" in page                              # the paper's own scenario


def test_report_of_another_scenario_has_no_table4_columns(tmp_path):
    out = tmp_path / "ring6"
    r = invoke("sim", PAPER.parent / "ring6.toml", "--set", "time.duration=0.1", "--no-figures", "--out", out)
    assert r.exit_code == 0, r.output
    r = invoke("report", out)
    assert r.exit_code == 0, r.output
    page = (out / "report.html").read_text()
    assert "paper (Table 4)" not in page and "Table 4" not in page and "this run / paper" not in page
    assert "Total triggering events" in page and "<h3 id=\"run-ring6-metrics\">Metrics</h3>" in page
    assert _section_order(page, "run-ring6") == ["metrics", "traffic", "figures", "scenario"]
    assert "8 directed links; leader heard by 0, 3" in page

    # a compare folder of this scenario: both laws side by side, without the paper's columns
    from zenform.cli.sim import table4

    cmp = tmp_path / "cmp"
    metrics = json.loads((out / "metrics.json").read_text())
    for law in ("fixed_time", "finite_time"):
        shutil.copytree(out, cmp / law, ignore=shutil.ignore_patterns("report.html"))
    (cmp / "table4.md").write_text(table4(metrics, metrics) + "\n")
    r = invoke("report", cmp)
    assert r.exit_code == 0, r.output
    page = (cmp / "report.html").read_text()
    assert "fixed-time (ours)" in page and "(paper)" not in page and "Table 4" not in page


def test_compare_and_sweep_folders(tmp_path):
    from zenform.runtime.studies.sweep import plot_sweep, run_point, write_table

    r = invoke("compare", PAPER, "--set", "time.duration=0.2", "--out", tmp_path / "cmp")
    assert r.exit_code == 0, r.output
    r = invoke("report", tmp_path / "cmp", "--out", tmp_path / "cmp.html")
    assert r.exit_code == 0, r.output
    page = (tmp_path / "cmp.html").read_text()
    parser = assert_self_contained(page)
    assert len(parser.images) == 1 + 2 * 5               # Figure 7 and both runs' figures
    assert "finite-time comparator" in page and "Run finite_time" in page and "Run fixed_time" in page
    assert "fixed-time (paper)" in page and "paper (Table 4)" in page   # the paper's scenario

    sweep = tmp_path / "sweep"
    sweep.mkdir()
    rows = [run_point(str(PAPER), ["time.duration=0.1"], {"values": {"controller.gamma": g}, "seed": 0}, 0.01)
            for g in ("0.1", "0.2")]
    write_table(sweep, rows, ["controller.gamma"])
    plot_sweep(sweep / "sweep.png", rows, ["controller.gamma"])
    r = invoke("report", sweep)
    assert r.exit_code == 0, r.output
    page = (sweep / "report.html").read_text()
    parser = assert_self_contained(page)
    assert len(parser.images) == 1 and "controller.gamma" in page and "every run (2 rows" in page


def test_report_refuses_a_folder_that_holds_no_run(tmp_path):
    r = invoke("report", tmp_path)
    assert r.exit_code == 2 and "not a run directory" in r.output


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.mark.skipif(_chromium() is None, reason="no chromium binary installed (Debian: apt-get install chromium)")
def test_report_renders_in_headless_chromium(report_page, tmp_path):
    import matplotlib.image

    shot = tmp_path / "report.png"
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-extensions",
           f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}", "--window-size=1200,3000",
           report_page.resolve().as_uri()]
    # 60 s: a cold chromium start on a loaded CI machine; it takes about 1 s here
    subprocess.run(cmd, capture_output=True, timeout=60, check=False)
    assert shot.exists(), "chromium wrote no screenshot"
    img = matplotlib.image.imread(shot)
    assert img.shape[:2] == (3000, 1200)
    rgb = img[..., :3]
    ink = np.mean(np.any(rgb < 0.9, axis=-1))            # share of pixels that are not near-white
    colours = len(np.unique((rgb[::7, ::7] * 255).astype(np.uint8).reshape(-1, 3), axis=0))
    # text, tables and at least one figure: several % ink and many distinct colours; a blank or
    # error page has under 1% ink and a handful of colours
    assert ink > 0.03 and colours > 200, (ink, colours)
