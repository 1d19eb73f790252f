"""The coordinator's two clocks: ``GrantClock`` (``--sync coordinator``) and ``NeighbourClock``.

``GrantClock`` makes one round trip per tick: ``Grant(k, B)`` to every agent, then one
``Ack`` from each, with crashes handled between ticks. Paced, it grants no tick before the
tick's start and records which ticks end late. ``NeighbourClock`` sends ``Grant(0)``, with
the pace when there is one. It then follows the agents' progress acknowledgements and crash
notices until every agent is done. docs/runtime.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field

from zenform.runtime.errors import AgentFailed, LockstepTimeout
from zenform.runtime.lockstep import pacing
from zenform.runtime.lockstep.options import Timeouts
from zenform.runtime.results.traffic import CoordinatorCounters
from zenform.runtime.transport.bus import Publisher
from zenform.runtime.wire import codec, protocol


@dataclass(frozen=True)
class Schedule:
    """The run a clock counts out: ``n`` agents, ``n_ticks`` ticks, the waits, the crashes
    (agent -> the tick before which it crashes) and the law's broadcast length ``b`` (the
    size of the States the acknowledgements account for)."""

    n: int
    n_ticks: int
    timeouts: Timeouts = field(default_factory=Timeouts)
    crash_at: Mapping[int, int] = field(default_factory=dict)
    b: int = 6


@dataclass(frozen=True)
class ClockWire:
    """The clock plane as a clock uses it: ``grants`` publishes the run's Grants (sealed by
    ``codec``, which also counts what it rejects), ``next_ack(deadline)`` is the next valid
    message on the acknowledgement key (None once ``deadline`` has passed)."""

    run_id: str
    codec: codec.Codec
    grants: Publisher
    next_ack: Callable[[float], object]


@dataclass(frozen=True)
class Duties:
    """What a clock asks of the run between ticks: ``crash(agents, k)`` collects the records
    of the agents crashing at tick k and has them killed, ``drain_results()`` reads what
    waits on the result key, ``progress(ticks_done)`` hears how far the run is; ``dead``:
    the agents crashed so far (read only)."""

    crash: Callable[[list[int], int], None]
    drain_results: Callable[[], None] = lambda: None
    progress: Callable[[int], None] = lambda ticks_done: None
    dead: Collection[int] = frozenset()


class _Clock:
    """A clock's grants and counts; ``tick``: the tick granted or reached (None before
    the first grant)."""

    def __init__(self, schedule: Schedule, wire: ClockWire, duties: Duties, counters: CoordinatorCounters,
                 pace: pacing.Pace | None = None):
        self.schedule, self.wire, self.duties, self.counters = schedule, wire, duties, counters
        self.pace = pace
        self.tick: int | None = None

    def grant(self, k: int, broadcasters, pace=None) -> None:
        """``Grant(k, broadcasters)`` to every agent; the tick is k from now."""
        self.tick = k
        payload = self.wire.codec.encode(codec.Grant(self.wire.run_id, k, tuple(broadcasters), pace))
        self.wire.grants.put(payload)
        self.counters.grants_sent += 1
        self.counters.grant_bytes += len(payload)

    def count_states(self, a: int, k: int, after_seq: int, seq: int) -> None:
        """Agent a's broadcasts ``after_seq + 1 .. seq``, acknowledged at tick k."""
        c, run_id, b = self.counters, self.wire.run_id, self.schedule.b
        for s in range(after_seq + 1, seq + 1):
            c.state_bytes += codec.state_size(run_id, a, k, s, b)
        c.state_messages += seq - after_seq

    def reject(self, kind: str) -> None:
        self.wire.codec.reject(kind)


class GrantClock(_Clock):
    """Every tick starts on the coordinator's grant; ``finish`` sends ``Grant(n_ticks, B')``
    (after the launcher's kernel sample, so the Results it releases are not in it). Paced:
    ``late`` (a ``pacing.LateTicks``) notes when each tick's last Ack came, and from whom."""

    def __init__(self, schedule: Schedule, wire: ClockWire, duties: Duties, counters: CoordinatorCounters,
                 pace: pacing.Pace | None = None, late: pacing.LateTicks | None = None):
        super().__init__(schedule, wire, duties, counters, pace)
        self.late = late
        self.final: list[int] = []          # B': the broadcasters of the last tick
        self.last_acker = -1

    def finish(self) -> None:
        self.grant(self.schedule.n_ticks, self.final)

    def run(self) -> None:
        sch, duties, pace = self.schedule, self.duties, self.pace
        broadcasters: list[int] = []
        for k in range(sch.n_ticks):
            if pace is not None:
                pacing.wait_until(pace.start(k))
            self.grant(k, broadcasters)
            crashing = [a for a, kc in sch.crash_at.items() if kc == k]
            broadcasters = self.collect(k, crashing)
            if self.late is not None:
                self.late.note(k, time.monotonic_ns(), self.last_acker)
            if crashing:
                duties.crash(crashing, k)
            if protocol.every(k, protocol.RESULT_DRAIN_EVERY):
                duties.drain_results()
            if protocol.every(k, protocol.PROGRESS_CHECK_EVERY):
                duties.progress(k + 1)
        self.final = broadcasters

    def collect(self, k: int, crashing) -> list[int]:
        """Every live agent's acknowledgement of tick k; returns the broadcasters, sorted."""
        sch, dead, c = self.schedule, self.duties.dead, self.counters
        n, timeouts = sch.n, sch.timeouts
        seen = bytearray(1 if (a in dead or a in crashing) else 0 for a in range(n))
        got = sum(seen)
        wait = timeouts.wait if k else max(timeouts.wait, timeouts.startup)
        deadline = time.monotonic() + wait
        broadcasters = []
        self.last_acker = -1
        t0 = time.perf_counter()
        while got < n:
            msg = self.wire.next_ack(deadline)
            match msg:
                case None:
                    missing = ", ".join(f"agent {a}" for a in range(n) if not seen[a])
                    raise LockstepTimeout(sender=missing, receiver="coordinator", tick=k,
                                          waited=wait, what="acknowledgement")
                case codec.Ack():
                    kind = protocol.admit_ack(msg, k, n, seen)
                    if kind is not None:
                        self.reject(kind)
                        continue
                    seen[msg.sender] = 1
                    got += 1
                    self.last_acker = msg.sender
                    if msg.broadcast:
                        broadcasters.append(msg.sender)
                        self.count_states(msg.sender, k, msg.seq - 1, msg.seq)
                case codec.Fault() if msg.sender < n and msg.tick <= k:
                    raise AgentFailed(msg.sender, msg.tick, msg.reason)
                case codec.Fault():
                    self.reject("tick")
                case _:
                    self.reject("unexpected")
        c.wait_s += time.perf_counter() - t0
        c.acks_received += n - len(dead) - len(crashing)
        return sorted(broadcasters)


