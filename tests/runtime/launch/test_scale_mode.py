"""Scale mode (K agents per OS process) equals process-per-agent and the reference, bit for bit."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("zenform.agents.agent")
reference = pytest.importorskip("zenform.runtime.engine.reference")

from zenform.agents import graphs  # noqa: E402
from zenform.agents.scenario import load_scenario  # noqa: E402
from zenform.runtime.launch.launcher import check_agents_per_process, run_distributed  # noqa: E402
from zenform.runtime.launch.options import Output, Topology  # noqa: E402

SCENARIOS_DIR = Path(__file__).resolve().parents[3] / "scenarios"
RING6 = SCENARIOS_DIR / "ring6.toml"
SERIES = ("x", "v", "u", "w_hat", "w", "error")


def _same(a, b) -> None:
    for s in SERIES:
        assert np.array_equal(getattr(a, s), getattr(b, s), equal_nan=True), s
    assert len(a.trigger_ticks) == len(b.trigger_ticks)
    for ta, tb in zip(a.trigger_ticks, b.trigger_ticks):
        assert np.array_equal(ta, tb)


@pytest.mark.zenoh
def test_scale_mode_equals_process_per_agent_and_reference(tmp_path):
    scenario = load_scenario(RING6, ["time.duration=0.2"])
    ref = reference.run_reference(scenario)
    base = run_distributed(scenario, output=Output(figures=False))
    base_res = base.sim_result(scenario)
    _same(base_res, ref)
    keys = ("state_messages_sent", "state_messages_offered", "sync_messages")
    for k, mode in ((2, "client"), (3, "peer")):
        run = run_distributed(scenario, topology=Topology(mode=mode, agents_per_process=k),
                              output=Output(tmp_path / f"k{k}", figures=False))
        res = run.sim_result(scenario)
        _same(res, ref)
        _same(res, base_res)
        for key in keys:
            assert run.traffic[key] == base.traffic[key], (k, key)
        manifest = json.loads((tmp_path / f"k{k}" / "manifest.json").read_text())
        hosts = [p for p in manifest["processes"] if p["role"] == "agents"]
        assert [p["indices"] for p in hosts] == [list(range(s, min(s + k, 6))) for s in range(0, 6, k)]
        assert not [p for p in manifest["processes"] if p["role"] == "agent"]
        assert len({p["pid"] for p in hosts}) == len(hosts)
        assert manifest["complete"] is True


def test_scale_mode_refuses_crash_faults():
    scenario = load_scenario(RING6, ["time.duration=0.2", "faults.crash=[{agent=1, time=0.1}]"])
    with pytest.raises(ValueError, match="crash"):
        check_agents_per_process(scenario, 2)
    assert check_agents_per_process(scenario, 1) == 1
    with pytest.raises(ValueError):
        check_agents_per_process(load_scenario(RING6), 0)


def test_cli_refuses_crash_with_scale_mode():
    import subprocess
    r = subprocess.run([sys.executable, "-c", "from zenform.cli.main import main; main()", "run", str(RING6), "--set",
                        "faults.crash=[{agent=1, time=0.1}]", "--agents-per-process", "2"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "crash" in r.stderr


@pytest.mark.parametrize("make", [lambda: graphs.with_leader(graphs.ring(20, 2)),
                                  lambda: graphs.with_leader(graphs.random_geometric(40, 0.15, 3)),
                                  lambda: graphs.with_leader(graphs.k_nearest(30, 3, 1))])
def test_graphs_are_valid_scenarios(make):
    import tomllib

    from zenform.agents.scenario import scenario_from_dict
    adj, b = make()
    n = adj.shape[0]
    assert adj.shape == (n, n) and b.shape == (n,)
    assert not np.diag(adj).any() and b.any()
    data = graphs.swarm_data(tomllib.loads((SCENARIOS_DIR / "paper.toml").read_text()), n, adj, b)
    sc = scenario_from_dict(data)          # validates the spanning tree rooted at the leader
    assert sc.n_followers == n
    assert np.array_equal(np.asarray(sc.adjacency) > 0, adj > 0)


def test_graph_shapes():
    adj, _ = graphs.with_leader(graphs.ring(8, 1))
    assert (adj.sum(axis=1) == 2).all() and np.array_equal(adj, adj.T)
    adj, _ = graphs.with_leader(graphs.k_nearest(10, 4, 0))
    assert (adj.sum(axis=1) == 4).all()
    a1, b1 = graphs.with_leader(graphs.random_geometric(25, 0.3, 7))
    a2, b2 = graphs.with_leader(graphs.random_geometric(25, 0.3, 7))
    assert np.array_equal(a1, a2) and np.array_equal(b1, b2) and np.array_equal(a1, a1.T)
