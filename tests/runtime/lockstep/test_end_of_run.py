"""A node's end of the run on the in-process transport: ``finish.EndOfRun`` (the last grant,
the Stop, the hand-over on an abort) and ``stop_watch.StopWatch`` (an abort heard while the
node waits elsewhere)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from zenform.runtime.errors import CoordinatorLost
from zenform.runtime.lockstep.finish import EndOfRun
from zenform.runtime.lockstep.seat import Seat
from zenform.runtime.lockstep.stop_watch import StopWatch
from zenform.runtime.transport.bus import Inbox, Watchdog
from zenform.runtime.transport.memory import Hub
from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys

RUN = "end"
KEYS = Keys(RUN)
N_TICKS = 4


class Node:
    """Agent 1's end of the run, and the coordinator's side of the wire."""

    def __init__(self, hub: Hub, done: bool = False):
        self.cod = codec.Codec(RUN, codec.insecure_secret(RUN))
        node, coord = hub.transport(), hub.transport()
        self.node = node
        self.grants = coord.publisher(KEYS.grant).put
        self.results = coord.subscriber(KEYS.all_results)
        self.acks = coord.subscriber(KEYS.all_acks)
        self.wd = Watchdog(node, self.cod)
        self.done = done
        self.end = EndOfRun(Seat(RUN, 1, self.cod, N_TICKS, 1.0), self.wd, node.subscriber(KEYS.grant),
                            KEYS.grant, result_pub=node.publisher(KEYS.result(1)),
                            ack_pub=node.publisher(KEYS.ack(1)), done=lambda: self.done)

    def grant(self, msg) -> None:
        self.grants(self.cod.encode(msg))


@pytest.fixture
def hub():
    return Hub()


def test_the_stop_after_the_result_returns_the_counts_with_the_rejections(hub):
    n = Node(hub)
    n.grant(codec.Grant(RUN, N_TICKS, ()))            # a grant again: a replay now
    n.grant(codec.Stop(RUN, True, N_TICKS, "complete"))
    counters = n.end.await_stop({"rejected": {}, "last_tick": N_TICKS})
    assert counters == {"rejected": {"replay": 1}, "last_tick": N_TICKS}


def test_a_stop_not_ok_after_the_result_is_a_lost_coordinator(hub):
    n = Node(hub)
    n.grant(codec.Stop(RUN, False, 2, "agent 0 lost"))
    with pytest.raises(CoordinatorLost, match="ended abnormally"):
        n.end.await_stop({})


def test_the_last_grant_releases_the_result_and_a_stop_instead_fails(hub):
    n = Node(hub)
    n.grant(codec.Grant(RUN, N_TICKS - 1, ()))        # the tick before: a replay
    n.grant(codec.Grant(RUN, N_TICKS, ()))
    n.end.await_collect()
    assert n.cod.counts() == {"replay": 1}
    n.grant(codec.Stop(RUN, False, 3, "a host went"))
    with pytest.raises(CoordinatorLost, match="stopped the run at tick 3: a host went"):
        n.end.await_collect()


def _record() -> codec.Result:
    return codec.Result(RUN, 1, {"x": np.zeros(2)}, (0,), {"last_tick": 2})


def test_an_abort_hands_the_record_over_then_says_why(hub):
    n = Node(hub)
    n.end.abort(RuntimeError("boom"), _record, 2, gone=lambda: True)
    result = n.cod.decode(n.results.try_recv(), codec.MAX_RESULT)
    fault = n.cod.decode(n.acks.try_recv())
    assert result.sender == 1 and result.counters == {"last_tick": 2}
    assert (fault.sender, fault.tick, fault.reason) == (1, 2, "RuntimeError: boom")


def test_an_abort_after_the_result_or_on_a_lost_coordinator_says_less(hub):
    n = Node(hub)
    n.end.abort(CoordinatorLost("gone"), None, 3, gone=lambda: True)
    assert n.results.try_recv() is None and n.acks.try_recv() is None


def test_a_stop_not_ok_fails_the_wait_until_the_record_is_handed_over(hub):
    n = Node(hub)
    n.end.on_stop(KEYS.grant, codec.Stop(RUN, True, 2, "complete"))      # ok: not a failure
    n.done = True
    n.end.on_stop(KEYS.grant, codec.Stop(RUN, False, 2, "late"))         # handed over already
    assert n.wd.failures == []
    n.done = False
    n.end.on_stop(KEYS.grant, codec.Stop(RUN, False, 2, "agent 0 lost"))
    assert len(n.wd.failures) == 1 and isinstance(n.wd.failures[0], CoordinatorLost)


def test_the_stop_watch_wakes_a_wait_elsewhere(hub):
    """Neighbour sync: a second grant subscriber the watchdog polls; the node, blocked on
    its inbox, hears the abort at once."""
    n = Node(hub)
    with n.wd:
        n.end.watch_stop(n.node)
        n.grant(codec.Grant(RUN, 0, ()))
        n.grant(codec.Stop(RUN, False, 1, "agent 0 lost"))
        t0 = time.monotonic()
        with pytest.raises(CoordinatorLost, match="agent 0 lost"):
            n.wd.next(Inbox(), time.monotonic() + 10)
    assert time.monotonic() - t0 < 5


def test_a_stop_watch_reads_a_bounded_batch_and_counts_nothing(hub):
    cod = codec.Codec(RUN, codec.insecure_secret(RUN))
    bus = hub.transport()
    watch = StopWatch(bus.subscriber(KEYS.grant), KEYS.grant, cod, batch=4)
    put = bus.publisher(KEYS.grant).put
    for _ in range(6):
        put(b"\x00" * 40)
    put(cod.encode(codec.Grant(RUN, 0, ())))
    stop = codec.Stop(RUN, False, 0, "why")
    put(cod.encode(stop))
    assert watch.try_recv() is None                   # four of the garbage
    assert watch.try_recv() == (KEYS.grant, stop)     # two more, the grant, then the stop
    assert watch.try_recv() is None and cod.counts() == {}
    watch.undeclare()
