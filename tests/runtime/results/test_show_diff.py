"""``zenform show`` and ``zenform diff``: one run at a glance, two runs compared, exit codes."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from zenform.cli.main import app
from zenform.runtime.results.diff import compare_array, diff_runs, differing, first_trigger_difference
from zenform.runtime.results.rundir import RunDirError

ROOT = Path(__file__).resolve().parents[3]
PAPER = ROOT / "scenarios" / "paper.toml"
runner = CliRunner()
SHORT = ["--set", "time.duration=0.2", "--no-figures"]        # 200 ticks: a second of work


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def sim(out: Path, *sets: str) -> Path:
    extra = [x for s in sets for x in ("--set", s)]
    r = invoke("sim", PAPER, *SHORT, *extra, "--out", out)
    assert r.exit_code == 0, r.output
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("show-diff")
    return {"a": sim(root / "a"), "again": sim(root / "again"), "seed1": sim(root / "seed1", "seed=1"),
            "root": root}


def one_line_error(r, code=2):
    assert r.exit_code == code, r.output
    assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1, r.output
    assert r.output.startswith("zenform: ")


def edit_npz(run_dir: Path, change) -> None:
    path = run_dir / "timeseries.npz"
    with np.load(path) as data:
        arrays = {k: data[k].copy() for k in data.files}
    change(arrays)
    np.savez_compressed(path, **arrays)


# ----------------------------------------------------------------------------- show

def test_show_a_sim_run(runs):
    r = invoke("show", runs["a"])
    assert r.exit_code == 0, r.output
    metrics = json.loads((runs["a"] / "metrics.json").read_text())
    traffic = json.loads((runs["a"] / "traffic.json").read_text())
    for text in ("paper-sec5", "engine", "sim", "followers", "6 directed links; leader heard by 0, 1",
                 "0.2 s, tick 0.001 s (200 ticks)", "fixed_time", "complete", "yes", "wall time",
                 "metrics", "traffic: totals", f"{metrics['triggers_total']:,}",
                 f"{traffic['state_messages_offered']:,}"):
        assert text in r.output, text
    assert "{" not in r.output and "[" not in r.output and "faults" not in r.output


def test_show_a_run_with_faults_gives_the_fault_totals(runs):
    out = sim(runs["root"] / "lossy", "faults.loss=0.2")
    r = invoke("show", out)
    assert r.exit_code == 0, r.output
    traffic = json.loads((out / "traffic.json").read_text())
    assert traffic["state_messages_lost"] > 0                   # 20% of 1,200 deliveries
    faults = r.output[r.output.index("faults: totals"):]
    assert re.search(rf"state_messages_lost +{traffic['state_messages_lost']:,}\n", faults), faults
    assert "faults: faults per link" in faults and "{" not in r.output


def test_show_an_incomplete_run_says_so(runs, tmp_path):
    cut = tmp_path / "cut"
    shutil.copytree(runs["a"], cut)
    manifest = json.loads((cut / "manifest.json").read_text())
    manifest.update(complete=False, error="KeyboardInterrupt: ")
    (cut / "manifest.json").write_text(json.dumps(manifest))
    (cut / "metrics.json").unlink()
    r = invoke("show", cut)
    assert r.exit_code == 0, r.output
    assert "no (the run did not finish)" in r.output and "KeyboardInterrupt" in r.output
    assert "the run is incomplete" in r.output and "no metrics.json" in r.output


@pytest.mark.parametrize("make", ["missing", "empty", "bad_manifest"])
def test_show_and_diff_refuse_what_is_not_a_run_directory(runs, tmp_path, make):
    path = tmp_path / "nope"
    if make != "missing":
        path.mkdir()
    if make == "bad_manifest":
        (path / "manifest.json").write_text("{not json")
    one_line_error(invoke("show", path))
    one_line_error(invoke("diff", runs["a"], path))
    one_line_error(invoke("diff", path, runs["a"]))


def test_diff_refuses_a_run_without_usable_arrays(runs, tmp_path):
    cut = tmp_path / "cut"
    shutil.copytree(runs["a"], cut)
    (cut / "timeseries.npz").write_bytes(b"PK\x03\x04 not a zip")
    r = invoke("diff", runs["a"], cut)
    one_line_error(r)
    assert "unreadable timeseries.npz" in r.output
    (cut / "timeseries.npz").unlink()
    r = invoke("diff", runs["a"], cut)
    one_line_error(r)
    assert "no timeseries.npz" in r.output


# ----------------------------------------------------------------------------- diff

def test_diff_of_two_runs_of_one_scenario_is_identical(runs):
    r = invoke("diff", runs["a"], runs["again"])             # two separate runs: determinism
    assert r.exit_code == 0, r.output
    assert "identical: 8 arrays" in r.output and "bit for bit" in r.output
    assert "DIFFERS" not in r.output


def test_diff_of_another_seed_reports_the_first_differing_tick(runs):
    d = diff_runs(runs["a"], runs["seed1"])
    assert not d.identical
    by = {a.name: a for a in d.arrays}
    # the seed draws the disturbance w from t = 0; the positions at t = 0 are the scenario's
    # initial positions in both, and the first Euler tick moves them by a different w
    assert by["w"].first_tick == 0 and by["x"].first_tick == 1
    assert by["t"].equal and by["x"].n_differ > 0 and by["x"].max_abs > 0
    r = invoke("diff", runs["a"], runs["seed1"])
    assert r.exit_code == 1, r.output
    assert "different: x, v, u, error, w_hat, w" in r.output and "1 (t = 0.001 s)" in r.output


def test_diff_finds_a_planted_difference(runs, tmp_path):
    b = tmp_path / "b"
    shutil.copytree(runs["a"], b)

    def plant(arrays):
        arrays["x"][57, 1, 2] += 1e-12                            # one entry, row 57
        agent, tick = arrays["trigger_agent"], arrays["trigger_tick"]
        third = np.nonzero(agent == 2)[0][3]                      # follower 2's trigger #3 dropped
        keep = np.arange(len(agent)) != third
        arrays["trigger_agent"], arrays["trigger_tick"] = agent[keep], tick[keep]

    edit_npz(b, plant)
    with np.load(runs["a"] / "timeseries.npz") as data:
        ticks2 = data["trigger_tick"][data["trigger_agent"] == 2]
    d = diff_runs(runs["a"], b)
    x = next(a for a in d.arrays if a.name == "x")
    assert (x.n_differ, x.first_tick) == (1, 57) and x.max_abs == pytest.approx(1e-12, rel=1e-3)
    assert [a.name for a in d.arrays if not a.equal] == ["x", "triggers"]
    (t,) = d.triggers
    assert (t.follower, t.index, t.tick_a, t.tick_b) == (2, 3, int(ticks2[3]), int(ticks2[4]))
    assert (t.count_a, t.count_b) == (len(ticks2), len(ticks2) - 1)
    r = invoke("diff", runs["a"], b)
    assert r.exit_code == 1, r.output
    assert "57 (t = 0.057 s)" in r.output
    assert f"follower 2: trigger #3 is tick {ticks2[3]} in A, tick {ticks2[4]} in B" in r.output
    # a tolerance far above the planted 1e-12 hides x, not the missing trigger
    r = invoke("diff", runs["a"], b, "--tol", "1e-9")
    assert r.exit_code == 1 and "different: triggers;" in r.output, r.output


def test_diff_tolerance_and_metrics(runs, tmp_path):
    b = tmp_path / "b"
    shutil.copytree(runs["a"], b)
    edit_npz(b, lambda arrays: arrays["u"].__setitem__((10, 0, 0), arrays["u"][10, 0, 0] + 1e-7))
    assert invoke("diff", runs["a"], b).exit_code == 1
    r = invoke("diff", runs["a"], b, "--tol", "1e-6")              # 1e-7 within 1e-6
    assert r.exit_code == 0 and "within 1e-06" in r.output, r.output
    metrics = json.loads((b / "metrics.json").read_text())
    metrics["triggers_total"] += 1
    (b / "metrics.json").write_text(json.dumps(metrics))
    r = invoke("diff", runs["a"], b, "--tol", "1e-6")
    assert r.exit_code == 1 and "metrics that differ (1 of" in r.output and "triggers_total" in r.output
    assert invoke("diff", runs["a"], b, "--tol", "-1").exit_code == 2


def test_diff_of_runs_of_different_length(runs, tmp_path):
    b = tmp_path / "b"
    shutil.copytree(runs["a"], b)

    def cut(arrays):
        for k in ("t", "x", "v", "u", "error", "w_hat", "w"):
            arrays[k] = arrays[k][:150]

    edit_npz(b, cut)
    x = next(a for a in diff_runs(runs["a"], b).arrays if a.name == "x")
    # equal over the common 150 rows: the first difference is where B ends
    assert not x.equal and x.n_differ == 0 and x.first_tick == 150 and "lengths differ" in x.note


def test_array_comparison_semantics():
    a = np.array([[1.0, np.nan], [3.0, 4.0]])
    assert not differing(a, a.copy()).any()                       # NaN equals NaN
    b = a.copy()
    b[1, 0] = np.nan
    assert differing(a, b).tolist() == [[False, False], [True, False]]
    assert compare_array("a", a, b).first_tick == 1
    c = a + 1e-9
    assert compare_array("a", a, c, tol=1e-8).equal and not compare_array("a", a, c).equal
    assert compare_array("a", a, None).note == "only in A"
    assert compare_array("a", a, np.zeros((2, 3))).note == "shapes differ"
    ints = np.array([3, 5, 9])
    assert first_trigger_difference(0, ints, ints) is None
    d = first_trigger_difference(1, ints, np.array([3, 5]))
    assert (d.index, d.tick_a, d.tick_b, d.first_tick) == (2, 9, None, 9)
    d = first_trigger_difference(1, ints, np.array([3, 6, 9]))
    assert (d.index, d.tick_a, d.tick_b, d.first_tick) == (1, 5, 6, 5)
    with pytest.raises(RunDirError):
        diff_runs("/nonexistent/a", "/nonexistent/b")


# ----------------------------------------------------------------------------- a distributed run

@pytest.fixture(scope="module")
def distributed(runs):
    out = runs["root"] / "run"
    r = invoke("run", PAPER, *SHORT, "--out", out)
    assert r.exit_code == 0, r.output
    return out


@pytest.mark.zenoh
def test_show_and_diff_a_distributed_run(runs, distributed):
    r = invoke("show", distributed)
    assert r.exit_code == 0, r.output
    traffic = json.loads((distributed / "traffic.json").read_text())
    for text in ("distributed", "traffic: totals", "traffic: per link", "traffic: per agent",
                 f"{traffic['sync_messages']:,}", f"{traffic['kernel_bytes']:,}"):
        assert text in r.output, text
    assert "{" not in r.output
    # the reference and the distributed run: one command, bit for bit
    r = invoke("diff", runs["a"], distributed)
    assert r.exit_code == 0, r.output
    assert "A: " in r.output and "(sim)" in r.output and "(distributed)" in r.output


@pytest.mark.zenoh
def test_report_of_a_distributed_run_gives_the_traffic_as_tables(distributed, tmp_path):
    r = invoke("report", distributed, "--out", tmp_path / "r.html")
    assert r.exit_code == 0, r.output
    page = (tmp_path / "r.html").read_text()
    start = page.index('id="run-run-traffic"')
    section = page[start:page.index("<h3", start + 1)]
    text = re.sub(r"<[^>]+>", " ", section)
    assert "{" not in text and "}" not in text and "[" not in text
    assert "per link" in text and "1-&gt;0" in section and "event_to_periodic_ratio" in text
    traffic = json.loads((distributed / "traffic.json").read_text())
    assert "ratio_to_periodic" not in traffic           # traffic_version 2 keeps one of the two
    assert "ratio_to_periodic" not in text.replace("event_to_periodic_ratio", "")
    assert "control" in text and "clock" in text and "tick_notes" in text     # the planes, first


def test_traffic_by_plane_comes_first_and_nothing_is_a_dict_string():
    from zenform.runtime.results.show import fmt_value, traffic_tables

    traffic = {"state_messages_sent": 800, "event_to_periodic_ratio": 0.5, "ratio_to_periodic": 0.5,
               "planes": {"state": {"messages": 800, "payload_bytes": 80580},
                          "sync": {"messages": 1001, "payload_bytes": 48098}},
               "kernel": {"ports": [32537], "total": 478631},
               "per_agent": {"0": {"sent": 200, "rejected": {}}, "1": {"sent": 200, "rejected": {"stale": 2}}},
               "rejected_by_receiver": {"coordinator": {}, "agent 0": {}}}
    tables = traffic_tables(traffic)
    assert [t.title for t in tables] == ["planes", "totals", "kernel", "per agent"]
    planes = tables[0]
    assert planes.header == ("plane", "messages", "payload_bytes")
    assert planes.rows == (("state", 800, 80580), ("sync", 1001, 48098))
    totals = dict(tables[1].rows)
    assert "ratio_to_periodic" not in totals and totals["event_to_periodic_ratio"] == 0.5
    assert totals["rejected_by_receiver"] == "none"               # every receiver empty: one word
    assert dict(tables[2].rows)["ports"] == "32537"              # a port, not "32,537"
    assert tables[3].rows == (("0", 200, "none"), ("1", 200, "stale 2"))
    cells = [fmt_value(c) for t in tables for r in t.rows for c in r]
    assert not any(ch in c for c in cells for ch in "{}[]")
