"""The coordinator's start-up wait stays bounded under a flood of forged ``Hello``s.

A process of its own puts every agent's ``Hello``, sealed with a wrong key, with no pause at
all. Before the fix the admission loop's batch counted only *valid* messages, so a flood of
rejected ones kept it reading and a 1.5 s start-up timeout arrived after 25-150 s on this
2-core machine. Now it reads at most ``admission.HELLO_BATCH`` payloads between deadline
checks. Over real Zenoh on loopback; every process a test starts is reaped by it."""

from __future__ import annotations

import multiprocessing as mp
import time

import numpy as np
import pytest

from tests.runtime.launch.test_reliability_distributed import reap
from tests.runtime.launch.test_runtime_distributed import in_process
from zenform.runtime.errors import StartupTimeout
from zenform.runtime.launch.launcher import run_distributed
from zenform.runtime.launch.options import Credentials, Output, Topology
from zenform.runtime.launch.standalone import run_router
from zenform.runtime.lockstep.admission import HELLO_BATCH, read_batch
from zenform.runtime.lockstep.coordinator import Coordinator
from zenform.runtime.lockstep.options import ClockOptions, Timeouts
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys
from zenform_dummy_agent import DummyAgent, ring

pytestmark = pytest.mark.zenoh
CTX = mp.get_context("spawn")


def counted_hello_flood(endpoint: str, run_id: str, n: int, stop, ready, sent) -> None:
    """Until ``stop``: every agent's ``Hello`` sealed with a wrong key, with no pause;
    ``sent`` (``mp.Value('q')``) ends holding how many were put."""
    keys, wrong = Keys(run_id), codec.Codec(run_id, b"\x55" * 32)
    with transport.open_client(endpoint) as s:
        pubs = [(transport.publisher(s, keys.hello(i)), wrong.encode(codec.Hello(run_id, i)))
                for i in range(n)]
        ready.set()
        puts = 0
        while not stop.is_set():
            for pub, payload in pubs:
                pub.put(payload)
            puts += len(pubs)
            if puts % 4096 == 0:
                sent.value = puts
        sent.value = puts


def _flooded_router(run_id: str, n: int):
    endpoint = transport.loopback_endpoint()
    router = CTX.Process(target=run_router, args=([endpoint],), daemon=True)
    router.start()
    stop, ready, sent = CTX.Event(), CTX.Event(), CTX.Value("q", 0)
    flood = CTX.Process(target=counted_hello_flood, args=(endpoint, run_id, n, stop, ready, sent),
                        daemon=True)
    flood.start()
    assert ready.wait(30), "the flood did not start"
    time.sleep(0.5)                 # flooding before the coordinator subscribes
    return router, endpoint, flood, stop, sent


def test_startup_timeout_holds_under_a_wrong_key_hello_flood():
    router, endpoint, flood, stop, sent = _flooded_router("flood1", 2)
    try:
        with transport.open_client(endpoint) as s:
            coord = Coordinator(s, ring(2, 10), run_id="flood1", clock=ClockOptions(timeouts=Timeouts(startup=1.5)),
                                secret=codec.new_secret())
            t0 = time.monotonic()
            with pytest.raises(StartupTimeout, match="agent 0, agent 1 not present after 1.5 s"):
                coord.run()
            took = time.monotonic() - t0
        flooding = flood.is_alive()
    finally:
        stop.set()
        flood.join(timeout=10)
        reap(flood, router)
    assert flooding                      # the flood lasted the whole wait
    assert took < 1.5 + 3.0, took
    assert coord.admitted == set() and coord.tick is None
    rejected = coord.codec.counts()
    assert set(rejected) == {"mac"}, rejected
    assert rejected["mac"] > HELLO_BATCH          # it did read the flood, more than one pass
    assert rejected["mac"] <= sent.value, (rejected, sent.value)


def test_real_agents_are_admitted_through_a_hello_flood():
    """The same flood on the run's hello keys: the agents' sealed Hellos still get through
    (queued behind the flood, read in bounded passes) and the run equals the reference."""
    scenario = ring(4, 300)
    router, endpoint, flood, stop, _ = _flooded_router("flood2", 4)
    try:
        run = run_distributed(scenario, agent_factory=DummyAgent, topology=Topology(connect=[endpoint]),
                              clock=ClockOptions("neighbours", timeouts=Timeouts(startup=60.0)),
                              output=Output(figures=False), credentials=Credentials(run_id="flood2"))
        flooding = flood.is_alive()
    finally:
        stop.set()
        flood.join(timeout=10)
        reap(flood, router)
    assert flooding
    agents, _ = in_process(scenario)           # bit-identical to the in-process reference
    for i, a in enumerate(agents):
        for name, ref in a.history().items():
            assert np.array_equal(run.histories[i][name], ref, equal_nan=True), (i, name)
    assert run.traffic["rejected"].get("mac", 0) > 0        # the coordinator read some of it


class _Queue:
    def __init__(self, payloads):
        self.items = list(payloads)

    def try_recv(self):
        return self.items.pop(0) if self.items else None


def test_read_batch_is_bounded_by_payloads_not_by_valid_messages():
    good, bad = codec.Codec("r1", b"k" * 32), codec.Codec("r1", b"x" * 32)
    hello = codec.Hello("r1", 0)
    sub = _Queue([bad.encode(hello)] * 10 + [good.encode(hello)] + [b"junk"] * 5)
    valid, read = read_batch(sub, good, 4)
    assert (valid, read) == ([], 4) and good.counts() == {"mac": 4}
    valid, read = read_batch(sub, good, 100)
    assert valid == [hello] and read == 12
    assert good.counts()["mac"] == 10 and sum(good.counts().values()) == 15
    assert read_batch(sub, good, 100) == ([], 0)


class _Endless:
    """A subscriber with junk waiting for ``seconds`` (``count`` says how much was read)."""

    def __init__(self, seconds: float):
        self.until, self.count = time.monotonic() + seconds, 0

    def try_recv(self):
        if time.monotonic() >= self.until:
            return None
        self.count += 1
        return b"\x00" * 40

    def undeclare(self) -> None:
        pass


def _in_process_coordinator(startup_timeout: float):
    from zenform.runtime.transport.bus import Watchdog
    from zenform.runtime.transport.memory import Hub

    coord = Coordinator(Hub().transport(), ring(2, 10), run_id="flood3",
                        clock=ClockOptions(timeouts=Timeouts(startup=startup_timeout)))
    coord.wd = Watchdog(coord.bus, coord.codec)        # (its thread is not needed here)
    return coord


def test_the_startup_deadline_is_checked_between_rejected_hellos():
    """In process, no Zenoh: junk waits on the Hello key for 8 s; the 0.5 s start-up wait
    still ends on time (the old loop read until the key was empty: 8 s)."""
    coord = _in_process_coordinator(0.5)
    coord.hello_sub = _Endless(8.0)
    t0 = time.monotonic()
    with pytest.raises(StartupTimeout):
        coord._wait_for_agents()
    assert time.monotonic() - t0 < 1.5
    assert sum(coord.codec.counts().values()) == coord.hello_sub.count > HELLO_BATCH


def test_a_result_key_drain_during_the_ticks_is_bounded():
    from zenform.runtime.lockstep.admission import DRAIN_BATCH

    coord = _in_process_coordinator(1.0)
    coord.result_sub = _Endless(60.0)
    t0 = time.monotonic()
    coord.drain_results()
    assert coord.result_sub.count == DRAIN_BATCH and time.monotonic() - t0 < 30.0
    assert sum(coord.codec.counts().values()) == DRAIN_BATCH
