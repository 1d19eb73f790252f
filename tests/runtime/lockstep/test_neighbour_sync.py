"""Neighbour synchronisation (``sync="neighbours"``): after the coordinator's first grant,
each follower starts tick k on its neighbours' tick notes of tick k-1 (and the states they
announce). The run equals the reference engine and the coordinator-clocked run bit for bit,
with the same state traffic, in both transport modes and in scale mode."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("zenform.agents.agent")
reference = pytest.importorskip("zenform.runtime.engine.reference")

from zenform.agents.scenario import load_scenario  # noqa: E402
from zenform.runtime.launch.launcher import run_distributed  # noqa: E402
from zenform.runtime.launch.options import Output, Topology  # noqa: E402
from zenform.runtime.lockstep.options import ClockOptions  # noqa: E402
from zenform.runtime.wire.protocol import PROGRESS_EVERY, check_sync  # noqa: E402

SCENARIOS_DIR = Path(__file__).resolve().parents[3] / "scenarios"
PAPER = SCENARIOS_DIR / "paper.toml"
RING6 = SCENARIOS_DIR / "ring6.toml"
SERIES = ("x", "v", "u", "w_hat", "w", "error")


def _same(a, b) -> None:
    for s in SERIES:
        assert np.array_equal(getattr(a, s), getattr(b, s), equal_nan=True), s
    for ta, tb in zip(a.trigger_ticks, b.trigger_ticks, strict=True):
        assert np.array_equal(ta, tb)


@pytest.mark.zenoh
@pytest.mark.parametrize("path, sets, mode, per", [
    # the paper's asymmetric graph (agent 2 hears only 0, agent 3 only 1), through the router
    (PAPER, ["time.duration=0.3"], "client", None),
    # six followers, peer mesh, 2 and 3 per process (one thread drives each group)
    (RING6, ["time.duration=0.2"], "peer", None),
    (RING6, ["time.duration=0.2"], "peer", 3),
    (RING6, ["time.duration=0.2"], "client", 2),
])
def test_neighbour_sync_equals_reference_and_the_coordinator_clock(path, sets, mode, per, tmp_path):
    scenario = load_scenario(path, sets)
    ref = reference.run_reference(scenario)
    clocked = run_distributed(scenario, topology=Topology(mode=mode), clock=ClockOptions("coordinator"),
                              output=Output(figures=False))
    run = run_distributed(scenario, topology=Topology(mode=mode, agents_per_process=per),
                          clock=ClockOptions("neighbours"), output=Output(tmp_path / "run", figures=False))
    res = run.sim_result(scenario)
    _same(res, ref)
    for key in ("state_messages_sent", "state_messages_offered", "state_payload_bytes"):
        assert run.traffic[key] == clocked.traffic[key], key
    n, k = scenario.n_followers, scenario.n_ticks
    # one grant; per follower a quiet note every tick it did not broadcast (clock plane; a
    # State stands for its tick's note), and its progress acknowledgements (every
    # PROGRESS_EVERY ticks and the last tick)
    progress = n * (k // PROGRESS_EVERY + (1 if k % PROGRESS_EVERY else 0))
    assert run.traffic["sync"]["grants_sent"] == 1
    assert run.traffic["sync"]["acks_sent"] == n * k - run.traffic["state_messages_sent"] + progress
    assert run.traffic["sync_messages"] < clocked.traffic["sync_messages"]
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["complete"] is True and manifest["sync"] == "neighbours"


def test_neighbour_sync_takes_every_scenario():
    """Faults and the Section 6 extensions run under either clock (the receiving end
    decides drops and delays; ``tests/runtime/lockstep/test_neighbour_faults.py``); an unknown clock
    is refused."""
    faulted = load_scenario(RING6, ["time.duration=0.2", "faults.loss=0.1", "faults.crash=[{agent=1, time=0.1}]",
                                    "controller.predictor=true"])
    assert check_sync(faulted, "neighbours") == "neighbours"
    assert check_sync(faulted, "coordinator") == "coordinator"
    with pytest.raises(ValueError, match="neither"):
        check_sync(load_scenario(RING6), "gossip")


def test_cli_refuses_an_unknown_clock():
    import subprocess
    r = subprocess.run([sys.executable, "-c", "from zenform.cli.main import main; main()", "run", str(RING6),
                        "--set", "faults.loss=0.1", "--sync", "gossip"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "--sync" in r.stderr


@pytest.mark.zenoh
def test_multihost_commands_under_neighbour_sync(tmp_path, reaped):
    """``zenform router`` / ``coordinator --sync neighbours`` / ``agent --sync neighbours`` as
    separate processes on loopback: the run directory equals the reference engine."""
    import subprocess
    import time

    from zenform.runtime.results.rundir import load_manifest_and_result
    from zenform.runtime.transport.zenoh_transport import loopback_endpoint

    sets = ["time.duration=0.3"]
    endpoint = loopback_endpoint()
    zen = [sys.executable, "-c", "from zenform.cli.main import main; main()"]
    secret = tmp_path / "secret"
    common = ["--set", sets[0], "--connect", endpoint, "--secret-file", str(secret), "--sync", "neighbours"]
    reaped(subprocess.Popen(zen + ["router", "--listen", endpoint],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE))
    coord = reaped(subprocess.Popen(zen + ["coordinator", str(PAPER), "--run-id", "nbr1", "--out",
                                           str(tmp_path / "run"), "--no-figures", *common],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    deadline = time.monotonic() + 30
    while not secret.exists() and time.monotonic() < deadline:   # the coordinator writes it
        time.sleep(0.05)
    agents = [reaped(subprocess.Popen(zen + ["agent", str(PAPER), "--id", str(i), "--run-id", "nbr1", *common],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
              for i in range(4)]
    out, err = coord.communicate(timeout=180)
    assert coord.returncode == 0, err
    for a in agents:
        a_out, a_err = a.communicate(timeout=30)
        assert a.returncode == 0, a_err
    ref = reference.run_reference(load_scenario(PAPER, sets))
    manifest, dist = load_manifest_and_result(tmp_path / "run")
    assert manifest["complete"] is True and manifest["sync"] == "neighbours"
    _same(dist, ref)
