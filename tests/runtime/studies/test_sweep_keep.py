"""Sweeps that keep their work: --keep-runs (a replayable, reportable run directory per
point), the refusal of an existing sweep folder without --overwrite (and what --overwrite
clears), the late window named in the table, "did not converge" apart from "failed"."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from zenform.cli.main import app
from zenform.runtime.results.rundir import RunDirError, load_manifest_and_result
from zenform.runtime.studies.sweep import FAILED, NOT_CONVERGED, parse_vary, point_dir_name, prepare_folder, summarise

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def kept(tmp_path_factory):
    """A 2-point sweep with --keep-runs, 0.3 s each (too short to converge at tol 0.01)."""
    from tests.conftest import PAPER

    out = tmp_path_factory.mktemp("sweep") / "sw"
    r = invoke("sweep", PAPER, "--set", "time.duration=0.3", "--vary", "trigger.eps_x=0.01,0.05",
               "--workers", "2", "--keep-runs", "--out", out)
    assert r.exit_code == 0, r.output
    return out, r.output


def test_keep_runs_keeps_a_run_directory_per_point(kept, paper_path):
    out, printed = kept
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert [r["run_dir"] for r in rows] == ["runs/0-trigger.eps_x=0.01-seed0", "runs/1-trigger.eps_x=0.05-seed0"]
    for row in rows:
        manifest, result = load_manifest_and_result(out / row["run_dir"])
        assert manifest["complete"] is True and manifest["engine"] == "sim"
        assert manifest["scenario"]["trigger"]["eps_x"] == float(row["trigger.eps_x"])
        assert len(result.t) == 301
        # the kept run's metrics are the row's (one computation, not two)
        metrics = json.loads((out / row["run_dir"] / "metrics.json").read_text())
        assert metrics["triggers_total"] == int(row["triggers_total"])
        assert metrics["mean_abs_error_late"] == pytest.approx(float(row["mean_abs_error_late"]), rel=1e-12)
    assert f"a run directory per point in {out / 'runs'}" in printed


def test_a_kept_point_is_the_reference_run_of_its_scenario(kept, tmp_path, paper_path):
    out, _ = kept
    r = invoke("sim", paper_path, "--set", "time.duration=0.3", "--set", "trigger.eps_x=0.05", "--no-figures",
               "--out", tmp_path / "ref")
    assert r.exit_code == 0, r.output
    _, point = load_manifest_and_result(out / "runs" / "1-trigger.eps_x=0.05-seed0")
    _, ref = load_manifest_and_result(tmp_path / "ref")
    np.testing.assert_array_equal(point.x, ref.x)                 # bit-identical: same engine, same seed
    assert [list(k) for k in point.trigger_ticks] == [list(k) for k in ref.trigger_ticks]


def test_a_kept_point_replays_and_reports(kept, tmp_path):
    out, _ = kept
    point = out / "runs" / "0-trigger.eps_x=0.01-seed0"
    r = invoke("report", point, "--out", tmp_path / "p.html")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "p.html").stat().st_size > 1000
    r = invoke("replay", point, "--rrd", tmp_path / "p.rrd", "--stride", "50")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "p.rrd").stat().st_size > 0


def test_the_table_names_the_late_window_and_says_did_not_converge(kept):
    out, _ = kept
    md = (out / "sweep.md").read_text()
    header = md.splitlines()[0]
    assert "mean abs error, t = 0.15-0.3 s (m)" in header        # the last half of a 0.3 s run
    assert "did not converge" in header and "failed" in header
    for line in md.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[-2:] == ["1", "0"]                          # not converged, not failed
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert {r["status"] for r in rows} == {NOT_CONVERGED}
    assert {r["late_window"] for r in rows} == {"0.15-0.3"}
    window = json.loads((out / "runs" / rows[0]["run_dir"].split("/")[1] / "metrics.json").read_text())
    assert window.get("late_window", [0.15, 0.3]) == [0.15, 0.3]


def test_existing_sweep_folder_is_refused_without_overwrite(kept, paper_path):
    out, _ = kept
    before = (out / "sweep.csv").read_text()
    r = invoke("sweep", paper_path, "--set", "time.duration=0.05", "--vary", "trigger.eps_x=0.02",
               "--out", out)
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--overwrite" in lines[0] and str(out) in lines[0]
    assert (out / "sweep.csv").read_text() == before


def test_overwrite_clears_the_stale_report_and_old_points(tmp_path, paper_path):
    out = tmp_path / "sw"
    args = ["sweep", paper_path, "--set", "time.duration=0.05", "--workers", "1", "--out", out]
    assert invoke(*args, "--vary", "trigger.eps_x=0.01,0.02", "--keep-runs").exit_code == 0
    assert invoke("report", out).exit_code == 0
    (out / "runs" / "notes.txt").write_text("mine\n")              # not a run directory: left alone
    r = invoke(*args, "--vary", "trigger.eps_x=0.03", "--overwrite")
    assert r.exit_code == 0, r.output
    assert not (out / "report.html").exists()
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["notes.txt"]
    assert len(list(csv.DictReader(open(out / "sweep.csv")))) == 1


def test_failed_is_only_for_runs_that_raised(tmp_path, paper_path):
    # position_scale = 3 diverges within 0.2 s (test_cli's divergence test); 1 runs and does
    # not converge in so short a run
    r = invoke("sweep", paper_path, "--set", "time.duration=0.2", "--vary", "followers.position_scale=1,3",
               "--workers", "1", "--keep-runs", "--out", tmp_path / "sw")
    assert r.exit_code == 0, r.output
    rows = {r["followers.position_scale"]: r for r in csv.DictReader(open(tmp_path / "sw" / "sweep.csv"))}
    assert rows["1"]["status"] == NOT_CONVERGED and rows["1"]["error"] == ""
    assert rows["3"]["status"] == FAILED and "diverged" in rows["3"]["error"]
    failed = json.loads((tmp_path / "sw" / rows["3"]["run_dir"] / "manifest.json").read_text())
    assert failed["complete"] is False and "DivergenceError" in failed["error"]


def test_summarise_counts_statuses_apart():
    rows = [{"k": 1, "error": "", "convergence_time": 0.5, "late_window": [1, 2]},
            {"k": 1, "error": "", "convergence_time": None, "late_window": [1, 2]},
            {"k": 1, "error": "diverged", "convergence_time": None, "late_window": None}]
    (s,) = summarise(rows, ["k"])
    assert (s["runs"], s[NOT_CONVERGED], s[FAILED]) == (3, 1, 1)
    assert s["late_window"] == [1, 2]


def test_parse_vary_and_point_names():
    assert parse_vary(["graph.leader=[1,0,0,0],[1,1,0,0]", "seed=1, 2"]) == [
        ("graph.leader", ["[1,0,0,0]", "[1,1,0,0]"]), ("seed", ["1", "2"])]
    name = point_dir_name(7, {"values": {"graph.leader": "[1,0,0,0]"}, "seed": 3}, width=2)
    assert name == "07-graph.leader=_1_0_0_0_-seed3"


def test_prepare_folder_refuses_a_file(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(RunDirError, match="not a folder"):
        prepare_folder(tmp_path / "f", overwrite=True)


@pytest.mark.zenoh
def test_a_distributed_sweep_keeps_runs_equal_to_the_reference(tmp_path, paper_path):
    sets = ["--set", "time.duration=0.1"]
    r = invoke("sweep", paper_path, *sets, "--vary", "trigger.eps_x=0.02", "--distributed", "--keep-runs",
               "--out", tmp_path / "sw")
    assert r.exit_code == 0, r.output
    manifest, point = load_manifest_and_result(tmp_path / "sw" / "runs" / "0-trigger.eps_x=0.02-seed0")
    assert manifest["complete"] is True and manifest["engine"] == "distributed"
    assert invoke("sim", paper_path, *sets, "--set", "trigger.eps_x=0.02", "--no-figures",
                  "--out", tmp_path / "ref").exit_code == 0
    _, ref = load_manifest_and_result(tmp_path / "ref")
    np.testing.assert_array_equal(point.x, ref.x)
    np.testing.assert_array_equal(point.error, ref.error)


def test_run_point_takes_the_late_error_from_metrics_else_computes_it(monkeypatch, paper_path):
    from zenform.runtime.studies import jobs
    from zenform.runtime.studies.sweep import late_error, run_point

    point = {"values": {"trigger.eps_x": "0.02"}, "seed": 0}
    row = run_point(str(paper_path), ["time.duration=0.1"], point, 0.01)
    real = jobs.simulate_in_memory
    seen = {}

    def without_late(scenario, tol):                    # metrics.json as it was before late_window
        result, metrics = real(scenario, tol)
        seen["late"] = late_error(result)
        return result, {k: v for k, v in metrics.items() if k not in ("late_window", "mean_abs_error_late")}

    monkeypatch.setattr(jobs, "simulate_in_memory", without_late)
    old = run_point(str(paper_path), ["time.duration=0.1"], point, 0.01)
    assert old["late_window"] == row["late_window"] == [0.05, 0.1]
    assert old["mean_abs_error_late"] == seen["late"]
    assert row["mean_abs_error_late"] == pytest.approx(seen["late"], rel=1e-12)


def test_rows_and_table_give_the_count_per_follower_beside_the_total(kept):
    out, _ = kept
    for row in csv.DictReader(open(out / "sweep.csv")):
        assert float(row["triggers_per_follower"]) == int(row["triggers_total"]) / 4
    md = (out / "sweep.md").read_text().splitlines()
    header = [c.strip() for c in md[0].strip("|").split("|")]
    at = header.index("broadcasts per follower")
    assert header[at - 1] == "control plane: broadcasts"
    for line in md[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert float(cells[at]) == round(float(cells[at - 1]) / 4)
