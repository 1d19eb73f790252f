"""The reference-engine commands through typer's CliRunner."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from zenform.cli.main import app

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_sim_writes_the_run_directory(tmp_path, paper_path):
    out = tmp_path / "run"
    r = invoke("sim", paper_path, "--set", "time.duration=0.5", "--out", out)
    assert r.exit_code == 0, r.output
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is True and manifest["engine"] == "sim" and manifest["seed"] == 0
    assert manifest["scenario"]["time"]["duration"] == 0.5
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("convergence_time", "mean_abs_error_post", "max_abs_error_post", "control_variance_post",
                "mean_trigger_interval", "min_trigger_interval", "triggers_total", "triggers_per_agent"):
        assert key in metrics
    assert len(metrics["triggers_per_agent"]) == 4
    with np.load(out / "timeseries.npz") as ts:
        assert ts["t"].shape == (501,) and ts["t"][0] == 0.0
        for name in ("x", "v", "u", "error", "w_hat", "w"):
            assert ts[name].shape == (501, 4, 3)
        np.testing.assert_allclose(ts["x"][0], [[1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]])
        assert len(ts["trigger_tick"]) == metrics["triggers_total"]
    traffic = json.loads((out / "traffic.json").read_text())
    assert traffic["state_messages_sent"] == metrics["triggers_total"]
    assert traffic["periodic_baseline_messages"] == 4 * 500
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figs == ["fig2_trajectories.png", "fig3_errors.png", "fig4_disturbance_errors.png",
                    "fig5_control.png", "fig6_triggers.png"]


def test_sim_refuses_to_overwrite_a_run(tmp_path, paper_path):
    out = tmp_path / "run"
    assert invoke("sim", paper_path, "--set", "time.duration=0.01", "--out", out, "--no-figures").exit_code == 0
    r = invoke("sim", paper_path, "--set", "time.duration=0.01", "--out", out, "--no-figures")
    assert r.exit_code == 2 and "already holds a run" in r.output


def test_bad_input_exits_2_and_writes_nothing(tmp_path, paper_path):
    out = tmp_path / "run"
    r = invoke("sim", paper_path, "--set", "controller.q=0.5", "--set", "graph.leader=[0,0,0]", "--out", out)
    assert r.exit_code == 2
    assert "controller.q" in r.output and "graph.leader" in r.output
    assert not out.exists()


def test_divergence_exits_3_and_is_not_a_result(tmp_path, paper_path):
    out = tmp_path / "run"
    r = invoke("sim", paper_path, "--set", "time.duration=0.2", "--set", "followers.position_scale=3", "--out", out)
    assert r.exit_code == 3 and "diverged" in r.output and "tick" in r.output
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
    assert not (out / "metrics.json").exists()


def test_check_prints_bounds_and_conditions(paper_path):
    r = invoke("check", paper_path)
    assert r.exit_code == 0
    assert "T_do" in r.output and "T_max" in r.output and "Theorem 2" in r.output
    assert "FAILS   lmin(k3) > Omega" in r.output     # the paper's k3 = 0.1 is below gravity
    r = invoke("check", paper_path, "--json")
    data = json.loads(r.output)
    assert data["T_max"] > data["T_do"] > 0


def test_compare_prints_table4(tmp_path, paper_path):
    r = invoke("compare", paper_path, "--set", "time.duration=0.3", "--out", tmp_path / "cmp")
    assert r.exit_code == 0, r.output
    assert "Convergence time (s)" in r.output and "0.639" in r.output and "1.262" in r.output
    assert (tmp_path / "cmp" / "fig7_comparison.png").exists()
    both = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert set(both) == {"fixed_time", "finite_time", "paper"}


def test_sweep_writes_table_and_plot(tmp_path, paper_path):
    r = invoke("sweep", paper_path, "--set", "time.duration=0.2", "--vary", "trigger.eps_x=0.01,0.05",
               "--seeds", "2", "--workers", "2", "--out", tmp_path / "sw")
    assert r.exit_code == 0, r.output
    rows = (tmp_path / "sw" / "sweep.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 2 * 2
    assert (tmp_path / "sw" / "sweep.png").exists() and (tmp_path / "sw" / "sweep.md").exists()


def test_sweep_rejects_bad_values_before_running(tmp_path, paper_path):
    r = invoke("sweep", paper_path, "--vary", "controller.p=0.5,2.0", "--out", tmp_path / "sw")
    assert r.exit_code == 2 and "controller.p" in r.output


def test_python_dash_m(paper_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "zenform", "check", str(paper_path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and "T_max" in r.stdout


def test_ctrl_c_on_sweep_stops_workers(tmp_path, paper_path):
    """SIGINT to a running sweep: exit 130 at once, every worker process gone."""
    import os
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-m", "zenform", "sweep", str(paper_path), "--set", "time.duration=60.0",
                             "--vary", "trigger.eps_v=0.01,0.02,0.03", "--workers", "2", "--out", str(tmp_path / "sw")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        workers = []
        while time.monotonic() < deadline and len(workers) < 2:      # wait for both workers
            out = subprocess.run(["pgrep", "-P", str(proc.pid), "-f", "spawn_main"], capture_output=True, text=True)
            workers = out.stdout.split()
            time.sleep(0.2)
        assert len(workers) >= 2, "workers did not start"
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 130
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and any(os.path.exists(f"/proc/{w}") for w in workers):
            time.sleep(0.1)
        assert not any(os.path.exists(f"/proc/{w}") for w in workers)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_run_directory_files_are_0644(tmp_path, paper_path):
    """Every file of a run directory is readable by others, as a plain open() would make it
    (mkstemp's 0600 would hide a shared run from the rest of a group)."""
    import os
    import stat

    old = os.umask(0o022)
    try:
        r = invoke("sim", paper_path, "--set", "time.duration=0.05", "--set", "faults.loss=0.1",
                   "--no-figures", "--out", tmp_path / "run")
    finally:
        os.umask(old)
    assert r.exit_code == 0, r.output
    files = sorted(p for p in (tmp_path / "run").rglob("*") if p.is_file())
    assert {p.name for p in files} >= {"manifest.json", "metrics.json", "timeseries.npz", "traffic.json",
                                       "faults.npz"}
    assert {p.name: oct(stat.S_IMODE(p.stat().st_mode)) for p in files} == {p.name: "0o644" for p in files}


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_atomic_write_honours_the_umask(tmp_path, umask, mode):
    import os
    import stat

    from zenform.runtime.results.rundir import atomic_write_bytes, current_umask

    old = os.umask(umask)
    try:
        assert current_umask() == umask
        atomic_write_bytes(tmp_path / "f.json", b"{}")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "f.json").stat().st_mode) == mode
    assert [p.name for p in tmp_path.iterdir()] == ["f.json"]          # no temporary left behind


