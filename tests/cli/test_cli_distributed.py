"""``zenform run`` (and the multi-host commands' input checks) through typer's CliRunner."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from zenform.cli.main import app
from zenform.runtime.results.rundir import load_manifest_and_result

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "scenarios" / "paper.toml")
runner = CliRunner()


@pytest.mark.zenoh
def test_run_equals_sim_on_the_paper_scenario(tmp_path):
    """2 s of the paper scenario (2,000 ticks, the transient and convergence at ~1.07 s)."""
    sets = ["--set", "time.duration=2.0"]
    sim = runner.invoke(app, ["sim", PAPER, *sets, "--out", str(tmp_path / "sim"), "--no-figures"])
    assert sim.exit_code == 0, sim.output
    run = runner.invoke(app, ["run", PAPER, *sets, "--out", str(tmp_path / "run"), "--no-figures"])
    assert run.exit_code == 0, run.output
    assert "state messages" in run.output and "ticks/s" in run.output
    m_sim, r_sim = load_manifest_and_result(tmp_path / "sim")
    m_run, r_run = load_manifest_and_result(tmp_path / "run")
    assert m_run["complete"] is True and m_run["engine"] == "distributed"
    for series in ("x", "v", "u", "w_hat", "w", "error"):
        # bit-identical is the aim (same agent code, same float64 inputs, same order); 1e-9
        # is the bound, far below the 1e-3 m scale of the error after convergence
        a, b = getattr(r_run, series), getattr(r_sim, series)
        assert a.shape == b.shape and np.allclose(a, b, rtol=0, atol=1e-9, equal_nan=True), series
        assert np.array_equal(a, b, equal_nan=True), series
    for i in range(r_sim.n_followers):
        assert np.array_equal(r_run.trigger_ticks[i], r_sim.trigger_ticks[i])
    traffic = json.loads((tmp_path / "run" / "traffic.json").read_text())
    triggers = sum(len(k) for k in r_sim.trigger_ticks)
    assert traffic["state_messages_sent"] == triggers
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["triggers_total"] == triggers
    pids = [p["pid"] for p in m_run["processes"] if p["role"] == "agent"]
    assert len(pids) == 4 and all(not Path(f"/proc/{pid}").exists() for pid in pids)


@pytest.mark.parametrize("args, message", [
    (["run", PAPER, "--set", "controller.k1=-1"], "k1"),
    (["run", PAPER, "--set", "no_such.key=1"], "no_such"),
    (["run", "/nonexistent/scenario.toml"], "No such file"),
    (["run", PAPER, "--run-id", "a/b"], "--run-id"),
    (["run", PAPER, "--mode", "peer", "--connect", "tcp/127.0.0.1:1"], "--mode client"),
    (["run", PAPER, "--connect", "localhost"], "tcp/HOST:PORT"),
    (["agent", PAPER, "--id", "9", "--run-id", "r1", "--connect", "tcp/127.0.0.1:1"], "followers 0..3"),
    (["agent", PAPER, "--id", "0", "--run-id", "r1"], "--connect"),
    (["coordinator", PAPER], "--connect"),
])
def test_bad_input_exits_2(args, message):
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert message in r.output


def test_run_refuses_an_existing_run_directory(tmp_path):
    (tmp_path / "manifest.json").write_text("{}")
    r = runner.invoke(app, ["run", PAPER, "--set", "time.duration=0.01", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "--overwrite" in r.output


@pytest.mark.zenoh
def test_ctrl_c_on_zenform_run_leaves_no_process(tmp_path, reaped):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    proc = reaped(subprocess.Popen([sys.executable, "-m", "zenform", "run", PAPER, "--out", str(out), "--no-figures"],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    line = proc.stderr.readline()          # the first progress line: ticks are running
    while line.startswith("run: "):        # after the start-up status lines
        line = proc.stderr.readline()
    assert line.startswith("run t ="), line + proc.stderr.read()
    manifest = json.loads((out / "manifest.json").read_text())
    pids = [p["pid"] for p in manifest["processes"] if p["role"] == "agent"]
    assert len(pids) == 4 and all(Path(f"/proc/{pid}").exists() for pid in pids)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=10)
    assert proc.returncode == 130
    assert "interrupted" in proc.stderr.read()
    deadline = time.monotonic() + 5.0       # reaped within 5 s (SIGTERM, then SIGKILL)

    def gone(pid):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        with open(f"/proc/{pid}/stat") as f:  # a zombie of an init-reparented child counts as gone
            return f.read().split(")")[-1].split()[0] == "Z"

    while not all(gone(pid) for pid in pids):
        assert time.monotonic() < deadline, [pid for pid in pids if not gone(pid)]
        time.sleep(0.05)
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
