"""Scale mode at a size CI affords: 24 followers, 8 per process (or ``auto``), on sessions
shared per process, equal to ``zenform sim`` bit for bit under both clocks, also with loss
and delay faults; the ``auto`` rule; the shared sessions' endpoints."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("zenform.agents.agent")
reference = pytest.importorskip("zenform.runtime.engine.reference")

from zenform.agents import graphs  # noqa: E402
from zenform.agents.scenario import scenario_from_dict  # noqa: E402
from zenform.runtime.launch.launcher import check_agents_per_process, per_process_note, run_distributed  # noqa: E402
from zenform.runtime.launch.options import (  # noqa: E402
    AUTO,
    Credentials,  # noqa: E402
    Output,
    Topology,
    agents_per_process,
    auto_per_process,
)
from zenform.runtime.launch.spawn import NodeSpec, shared_endpoints  # noqa: E402
from zenform.runtime.lockstep.options import ClockOptions  # noqa: E402

SCENARIOS_DIR = Path(__file__).resolve().parents[3] / "scenarios"
SERIES = ("x", "v", "u", "w_hat", "w", "error")
N = 24
LOSS_DELAY = {"loss": 0.2, "delay_ticks": 2}


def swarm(n: int, graph: str = "ring", duration: float = 0.1, faults: dict | None = None):
    """The paper's law on a generated graph of ``n`` followers (as bench/scale.py builds it)."""
    base = tomllib.loads((SCENARIOS_DIR / "paper.toml").read_text())
    adj = graphs.ring(n, 1) if graph == "ring" else graphs.k_nearest(n, 3, 0)
    adj, b = graphs.with_leader(adj, leader_every=8)
    data = graphs.swarm_data(base, n, adj, b, radius=0.5 + 0.02 * n)
    data["time"]["duration"] = duration
    if faults:
        data["faults"] = dict(faults)
    return scenario_from_dict(data, f"{graph}-{n}")


def _same(a, b) -> None:
    for s in SERIES:
        assert np.array_equal(getattr(a, s), getattr(b, s), equal_nan=True), s
    assert len(a.trigger_ticks) == len(b.trigger_ticks)
    for ta, tb in zip(a.trigger_ticks, b.trigger_ticks, strict=True):
        assert np.array_equal(ta, tb)


@pytest.mark.zenoh
@pytest.mark.parametrize("sync, graph, faults, per", [
    ("coordinator", "ring", None, 8),
    ("neighbours", "k_nearest", None, 8),
    ("coordinator", "k_nearest", LOSS_DELAY, AUTO),
    ("neighbours", "ring", LOSS_DELAY, 8),
])
def test_group_of_eight_equals_sim(sync, graph, faults, per, tmp_path):
    scenario = swarm(N, graph, faults=faults)
    ref = reference.run_reference(scenario)
    out = tmp_path / "run"
    run = run_distributed(scenario, topology=Topology(agents_per_process=per), clock=ClockOptions(sync),
                          output=Output(out, figures=False))
    _same(run.sim_result(scenario), ref)
    k = check_agents_per_process(scenario, per, cores=None)
    manifest = json.loads((out / "manifest.json").read_text())
    hosts = [p for p in manifest["processes"] if p["role"] == "agents"]
    assert [p["indices"] for p in hosts] == [list(range(s, min(s + k, N))) for s in range(0, N, k)]
    assert manifest["agents_per_process"]["k"] == k and manifest["agents_per_process"]["asked"] == per
    traffic = json.loads((out / "traffic.json").read_text())
    assert traffic["state_messages_sent"] == sum(len(t) for t in ref.trigger_ticks)
    links = traffic["per_link"].values()
    same = sum(v["delivered"] for v in links if v["sender"] // k == v["receiver"] // k)
    assert traffic["state_messages_in_process"] == same > 0
    assert traffic["state_messages_over_socket"] == traffic["state_messages_offered"] - same > 0
    if faults:
        assert traffic["state_messages_dropped"] > 0


def test_auto_rule():
    assert auto_per_process(4, 2) == 1 and auto_per_process(8, 2) == 1        # small: a process each
    assert auto_per_process(9, 2) == 3 and auto_per_process(16, 2) == 4
    assert auto_per_process(1000, 2) == 250 and auto_per_process(1024, 2) == 256
    assert auto_per_process(1024, 8) == 64
    assert -(-1000 // auto_per_process(1000, 2)) == 4                          # 4 processes on 2 cores
    assert agents_per_process("auto") == AUTO and agents_per_process("3") == 3 and agents_per_process(None) == 1
    for bad in ("0", "two", 0, 1.5, "-1"):
        with pytest.raises(ValueError):
            agents_per_process(bad)
    with pytest.raises(ValueError):
        Topology(agents_per_process="many")


def test_auto_under_crash_faults_is_one_process_each():
    crashing = swarm(N, faults={"crash": [{"agent": 1, "time": 0.05}]})
    assert check_agents_per_process(crashing, AUTO, cores=2) == 1
    assert check_agents_per_process(swarm(N), AUTO, cores=2) == 6
    note = per_process_note(swarm(N), AUTO, 6)
    assert note["k"] == 6 and note["processes"] == 4 and "rule" in note and note["cores"] >= 1
    assert per_process_note(swarm(N), 8, 8) == {"asked": 8, "k": 8, "processes": 3}


def test_shared_endpoints():
    cred = Credentials("r1", b"s" * 32)
    same = [NodeSpec(i, cred, connect={"control": ["tcp/127.0.0.1:1"], "clock": ["tcp/127.0.0.1:2"]})
            for i in range(3)]
    assert shared_endpoints(same) == (None, same[0].connect)
    ep = [f"tcp/127.0.0.1:{100 + i}" for i in range(4)]
    coord = "tcp/127.0.0.1:99"
    mesh = [NodeSpec(i, cred, mode="peer", listen={"control": ep[i], "clock": None},
                     connect={"control": ep[:i], "clock": [coord]}) for i in (2, 3)]
    listen, connect = shared_endpoints(mesh)
    assert listen == {"control": [ep[2], ep[3]], "clock": []}
    # follower 3's link to 2 stays inside the process's session; both links to 0 and 1 are one each
    assert connect == {"control": [ep[0], ep[1]], "clock": [coord]}


@pytest.mark.parametrize("sync, faults", [("coordinator", None), ("neighbours", LOSS_DELAY)])
def test_group_driver_steps_the_group_once_per_tick(sync, faults, monkeypatch):
    """One driver steps all the nodes of a thread as one group (the lanes), every tick,
    with the same result as ``zenform sim`` (the real node code on in-process hubs)."""
    from zenform.agents import group_step
    from zenform.runtime.launch import in_process, spawn
    from zenform.runtime.launch.outcome import assemble_run

    calls: list[int] = []

    def counting(agents):
        step = group_step.group_stepper(agents)
        assert step is not None, "the paper's law on lanes applies here"
        return lambda k, helds: (calls.append(k), step(k, helds))[1]

    monkeypatch.setattr(spawn, "group_stepper", counting)
    monkeypatch.setattr(in_process, "run_nodes", lambda sc, nodes: spawn.run_nodes(sc, nodes, group=True))
    scenario = swarm(12, "k_nearest", duration=0.05, faults=faults)
    report = in_process.run_in_process(scenario, sync=sync, threads=2)
    run = assemble_run(scenario, report, endpoint=None, processes=[], wall_s=1.0)
    _same(run.sim_result(scenario), reference.run_reference(scenario))
    assert sorted(calls) == sorted(list(range(scenario.n_ticks)) * 2)     # two groups, each tick once
