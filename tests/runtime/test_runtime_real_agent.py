"""The real FollowerAgent over Zenoh equals the in-process reference engine, bit for bit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("zenform.agents.agent")
reference = pytest.importorskip("zenform.runtime.reference")

from zenform.agents.scenario import load_scenario  # noqa: E402
from zenform.runtime.launcher import run_distributed  # noqa: E402
from zenform.runtime.rundir import load_run  # noqa: E402

pytestmark = pytest.mark.zenoh
PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper.toml"

SCENARIOS = {
    # 0.3 s of the paper scenario: 300 ticks, covers the transient where agents trigger often
    "paper": ["time.duration=0.3"],
    # another graph: a directed ring with one leader-linked follower
    "ring": ["time.duration=0.2", "graph.adjacency=[[0,0,0,1],[1,0,0,0],[0,1,0,0],[0,0,1,0]]",
             "graph.leader=[1,0,0,0]"],
}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_distributed_equals_reference(name, tmp_path):
    scenario = load_scenario(PAPER, SCENARIOS[name])
    ref = reference.run_reference(scenario)
    run = run_distributed(scenario, out_dir=tmp_path / "run", figures=False)
    dist = run.sim_result(scenario)
    for series in ("x", "v", "u", "w_hat", "w", "error"):
        # bit-identical: the same agent code on the same float64 inputs in the same order
        assert np.array_equal(getattr(dist, series), getattr(ref, series), equal_nan=True), series
    for i in range(scenario.n_followers):
        assert np.array_equal(dist.trigger_ticks[i], ref.trigger_ticks[i])
    assert run.traffic["state_messages_sent"] == sum(len(k) for k in ref.trigger_ticks)
    manifest, loaded = load_run(tmp_path / "run")
    assert manifest["complete"] is True and manifest["engine"] == "distributed"
    assert manifest["key_prefix"] == f"zenform/{run.run_id}"
    assert [p["role"] for p in manifest["processes"]].count("agent") == scenario.n_followers
    traffic = json.loads((tmp_path / "run" / "traffic.json").read_text())
    assert traffic["state_messages_sent"] == run.traffic["state_messages_sent"]
    assert np.array_equal(loaded.x, ref.x)
