"""Liveliness is authenticated: a process without the run secret that forges every agent's
and the coordinator's tokens, before and during a run, can neither start the coordinator nor
stop an agent (``protocol`` "Membership": a sealed ``Hello`` admits, a token is a hint).
Over real Zenoh on loopback; every process a test starts is reaped by it."""

from __future__ import annotations

import multiprocessing as mp
import time

import pytest

from tests.runtime.launch.test_reliability_distributed import reap
from tests.runtime.launch.test_runtime_distributed import check_equal_to_reference
from zenform.runtime.errors import StartupTimeout
from zenform.runtime.launch.launcher import run_distributed
from zenform.runtime.launch.options import Credentials, Topology
from zenform.runtime.launch.standalone import run_router
from zenform.runtime.lockstep.coordinator import Coordinator
from zenform.runtime.lockstep.options import ClockOptions, Timeouts
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.wire import codec
from zenform_dummy_agent import DummyAgent, ring
from zenform_forger import forger_main

pytestmark = pytest.mark.zenoh
CTX = mp.get_context("spawn")


def _router():
    endpoint = transport.loopback_endpoint()
    p = CTX.Process(target=run_router, args=([endpoint],), daemon=True)
    p.start()
    return p, endpoint


def _forger(endpoint: str, run_id: str, n: int):
    stop, declared, cycles = CTX.Event(), CTX.Event(), CTX.Value("q", 0)
    p = CTX.Process(target=forger_main, args=(endpoint, run_id, n, stop, declared, cycles), daemon=True)
    p.start()
    assert declared.wait(30), "the forger did not start"
    return p, stop, cycles


@pytest.mark.parametrize("sync", ["coordinator", "neighbours"])
def test_forged_tokens_before_and_during_a_run_change_nothing(sync):
    """Before the fix the coordinator started on the forged ``ready`` tokens, the agents
    missed tick 0 and the run hung as long as the forgeries lived, then aborted with "agent 0
    lost at tick 0". Now it waits for the agents' sealed Hellos and ignores the flicker."""
    scenario = ring(4, 1500)
    router, endpoint = _router()
    forger = stop = None
    try:
        forger, stop, cycles = _forger(endpoint, "forged1", 4)
        t0 = time.monotonic()
        run = run_distributed(scenario, agent_factory=DummyAgent, topology=Topology(connect=[endpoint]),
                              clock=ClockOptions(sync, timeouts=Timeouts(startup=60.0, wait=5.0)),
                              credentials=Credentials(run_id="forged1"))
        took = time.monotonic() - t0
        flickered = cycles.value
        assert forger.is_alive()       # the forgeries lived through the whole run
    finally:
        if stop is not None:
            stop.set()
        reap(forger, router)
    check_equal_to_reference(scenario, run, sync)    # bit-identical, trigger ticks and traffic
    assert flickered > 20, flickered                 # tokens went and came while it ran
    assert took < 40.0, took                         # no hang on the forged tokens
    # the forger published nothing, so nothing was rejected: tokens carry no payload
    assert run.traffic["rejected_total"] == 0


def test_forged_tokens_without_agents_time_out_at_start_up():
    """No real agent: the coordinator neither starts nor waits past its start-up timeout,
    and the error says the tokens it saw were not enough."""
    router, endpoint = _router()
    forger = stop = None
    try:
        forger, stop, _ = _forger(endpoint, "forged2", 3)
        with transport.open_client(endpoint) as s:
            coord = Coordinator(s, ring(3, 10), run_id="forged2", clock=ClockOptions(timeouts=Timeouts(startup=2.0)),
                                secret=codec.new_secret())
            t0 = time.monotonic()
            with pytest.raises(StartupTimeout) as info:
                coord.run()
            took = time.monotonic() - t0
    finally:
        if stop is not None:
            stop.set()
        reap(forger, router)
    assert 2.0 <= took < 4.0, took
    msg = str(info.value)
    assert "agent 0, agent 1, agent 2 not present after 2 s" in msg
    assert "a token alone does not admit an agent" in msg
    assert info.value.hinted == ["agent 0", "agent 1", "agent 2"]
    assert coord.tick is None and coord.counters.grants_sent == 0   # tick 0 was never granted


# Hellos sealed with another key, flooded with no pause: counted as ``mac``, admit nobody, and
# the start-up deadline holds: tests/runtime/lockstep/test_startup_flood.py.


def test_hello_wire_bytes_are_pinned():
    hello = codec.Hello("r1", 3)
    assert codec.encode_body(hello) == bytes.fromhex("940208a2723103")
    cod = codec.Codec("r1", b"k" * 32)
    assert cod.decode(cod.encode(hello)) == hello
    with pytest.raises(codec.Rejected, match="malformed"):
        body = codec._pack([2, 8, "r1"])
        cod.decode(body + cod.tag(body))


# random bytes as fast as one Python process can put them; forgeries and replays of
# captured traffic at one round (about 30 puts) every 2 ms. (The replaying rogue without a
# pause starves this 2-core machine: the run stalls, usually into a LockstepTimeout, once
# past any deadline: docs/wire-format.md, Floods; open.)
@pytest.mark.parametrize("mode, pause", [("garbage", 0.0), ("mixed", 0.002)])
def test_run_on_a_shared_router_survives_a_flood(mode, pause):
    """A router shared with a process that has no secret and floods the run's keys (random
    bytes as fast as it can, or forgeries and replays of captured traffic): the run equals
    the reference, and what the receivers read of the flood is counted, never more than
    was sent times the fan-out (the count is a lower bound: docs/wire-format.md, Floods)."""
    from zenform_rogue import rogue_main
    scenario = ring(4, 2000)
    router, endpoint = _router()
    stop, sent = CTX.Event(), CTX.Value("q", 0)
    box = {}

    def on_start(info):
        box["p"] = CTX.Process(target=rogue_main, args=(endpoint, info["run_id"], 4, stop, sent),
                               kwargs={"mode": mode, "pause": pause}, daemon=True)
        box["p"].start()

    try:
        run = run_distributed(scenario, agent_factory=DummyAgent, topology=Topology(connect=[endpoint]),
                              clock=ClockOptions("neighbours", timeouts=Timeouts(wait=10.0)), on_start=on_start)
        flooding = box["p"].is_alive()
    finally:
        stop.set()
        reap(box.get("p"), router)
    assert flooding                                  # the flood lasted the whole run
    check_equal_to_reference(scenario, run, "neighbours")
    t = run.traffic
    assert t["rejected_total"] > 0 and set(t["rejected"]) <= set(codec.REJECT_KINDS)
    assert t["rejected_total"] <= sent.get_obj().value * 4     # fan-out at most 4 (raw: see reap)
    assert any(t["rejected_by_receiver"][f"agent {i}"] for i in range(4))
