"""The real node and coordinator code on the in-process transport (threads and queues, no
Zenoh), against the reference engine; and plug-in broadcast lengths B != 6, in process and
over Zenoh."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from zenform.runtime.launch.in_process import run_in_process
from zenform.runtime.launch.outcome import assemble_run
from zenform.runtime.transport.memory import Hub, matches
from zenform.runtime.wire import codec, protocol
from zenform_dummy_agent import DummyAgent, ScalarAgent, WideAgent, ring

PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"


def _run(scenario, **kw):
    report = run_in_process(scenario, **kw)
    return assemble_run(scenario, report, endpoint="inproc", processes=[], wall_s=0.0)


def reference_loop(scenario, factory):
    """A broadcast at the end of tick k is held from tick k+1: the in-process semantics."""
    agents = [factory(scenario, i) for i in range(scenario.n_followers)]
    last = [a.initial_broadcast() for a in agents]
    ticks = [[] for _ in agents]
    for k in range(scenario.n_ticks):
        held = [np.array([last[j] for j in a.neighbours]).reshape(len(a.neighbours), -1) for a in agents]
        fired = [a.step(k, h) for a, h in zip(agents, held)]
        for i, f in enumerate(fired):
            if f:
                last[i] = agents[i].broadcast()
                ticks[i].append(k)
    return agents, ticks


def test_key_matching_is_by_chunk():
    assert matches("zenform/r/agent/*/ack", "zenform/r/agent/12/ack")
    assert not matches("zenform/r/agent/*/ack", "zenform/r/agent/12/state")
    assert not matches("zenform/r/agent/*", "zenform/r/agent/1/ack")


def test_presence_has_history_and_goes_with_its_participant():
    hub = Hub()
    a, b = hub.transport(), hub.transport()
    a.token("zenform/r/alive/agent/1")
    seen = b.presence("zenform/r/alive/agent/*")
    assert seen.try_recv() == ("zenform/r/alive/agent/1", True)
    a.__exit__(None, None, None)
    assert seen.try_recv() == ("zenform/r/alive/agent/1", False)
    sub = b.subscriber("k/x")
    a2 = hub.transport()
    a2.wake("k/x", b"w")                   # process-local: not b's
    a2.publisher("k/x").put(b"p")
    assert sub.try_recv() == b"p" and sub.try_recv() is None


@pytest.mark.parametrize("sync", [protocol.COORDINATOR, protocol.NEIGHBOURS])
def test_paper_scenario_in_process_equals_the_reference(sync):
    reference = pytest.importorskip("zenform.runtime.engine.reference")
    from zenform.agents.scenario import load_scenario

    scenario = load_scenario(PAPER, ["time.duration=0.2"])
    assert scenario.n_followers == 4
    ref = reference.run_reference(scenario)
    run = _run(scenario, sync=sync).sim_result(scenario)
    for name in ("x", "v", "u"):
        # bit-identical: the same agent code on the same float64 inputs in the same order
        assert np.array_equal(getattr(run, name), getattr(ref, name), equal_nan=True), name
    for a, b in zip(run.trigger_ticks, ref.trigger_ticks, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("factory", [ScalarAgent, WideAgent, DummyAgent], ids=["B1", "B10", "B6"])
@pytest.mark.parametrize("threads", [1, 2])
def test_any_broadcast_length_in_process(factory, threads):
    scenario = ring(5, 200, seed=3, threshold=0.02)
    agents, ticks = reference_loop(scenario, factory)
    run = _run(scenario, agent_factory=factory, threads=threads)
    for i, a in enumerate(agents):
        assert np.array_equal(run.histories[i]["x"], a.history()["x"], equal_nan=True), i
        assert run.trigger_ticks[i] == ticks[i]
    assert 0 < run.traffic["state_messages_sent"] < run.traffic["periodic_baseline_messages"]
    b = factory.B if hasattr(factory, "B") else 6
    per = run.traffic["per_agent"]["0"]
    assert per["state_payload_bytes_sent"] == sum(
        codec.state_size("inproc", 0, k, s + 1, b) for s, k in enumerate(ticks[0]))


def test_a_state_of_the_wrong_length_is_rejected_as_malformed():
    kind = protocol.admit_state(codec.State("r", 1, 0, 1, (0.0,) * 5), 1, last_seq=0, pending=False,
                                k=1, n_ticks=10, length=6)
    assert kind == "malformed"
    assert protocol.admit_state(codec.State("r", 1, 0, 1, (0.0,) * 6), 1, last_seq=0, pending=False,
                                k=1, n_ticks=10, length=6) is None


@pytest.mark.zenoh
def test_any_broadcast_length_over_zenoh():
    from zenform.runtime.launch.launcher import run_distributed
    from zenform.runtime.lockstep.options import Progress

    scenario = ring(4, 150, seed=5, threshold=0.02)
    agents, ticks = reference_loop(scenario, WideAgent)
    seen, said = [], []
    run = run_distributed(scenario, agent_factory=WideAgent,
                          progress=Progress(seen.append, interval=0.0, status=said.append))
    # a law without a kernel (no ``warm_up``) is not said to compile one (issue 22, item 10)
    assert said[:1] == ["starting 4 processes"] and said[-1] == "tick 0"
    assert len(said) > 2 and all(s.startswith("waiting for agents ") and s.endswith("/4") for s in said[1:-1])
    for i, a in enumerate(agents):
        assert np.array_equal(run.histories[i]["x"], a.history()["x"], equal_nan=True), i
        assert run.trigger_ticks[i] == ticks[i]
    assert seen[-1]["state_bytes"] == run.traffic["state_payload_bytes"]
    assert run.traffic["rejected"] == {}


def test_the_in_process_run_never_imports_zenoh():
    import subprocess
    import sys

    code = ("import sys; sys.path.insert(0, {here!r}); from zenform_dummy_agent import DummyAgent, ring; "
            "from zenform.runtime.launch.in_process import run_in_process; "
            "r = run_in_process(ring(3, 30), agent_factory=DummyAgent); "
            "print(len(r.results), 'zenoh' in sys.modules)")
    code = code.format(here=str(Path(__file__).resolve().parents[3] / "tests" / "programs"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-2:] == ["3", "False"]


CONSENSUS = PAPER.parent / "consensus.toml"


@pytest.mark.parametrize("sets", [[], ["faults.loss=0.3", "faults.tau_max=0.02"]], ids=["plain", "faults"])
def test_a_plug_in_law_in_process_equals_the_reference(sets):
    """The scenario's own ``[agent] class`` (B = 1 here) through the default factory, also
    through the fault inbox (no predictor: that is the paper's)."""
    pytest.importorskip("zenform.agents.laws.consensus")
    reference = pytest.importorskip("zenform.runtime.engine.reference")
    from zenform.agents.scenario import load_scenario

    if not CONSENSUS.exists():
        pytest.skip("no scenarios/consensus.toml")
    scenario = load_scenario(CONSENSUS, ["time.duration=1.0", *sets])
    ref = reference.run_reference(scenario)
    dist = _run(scenario)
    run = dist.sim_result(scenario)
    for name in ("x", "error"):
        assert np.array_equal(getattr(run, name), getattr(ref, name), equal_nan=True), name
    for a, b in zip(run.trigger_ticks, ref.trigger_ticks, strict=True):
        assert np.array_equal(a, b)
    if sets:
        from zenform.runtime.network import faults
        assert np.array_equal(faults.event_array(dist.fault_events), ref.fault_events)
        assert len(ref.fault_events) > 0


@pytest.mark.zenoh
@pytest.mark.parametrize("sync", [protocol.COORDINATOR, protocol.NEIGHBOURS])
def test_in_process_and_zenoh_give_the_same_run(sync):
    from zenform.runtime.launch.launcher import run_distributed
    from zenform.runtime.launch.options import Credentials
    from zenform.runtime.lockstep.options import ClockOptions

    scenario = ring(4, 200, seed=2, threshold=0.03)
    a = _run(scenario, agent_factory=DummyAgent, sync=sync)
    b = run_distributed(scenario, agent_factory=DummyAgent, clock=ClockOptions(sync),
                        credentials=Credentials(run_id="inproc"))  # same bytes
    for i in range(scenario.n_followers):
        for name, arr in b.histories[i].items():
            assert np.array_equal(a.histories[i][name], arr, equal_nan=True), (i, name)
        assert a.trigger_ticks[i] == b.trigger_ticks[i]
    for key in ("state_messages_sent", "state_messages_offered", "state_payload_bytes",
                "sync_messages", "rejected"):
        assert a.traffic[key] == b.traffic[key], key