@pytest.mark.zenoh
def test_run_prints_the_faults_line_of_sim_and_a_wall_time_with_figures(tmp_path, paper_path):
    import re

    sets = ["--set", "time.duration=0.1", "--set", "faults.loss=0.2"]
    sim = invoke("sim", paper_path, *sets, "--no-figures", "--out", tmp_path / "sim")
    run = invoke("run", paper_path, *sets, "--out", tmp_path / "run")        # figures drawn
    assert sim.exit_code == 0 and run.exit_code == 0, run.output
    faults = [[ln for ln in r.stdout.splitlines() if ln.startswith("faults: ")] for r in (sim, run)]
    assert len(faults[0]) == 1 and faults[0] == faults[1]           # the same losses, the same line
    assert " 0 state messages dropped" not in faults[0][0]
    wall = float(re.search(r"([\d.]+) s wall", run.stdout)[1])
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert (tmp_path / "run" / "figures" / "fig2_trajectories.png").exists()
    # the summary's wall covers the run directory's whole life, figures included (0.05: the
    # summary rounds to 0.1 s)
    assert wall >= manifest["wall_time"] - 0.05
    status = [ln for ln in run.stderr.splitlines() if ln.startswith("run: ")]
    assert status and "tick 0" in status[-1]                       # start-up told, ending at tick 0
