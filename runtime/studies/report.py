"""A run report: one self-contained HTML page for a run directory, a compare or a sweep folder.

The page holds everything it shows: figures as base64 PNG ``data:`` URIs and an inline style
sheet, with no script, web font, link or remote image. So it opens the same offline.
``build_report`` renders a run directory (the run in brief, the metrics, Table 4 where the
scenario compares with the paper, the traffic and faults, the figures, the resolved
scenario), a ``zenform compare`` folder or a ``zenform sweep`` folder. docs/runtime.md,
"Watching and reading runs".
"""

from __future__ import annotations

import base64
import csv
import os
import tempfile
from collections.abc import Collection
from datetime import UTC, datetime
from html import escape
from pathlib import Path

from zenform.agents.scenario import scenario_from_dict
from zenform.runtime.figures.draw import write_figures
from zenform.runtime.results.metrics import Presentation, presentation
from zenform.runtime.results.rundir import RunDirError, atomic_write_bytes, load_manifest_and_result
from zenform.runtime.results.show import (
    Table,
    fault_tables,
    fmt_value,
    oriented,
    read_json,
    summary_table,
    traffic_tables,
)
from zenform.runtime.studies.paper_table import (
    LAW_LABELS,
    UNIT_NOTE,
    compares_with_paper,
    paper_column,
    row_names,
    row_value,
    table4_rows,
)

FIGURE_CAPTIONS = {
    "fig2_trajectories.png": "Figure 2: paths of the leader and the followers, the formation at three instants",
    "fig3_errors.png": "Figure 3: formation errors x_i - x_0 - sigma_i per axis",
    "fig4_disturbance_errors.png": "Figure 4: lumped-disturbance estimation errors W - W_hat",
    "fig5_control.png": "Figure 5: control inputs u_i",
    "fig6_triggers.png": "Figure 6: event-triggering instants and intervals",
    "fig7_comparison.png": "Figure 7: formation-error norms, fixed-time law against the finite-time comparator",
    "sweep.png": "The sweep's metrics over the grid",
}

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2em auto;
       max-width: 1100px; padding: 0 1em; color: #1d1d1f; line-height: 1.4; }
