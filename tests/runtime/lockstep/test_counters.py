"""The typed counters (``results.traffic.AgentCounters``, ``CoordinatorCounters``): their wire
form is the dict the untyped counters were, key for key and in the same order, so a Result
encodes to the same bytes."""

from __future__ import annotations

import numpy as np

from zenform.runtime.lockstep.finish import final_counts, result_of
from zenform.runtime.lockstep.pacing import LateTicks, Pace
from zenform.runtime.lockstep.seat import Seat
from zenform.runtime.results.traffic import AgentCounters, CoordinatorCounters
from zenform.runtime.wire import codec

RUN = "counts"


def _cod() -> codec.Codec:
    return codec.Codec(RUN, codec.insecure_secret(RUN))


def _busy(c: AgentCounters) -> None:
    """Counts as a node takes them during its ticks."""
    c.state_sent, c.state_bytes, c.ack_sent, c.ack_bytes, c.note_sent = 3, 315, 9, 270, 2
    c.grants_received = 10
    c.delivered(4, 105)
    c.delivered(4, 105)
    c.wait_s, c.compute_s, c.send_s = 0.5, 0.25, 0.125


def _untyped(nbrs) -> dict:
    """The dict a node kept before the counters were typed, with the same counts."""
    c = {"state_sent": 3, "state_bytes": 315, "ack_sent": 9, "ack_bytes": 270, "note_sent": 2,
         "grants_received": 10,
         "delivered_from": {j: 0 for j in nbrs}, "delivered_bytes_from": {j: 0 for j in nbrs},
         "wait_s": 0.5, "compute_s": 0.25, "send_s": 0.125, "pace_wait_s": 0.0, "pid": 42, "host": "h"}
    if 4 in nbrs:
        c["delivered_from"][4] += 2
        c["delivered_bytes_from"][4] += 210
    return c


class _Line:
    """A fault ``DelayLine``'s end-of-run face."""

    dropped, delayed = 1, 2

    def finish(self) -> None:
        pass

    def flat_events(self) -> list[int]:
        return [1, 4, 0, 1, 0, 1]


def test_a_fresh_agent_counters_is_the_untyped_dict_and_so_are_its_bytes():
    c = AgentCounters.for_neighbours((4, 7), pid=42, host="h")
    _busy(c)
    old = _untyped((4, 7))
    old_wire = dict(old, delivered_from={"4": 2, "7": 0}, delivered_bytes_from={"4": 210, "7": 0})
    assert list(c.as_dict().items()) == list(old_wire.items())
    cod = _cod()
    hist = {"x": np.zeros((2, 3))}
    assert cod.encode(codec.Result(RUN, 0, hist, (1,), c.as_dict())) == \
        cod.encode(codec.Result(RUN, 0, hist, (1,), old_wire))


class _Agent:
    def history(self):
        return {"x": np.arange(3.0)}


def test_the_record_has_every_end_count_in_the_old_order():
    """``final_counts`` + ``result_of``: CPU split, the fault line's totals and events, the
    crash tick, the late ticks, the rejections and the last tick, after the tick counts."""
    cod = _cod()
    cod.reject("mac")
    c = AgentCounters.for_neighbours((4,), pid=42, host="h")
    _busy(c)
    late = LateTicks(Pace(0, 10, 0, origin_ns=0))
    late.note(0, 25, 0)
    final_counts(c, cpu_start=(0.0, 0.0), inbox=_Line(), late=late, crashed_at=7)
    r = result_of(Seat(RUN, 3, cod, 20, 1.0), _Agent(), [2, 5], c, 6)
    keys = list(r.counters)
    base = list(_untyped((4,)))
    tail = ["state_dropped", "state_delayed", "fault_events", "crashed_at_tick", "pace_late", "rejected",
            "last_tick"]
    cpu = [k for k in ("cpu_main_s", "cpu_other_s") if k in keys]
    assert keys == base + cpu + tail
    assert r.sender == 3 and r.trigger_ticks == (2, 5)
    assert r.counters["state_dropped"] == 1 and r.counters["state_delayed"] == 2
    assert r.counters["fault_events"] == [1, 4, 0, 1, 0, 1] and r.counters["crashed_at_tick"] == 7
    assert r.counters["pace_late"]["count"] == 1 and r.counters["rejected"] == {"mac": 1}
    assert r.counters["last_tick"] == 6 and r.counters["delivered_from"] == {"4": 2}
    # what travels decodes back to the same counts
    assert AgentCounters.from_dict(cod.decode(cod.encode(r), codec.MAX_RESULT).counters) == c


def test_a_plain_record_leaves_the_end_counts_out():
    c = AgentCounters.for_neighbours((), pid=1, host="h")
    r = result_of(Seat(RUN, 0, _cod(), 5, 1.0), _Agent(), [], c, 4)
    assert [k for k in r.counters if k not in _untyped(())] == ["rejected", "last_tick"]


def test_coordinator_counters_in_the_order_the_untyped_dict_grew():
    c = CoordinatorCounters(sync="coordinator")
    c.grants_sent, c.grant_bytes, c.acks_received = 11, 330, 30
    c.pace = {"rate": 1.0}
    c.pace_late = {"count": 0}
    c.cpu_main_s, c.cpu_other_s = 0.1, 0.2
    c.crashed, c.rejected = [], {}
    old = {"grants_sent": 11, "grant_bytes": 330, "grant_deliveries": 0, "acks_received": 30,
           "ack_bytes": 0, "state_messages": 0, "state_bytes": 0, "stops_sent": 0,
           "sync": "coordinator", "wait_s": 0.0, "startup_s": 0.0, "ticks_s": 0.0,
           "pace": {"rate": 1.0}, "pace_late": {"count": 0}, "cpu_main_s": 0.1, "cpu_other_s": 0.2,
           "crashed": [], "rejected": {}}
    assert list(c.as_dict().items()) == list(old.items())
    assert CoordinatorCounters.from_dict(old) == c
    nbr = CoordinatorCounters(sync="neighbours", collects_sent=1)
    assert list(nbr.as_dict())[-1] == "collects_sent"
