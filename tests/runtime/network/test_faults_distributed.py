"""Under faults the distributed runtime still equals the in-process engine, bit for bit:
the same DelayLine decisions at each receiving end, and a crash is a real SIGKILL."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.launch.launcher import run_distributed
from zenform.runtime.launch.options import Output
from zenform.runtime.results.rundir import load_fault_events

pytestmark = pytest.mark.zenoh
PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"

CASES = {
    # 0.3 s: the transient, where every follower broadcasts often; loss, random delay with
    # reordering, and the predictor
    "loss-delay-predictor": ["time.duration=0.3", "faults.loss=0.3", "faults.tau_max=0.005",
                             "controller.predictor=true"],
    # a crash (SIGKILL) with loss and the loss-aware trigger
    "crash": ["time.duration=0.3", "faults.crash=[{agent=1, time=0.1}]", "faults.loss=0.1",
              "trigger.loss_compensation=linear"],
}


@pytest.mark.parametrize("name", list(CASES))
def test_distributed_equals_reference_under_faults(name, tmp_path):
    scenario = load_scenario(PAPER, CASES[name])
    ref = run_reference(scenario)
    run = run_distributed(scenario, output=Output(tmp_path / "run", figures=False))
    dist = run.sim_result(scenario)
    for series in ("x", "v", "u", "w_hat", "w", "error"):
        assert np.array_equal(getattr(dist, series), getattr(ref, series), equal_nan=True), series
    for i in range(scenario.n_followers):
        assert np.array_equal(dist.trigger_ticks[i], ref.trigger_ticks[i])
    # the agents' live fault logs equal the engine's, and the record on disk
    assert np.array_equal(run.fault_events, ref.fault_events)
    assert np.array_equal(load_fault_events(tmp_path / "run"), ref.fault_events)
    traffic = json.loads((tmp_path / "run" / "traffic.json").read_text())
    assert traffic["state_messages_dropped"] == ref.info["faults"]["state_messages_dropped"] > 0
    assert traffic["state_messages_delayed"] == ref.info["faults"]["state_messages_delayed"]
    if name == "crash":
        manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
        assert manifest["complete"] is True
        killed = [p for p in manifest["processes"] if p.get("crashed")]
        assert [(p["index"], p["signal"], p["killed_at_tick"]) for p in killed] == [(1, "SIGKILL", 100)]
        assert traffic["crashed"][0]["exitcode"] == -9       # killed by signal 9
        assert np.isnan(dist.x[101:, 1]).all() and np.isfinite(dist.x[:, [0, 2, 3]]).all()