h1 { font-size: 1.7em; margin-bottom: 0.2em; } h2 { margin-top: 1.8em; border-bottom: 1px solid #ccc; }
h3 { margin-top: 1.4em; } .sub { color: #555; margin-top: 0; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.92em; }
th, td { border: 1px solid #d0d0d0; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f2f5; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.hl td { background: #fff8e0; }
code, .mono { font-family: ui-monospace, SFMono-Regular, Menlo, Consolas, monospace; font-size: 0.9em; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; border: 1px solid #e0e0e0; }
figcaption { color: #444; font-size: 0.9em; margin-top: 0.3em; }
.badge { display: inline-block; padding: 0.05em 0.5em; border-radius: 0.6em; font-size: 0.85em; }
.ok { background: #dff3e3; color: #17692c; } .bad { background: #fbe3e3; color: #8a1c1c; }
nav ul { columns: 2; } .grid { display: grid; grid-template-columns: repeat(auto-fit, minmax(300px, 1fr)); gap: 0 2em; }
.tables { display: flex; flex-wrap: wrap; gap: 0 2em; align-items: flex-start; }
.tables h4 { margin: 0.8em 0 0; }
details { margin: 0.5em 0 1em; } summary { cursor: pointer; color: #0b57a3; }
table.matrix { margin: 0; font-size: 0.95em; } table.matrix td { border: none; padding: 0 0.4em; }
"""
LONG_TABLE = 24                            # rows beyond which a traffic table starts folded


# ----------------------------------------------------------------------------- small pieces

def _cell(v) -> str:
    num = isinstance(v, (int, float)) and not isinstance(v, bool)
    return f'<td class="num">{escape(fmt_value(v))}</td>' if num else f"<td>{escape(fmt_value(v))}</td>"


def _table(header: list[str] | None, rows: list[list], highlight: Collection[int] = frozenset()) -> str:
    head = "".join(f"<th>{escape(str(h))}</th>" for h in header or ())
    body = "".join(f'<tr{" class=hl" if r in highlight else ""}>' + "".join(_cell(v) for v in row) + "</tr>"
                   for r, row in enumerate(rows))
    thead = f"<thead><tr>{head}</tr></thead>" if header else ""
    return f"<table>{thead}<tbody>{body}</tbody></table>"


def _kv_table(d: dict) -> str:
    return _table(["key", "value"], [[k, v] for k, v in d.items()])


def _tables_html(tables: list[Table], level: str) -> str:
    """``runtime/show`` tables, each under its own small heading; key/value ones without a header row."""
    out = []
    for t in map(oriented, tables):
        kv = t.header in (("key", "value"), ("field", "value"), ("metric", "value"))   # a header saying nothing
        table = _table(None if kv else list(t.header), [list(r) for r in t.rows])
        if len(t.rows) > LONG_TABLE:       # per link of a large swarm: there, but folded
            table = f"<details><summary>{len(t.rows)} rows</summary>{table}</details>"
        out.append(f"<div><{level}>{escape(t.title)}</{level}>{table}</div>")
    return f'<div class="tables">{"".join(out)}</div>'


def _png(path: Path, caption: str | None = None) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    caption = caption or FIGURE_CAPTIONS.get(path.name, path.name)
    return (f'<figure><img alt="{escape(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{escape(caption)}</figcaption></figure>")


def markdown_table(text: str) -> tuple[list[str], list[list[str]]]:
    """The first pipe table of a markdown text: (header, rows)."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("|")]
    cells = [[c.strip().replace("\\|", "|") for c in ln.strip("|").split("|")] for ln in lines]
    cells = [c for c in cells if not all(set(x) <= set("-: ") for x in c)]
    return (cells[0], cells[1:]) if cells else ([], [])


def _md_table_html(path: Path, drop: str | None = None) -> str:
    """A markdown file's table; ``drop``: leave out the columns whose header contains it."""
    header, rows = markdown_table(path.read_text())
    if not header:
        return f"<pre>{escape(path.read_text())}</pre>"
    keep = [i for i, h in enumerate(header) if drop is None or drop not in h]
    return _table([header[i] for i in keep], [[r[i] for i in keep if i < len(r)] for r in rows])


def _anchor(prefix: str, name: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in f"{prefix}-{name}").strip("-").lower()


# ----------------------------------------------------------------------------- sections

def is_matrix(v) -> bool:
    """A list of at least two equal-length lists of scalars (an adjacency, the positions)."""
    return (isinstance(v, list) and len(v) > 1 and all(isinstance(r, list) and r for r in v)
            and len({len(r) for r in v}) == 1 and not any(isinstance(x, (list, dict)) for r in v for x in r))


def _matrix_html(rows: list[list]) -> str:
    """A matrix as rows and columns, its numbers right-aligned in columns."""
    body = "".join("<tr>" + "".join(_cell(x) for x in r) + "</tr>" for r in rows)
    return f'<table class="matrix"><tbody>{body}</tbody></table>'


def _settings_table(d: dict) -> str:
    """A key/value table of scenario settings, each matrix as a matrix (not one flat list)."""
    rows = "".join(f"<tr><td>{escape(str(k))}</td>" + (f"<td>{_matrix_html(v)}</td>" if is_matrix(v) else _cell(v))
                   + "</tr>" for k, v in d.items())
    return f"<table><thead><tr><th>key</th><th>value</th></tr></thead><tbody>{rows}</tbody></table>"


def _scenario_html(resolved: dict) -> str:
    top = {k: v for k, v in resolved.items() if not isinstance(v, dict)}
    parts = [_settings_table(top)] if top else []
    tables = [f"<div><h4>[{escape(name)}]</h4>{_settings_table(section)}</div>"
              for name, section in resolved.items() if isinstance(section, dict)]
    parts.append(f'<div class="grid">{"".join(tables)}</div>')
    return "".join(parts)


def _law(manifest: dict) -> str:
    return ((manifest.get("scenario") or {}).get("controller") or {}).get("law") or "fixed_time"


def _table4_html(metrics: dict, law: str) -> str:
    label = LAW_LABELS[paper_column(law)]
    return (f"<p>The paper's Table 4, column <b>{escape(label)}</b> (the run's "
            f"<code>controller.law = {escape(law)}</code>). {escape(UNIT_NOTE)}</p>"
            + _table(["metric", "this run", "paper (Table 4)", "this run / paper"], table4_rows(metrics, law)))


def _metrics_html(metrics: dict, manifest: dict) -> str:
    """The headline metrics (beside Table 4 for the paper's scenario only), then every metric."""
    if compares_with_paper(manifest):
        head = _table4_html(metrics, _law(manifest))
    else:
        names = row_names(_presentation(manifest).unit("error"))
        head = _table(["metric", "this run"], [[name, row_value(metrics, key)] for key, name in names.items()])
    return head + "<details><summary>all metrics</summary>" + _kv_table(metrics) + "</details>"


def _presentation(manifest: dict) -> Presentation:
    """The units and title the run's law declares (none if its scenario cannot be read)."""
    resolved = manifest.get("scenario")
    if not isinstance(resolved, dict):
        return Presentation()
    try:
        return presentation(scenario_from_dict(resolved, source="manifest.json"))
    except (ValueError, TypeError, KeyError):
        return Presentation()


def _subtitle(folder: Path, is_run: bool) -> str:
    """The law's title, when every run on the page declares the same one; else nothing."""
    runs = [folder] if is_run else _run_dirs(folder)
    titles = {_presentation(read_json(run / "manifest.json") or {}).title for run in runs}
    return titles.pop() or "" if len(titles) == 1 else ""


def _figures(run_dir: Path, manifest: dict) -> tuple[list[Path], str]:
    """The run's figures; redrawn with ``write_figures`` if it has none."""
    folder = run_dir / "figures"
    pngs = sorted(folder.glob("*.png")) if folder.is_dir() else []
    if pngs:
        return pngs, ""
    if not (run_dir / "timeseries.npz").exists():
        return [], "no figures and no timeseries.npz to draw them from"
    _, result = load_manifest_and_result(run_dir)
    scenario = scenario_from_dict(manifest["scenario"], source=str(run_dir / "manifest.json"))
    try:
        return write_figures(folder, scenario, result), "figures redrawn for this report"
    except OSError:
        return write_figures(Path(tempfile.mkdtemp(prefix="zenform-figures-")), scenario, result), \
            "figures redrawn for this report (run directory not writable)"


def _provenance(run_dir: Path, manifest: dict) -> str:
    info = {"run directory": str(run_dir), "run id": manifest.get("run_id"), "started": manifest.get("started"),
            "finished": manifest.get("finished"), "command": " ".join(manifest.get("command") or []) or None}
    out = _kv_table({k: v for k, v in info.items() if v is not None})
    versions = manifest.get("versions") or {}
    return out + ("<details><summary>versions</summary>" + _kv_table(versions) + "</details>" if versions else "")


def run_section(run_dir: Path, *, level: int = 2, title: str | None = None) -> tuple[str, list[tuple[str, str]]]:
    """The HTML of one run directory and its table-of-contents entries (anchor, text).

    Results first (the run in brief, metrics, traffic, faults, figures), settings after them.
    """
    manifest = read_json(run_dir / "manifest.json")
    if not isinstance(manifest, dict):
        raise RunDirError(f"{run_dir}: no readable manifest.json (not a run directory)")
    name = manifest.get("name", run_dir.name)
    a = _anchor("run", run_dir.name)
    h, hs, h4 = f"h{level}", f"h{level + 1}", f"h{level + 2}"
    toc = [(a, title or f"Run {name} ({manifest.get('engine', '?')})")]
    status = ('<span class="badge ok">complete</span>' if manifest.get("complete")
              else '<span class="badge bad">incomplete</span>')
    brief = summary_table(manifest)
    out = [f'<section id="{a}"><{h}>{escape(toc[0][1])} {status}</{h}>',
           _table(None, [list(r) for r in brief.rows])]

    metrics = read_json(run_dir / "metrics.json")
    if isinstance(metrics, dict):
        heading = "Metrics beside the paper's Table 4" if compares_with_paper(manifest) else "Metrics"
        out.append(f'<{hs} id="{a}-metrics">{escape(heading)}</{hs}>' + _metrics_html(metrics, manifest))
        toc.append((f"{a}-metrics", "metrics"))

    traffic = read_json(run_dir / "traffic.json")
    if isinstance(traffic, dict):
        out.append(f'<{hs} id="{a}-traffic">Traffic</{hs}>' + _tables_html(traffic_tables(traffic), h4))
        toc.append((f"{a}-traffic", "traffic"))
        faults = fault_tables(traffic)
        if faults:
            out.append(f'<{hs} id="{a}-faults">Faults</{hs}>' + _tables_html(faults, h4))
            toc.append((f"{a}-faults", "faults"))

    if manifest.get("complete"):
        pngs, note = _figures(run_dir, manifest)
        out.append(f'<{hs} id="{a}-figures">Figures</{hs}>')
        if note:
            out.append(f"<p>{escape(note)}</p>")
        out.extend(_png(p) for p in pngs)
        toc.append((f"{a}-figures", "figures"))

    out.append(f'<{hs} id="{a}-scenario">Scenario (resolved)</{hs}>')
    out.append(_scenario_html(manifest.get("scenario") or {}))
    toc.append((f"{a}-scenario", "scenario"))
    out.append(f'<{hs} id="{a}-provenance">Provenance</{hs}>' + _provenance(run_dir, manifest))
    out.append("</section>")
    return "".join(out), toc


def compare_section(folder: Path) -> tuple[str, list[tuple[str, str]]]:
    paper = all(compares_with_paper(read_json(sub / "manifest.json") or {}) for sub in _run_dirs(folder))
    out = ['<section id="compare"><h2>Comparison: fixed-time law against the finite-time comparator</h2>']
    toc = [("compare", "comparison (Table 4, Figure 7)" if paper else "comparison (both laws, Figure 7)")]
    if (folder / "table4.md").exists():
        if paper:
            out.append("<h3>Table 4, ours beside the paper's</h3>" + _md_table_html(folder / "table4.md")
                       + f"<p>{escape(UNIT_NOTE)}</p>")
        else:                              # another scenario: the paper's numbers measure something else
            out.append("<h3>Both laws</h3>" + _md_table_html(folder / "table4.md", drop="(paper)"))
    if (folder / "fig7_comparison.png").exists():
        out.append(_png(folder / "fig7_comparison.png"))
    out.append("</section>")
    for sub in _run_dirs(folder):
        html, sub_toc = run_section(sub, title=f"Run {sub.name}")
        out.append(html)
        toc.extend(sub_toc[:1])
    return "".join(out), toc


def sweep_section(folder: Path) -> tuple[str, list[tuple[str, str]]]:
    out = ['<section id="sweep"><h2>Sweep</h2>']
    spec = read_json(folder / "sweep.json")
    if isinstance(spec, dict):
        out.append(_kv_table({k: spec.get(k) for k in ("scenario", "overrides", "vary", "seeds") if k in spec}))
    if (folder / "sweep.md").exists():
        out.append("<h3>Summary (mean ± spread over seeds)</h3>" + _md_table_html(folder / "sweep.md"))
    if (folder / "sweep.png").exists():
        out.append(_png(folder / "sweep.png"))
    if (folder / "sweep.csv").exists():
        with open(folder / "sweep.csv", newline="") as fh:
            rows = list(csv.reader(fh))
        if rows:
            out.append(f"<details><summary>every run ({len(rows) - 1} rows of sweep.csv)</summary>"
                       + _table(rows[0], rows[1:]) + "</details>")
    out.append("</section>")
    return "".join(out), [("sweep", "sweep")]


def _run_dirs(folder: Path) -> list[Path]:
    runs = [p for p in folder.iterdir() if p.is_dir() and (p / "manifest.json").exists()]
    return sorted(runs, key=lambda p: (p.name != "fixed_time", p.name))      # the proposed law first


# ----------------------------------------------------------------------------- the page

def build_report(folder: str | Path) -> str:
    """The HTML page for a run directory, a compare folder or a sweep folder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RunDirError(f"{folder}: no such directory")
    is_run = (folder / "manifest.json").exists()
    is_compare = (folder / "table4.md").exists() or (folder / "fig7_comparison.png").exists()
    is_sweep = any((folder / f).exists() for f in ("sweep.md", "sweep.csv", "sweep.png"))
    if not (is_run or is_compare or is_sweep):
        subs = _run_dirs(folder)
        if not subs:
            raise RunDirError(f"{folder}: not a run directory, compare or sweep folder "
                              "(no manifest.json, table4.md or sweep.csv)")
    sections, toc = [], []
    if is_run:
        html, t = run_section(folder)
        sections.append(html)
        toc += t
    if is_compare:
        html, t = compare_section(folder)
        sections.append(html)
        toc += t
    if is_sweep:
        html, t = sweep_section(folder)
        sections.append(html)
        toc += t
    if not (is_run or is_compare or is_sweep):
        for sub in _run_dirs(folder):
            html, t = run_section(sub)
            sections.append(html)
            toc += t[:1]
    kind = "run" if is_run else "comparison" if is_compare else "sweep" if is_sweep else "runs"
    title = f"zenform {kind} report: {folder.name}"
    stamp = datetime.now(UTC).isoformat(timespec="seconds")
    subtitle = _subtitle(folder, is_run)
    subtitle = f"{subtitle}. " if subtitle else ""
    nav = "<nav><ul>" + "".join(f'<li><a href="#{a}">{escape(text)}</a></li>' for a, text in toc) + "</ul></nav>"
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{escape(title)}</title><style>{STYLE}</style></head><body>"
            f"<h1>{escape(title)}</h1><p class=\"sub\">{escape(subtitle)}Written {escape(stamp)}.</p>"
            + nav + "".join(sections) + "</body></html>\n")


def write_report(folder: str | Path, out: str | Path | None = None) -> Path:
    """Write the page (default ``FOLDER/report.html``) and return its path."""
    folder = Path(folder)
    out = Path(out) if out is not None else folder / "report.html"
    page = build_report(folder)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, page.encode("utf-8"))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(out, 0o666 & ~umask)          # a page to share, not a private temp file
    return out
