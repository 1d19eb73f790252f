"""The real FollowerAgent over Zenoh equals the in-process reference engine, bit for bit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("zenform.agents.agent")
reference = pytest.importorskip("zenform.runtime.engine.reference")

from zenform.agents.scenario import load_scenario  # noqa: E402
from zenform.runtime.launch.launcher import run_distributed  # noqa: E402
from zenform.runtime.launch.options import Output, Topology  # noqa: E402
from zenform.runtime.results.rundir import load_manifest_and_result  # noqa: E402

pytestmark = pytest.mark.zenoh
SCENARIOS_DIR = Path(__file__).resolve().parents[3] / "scenarios"
PAPER = SCENARIOS_DIR / "paper.toml"

SCENARIOS = {
    # 0.3 s of the paper scenario: 300 ticks, covers the transient where agents trigger
    # often; through the router (client mode: states take two hops)
    "paper-client": (PAPER, ["time.duration=0.3"], "client"),
    # another graph: a directed ring with one leader-linked follower
    "ring4-peer": (PAPER, ["time.duration=0.2", "graph.adjacency=[[0,0,0,1],[1,0,0,0],[0,1,0,0],[0,0,1,0]]",
                           "graph.leader=[1,0,0,0]"], "peer"),
    # the second scenario file: six followers, a directed ring with chords, two leader links,
    # a circle leader; 1 s = 1,000 ticks (the paper scenario's 2 s are in test_cli_distributed)
    "ring6-peer": (SCENARIOS_DIR / "ring6.toml", ["time.duration=1.0"], "peer"),
}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_distributed_equals_reference(name, tmp_path):
    path, sets, mode = SCENARIOS[name]
    scenario = load_scenario(path, sets)
    ref = reference.run_reference(scenario)
    run = run_distributed(scenario, topology=Topology(mode=mode), output=Output(tmp_path / "run", figures=False))
    dist = run.sim_result(scenario)
    for series in ("x", "v", "u", "w_hat", "w", "error"):
        # bit-identical: the same agent code on the same float64 inputs in the same order
        assert np.array_equal(getattr(dist, series), getattr(ref, series), equal_nan=True), series
    for i in range(scenario.n_followers):
        assert np.array_equal(dist.trigger_ticks[i], ref.trigger_ticks[i])
    assert run.traffic["state_messages_sent"] == sum(len(k) for k in ref.trigger_ticks)
    # every broadcast reaches every listener exactly once, on every directed link
    fan = scenario.adjacency > 0
    assert run.traffic["state_messages_offered"] == sum(
        len(ref.trigger_ticks[j]) * int(fan[:, j].sum()) for j in range(scenario.n_followers))
    manifest, loaded = load_manifest_and_result(tmp_path / "run")
    assert manifest["complete"] is True and manifest["engine"] == "distributed"
    assert manifest["transport_mode"] == mode
    assert manifest["key_prefix"] == f"zenform/{run.run_id}"
    assert [p["role"] for p in manifest["processes"]].count("agent") == scenario.n_followers
    traffic = json.loads((tmp_path / "run" / "traffic.json").read_text())
    assert traffic["state_messages_sent"] == run.traffic["state_messages_sent"]
    assert np.array_equal(loaded.x, ref.x)