class NeighbourClock(_Clock):
    """After ``Grant(0)`` the agents start each tick on their neighbours' messages.

    A follower scheduled to crash before tick ``k_c`` sends its crash notice (an Ack of tick
    ``k_c``) instead of further progress; it counts as done, and it is killed
    (``Duties.crash``, its record collected) once every agent that outlives ``k_c`` has
    acknowledged a tick >= ``k_c``, so none can still be waiting for its last message.
    """

    def __init__(self, schedule: Schedule, wire: ClockWire, duties: Duties, counters: CoordinatorCounters,
                 pace: pacing.Pace | None = None):
        super().__init__(schedule, wire, duties, counters, pace)
        n = schedule.n
        self.last = [-1] * n                 # each agent's last acknowledged tick
        self.sent = [0] * n                  # ... and its seq then
        self.done = 0
        self.doomed: dict[int, int] = {}     # crash notice in, not yet killed: agent -> k_c

    def run(self) -> None:
        sch, n, pace = self.schedule, self.schedule.n, self.pace
        self.grant(0, (), None if pace is None else (pace.t0_ns, pace.period_ns, pace.tolerance_ns))
        window = protocol.end_timeout(sch.timeouts.wait)
        deadline = time.monotonic() + max(window, sch.timeouts.startup)
        t0 = time.perf_counter()
        while self.done < n or self.doomed:
            msg = self.wire.next_ack(deadline)
            match msg:
                case None:
                    missing = ", ".join(f"agent {a}" for a in range(n) if self.last[a] < sch.n_ticks - 1)
                    raise LockstepTimeout(sender=missing, receiver="coordinator", tick=min(self.last) + 1,
                                          waited=window, what="progress acknowledgement")
                case codec.Ack() if msg.sender < n:
                    if self.progressed(msg):
                        deadline = time.monotonic() + window
                        self.settle()
                case codec.Fault() if msg.sender < n:
                    raise AgentFailed(msg.sender, msg.tick, msg.reason)
                case codec.Ack():
                    self.reject("sender")
                case _:
                    self.reject("unexpected")
            self.duties.progress(self.tick or 0)
        self.counters.wait_s += time.perf_counter() - t0
        self.tick = sch.n_ticks

    def finish(self) -> None:
        """``Grant(n_ticks)`` releases the agents' Results (after the launcher's kernel
        sample); counted apart (``collects_sent``), not a tick's grant."""
        wire = self.wire
        wire.grants.put(wire.codec.encode(codec.Grant(wire.run_id, self.schedule.n_ticks, ())))
        self.counters.collects_sent = (self.counters.collects_sent or 0) + 1

    def progressed(self, msg) -> bool:
        """Take agent ``msg.sender``'s progress acknowledgement or crash notice (False:
        rejected)."""
        sch, a, k = self.schedule, msg.sender, msg.tick
        k_c = sch.crash_at.get(a)
        kind = protocol.admit_progress(msg, self.last[a], sch.n_ticks, k_c)
        if kind is not None:
            self.reject(kind)
            return False
        crashing = k == k_c
        if crashing or k == sch.n_ticks - 1:
            self.done += 1
        self.count_states(a, k, self.sent[a], msg.seq)       # the broadcasts since its last ack
        self.sent[a], self.last[a] = msg.seq, (sch.n_ticks - 1 if crashing else k)
        if crashing:
            self.doomed[a] = k
        self.counters.acks_received += 1
        self.tick = min(self.last) + 1
        return True

    def settle(self) -> None:
        """Kill every doomed agent no survivor of its crash tick can still be waiting for."""
        sch = self.schedule
        for a, k_c in sorted(self.doomed.items()):
            if all(self.last[b] >= k_c or sch.crash_at.get(b, k_c + 1) <= k_c for b in range(sch.n) if b != a):
                del self.doomed[a]
                self.duties.crash([a], k_c)
