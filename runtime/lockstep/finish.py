"""The end of one agent node's run: its record, the last waits, the hand-over on an abort.

``result_of`` makes the node's ``Result``: its history, trigger ticks and counters, its CPU
time, the fault record, a crash tick and the pace record. ``EndOfRun`` publishes it and waits
for the coordinator's ``Stop``. On an abort it hands over the record so far and waits until
the coordinator has collected it. A node that crashed on schedule waits to be killed.
docs/runtime.md, "Admission, aborts and partial records".
"""

from __future__ import annotations

import time
from collections.abc import Callable

from zenform.runtime.errors import CoordinatorLost, LockstepTimeout
from zenform.runtime.lockstep import cpu
from zenform.runtime.lockstep.pacing import LateTicks
from zenform.runtime.lockstep.seat import Seat
from zenform.runtime.lockstep.stop_watch import StopWatch
from zenform.runtime.results.failure import fault_reason
from zenform.runtime.results.traffic import AgentCounters
from zenform.runtime.transport.bus import Publisher, Subscriber, Transport, Watchdog, find_stop
from zenform.runtime.wire import codec, protocol

#: an attribute set on the exception a node's ``Fault`` carried to the coordinator: the
#: process need not print it (the coordinator reports it, ``agent_process.agent_main``)
REPORTED = "zenform_reported"


def final_counts(c: AgentCounters, *, cpu_start, inbox=None, late: LateTicks | None = None,
                 crashed_at: int | None = None) -> None:
    """The counts taken at the end, into ``c``: the CPU time since ``cpu_start`` (a
    ``cpu.thread_split()``), the fault ``inbox``'s totals and events when there is one,
    ``crashed_at`` (a scheduled crash's tick) and the late ticks ``late`` of a paced run."""
    split = cpu.since(cpu_start)
    if split:
        c.cpu_main_s, c.cpu_other_s = split["cpu_main_s"], split["cpu_other_s"]
    if inbox is not None:
        inbox.finish()
        c.state_dropped, c.state_delayed = inbox.dropped, inbox.delayed
        c.fault_events = inbox.flat_events()
    if crashed_at is not None:
        c.crashed_at_tick = int(crashed_at)
    if late is not None:
        c.pace_late = late.counters()


def result_of(seat: Seat, agent, triggers, c: AgentCounters, k: int) -> codec.Result:
    """Follower ``seat.index``'s ``Result`` at tick ``k``: ``agent``'s history, its
    ``triggers`` and the counters ``c`` with the codec's rejections and ``k``."""
    c.rejected = seat.codec.counts()
    c.last_tick = int(k)
    return codec.Result(seat.run_id, seat.index, dict(agent.history()), tuple(triggers), c.as_dict())


class EndOfRun:
    """The follower of ``seat`` after its ticks, or aborting.

    ``grant_sub``: its subscriber of ``grant_key`` (the coordinator's Grants and Stop);
    ``result_pub``, ``ack_pub``: its Result and Ack publishers (clock plane); ``done()``:
    whether its record is handed over already (published, or at a scheduled crash).
    """

    def __init__(self, seat: Seat, wd: Watchdog, grant_sub: Subscriber, grant_key: str, *,
                 result_pub: Publisher, ack_pub: Publisher, done: Callable[[], bool]):
        self.me, self.run_id, self.i, self.cod = seat.me, seat.run_id, seat.index, seat.codec
        self.reject = seat.codec.reject
        self.wd, self.grant_sub, self.grant_key = wd, grant_sub, grant_key
        self.result_pub, self.ack_pub = result_pub, ack_pub
        self.n_ticks, self.wait_timeout, self.done = seat.n_ticks, seat.wait, done
        self.stop_watch: StopWatch | None = None

    def watch_stop(self, clock: Transport) -> None:
        """Neighbour sync: a second grant subscriber on ``clock`` that the watchdog polls
        (``stop_watch``), so that an abort is heard mid-wait (``on_stop``)."""
        self.stop_watch = StopWatch(clock.subscriber(self.grant_key), self.grant_key, self.cod)
        self.wd.watch(self.stop_watch, self.on_stop)

    def on_stop(self, key: str, stop: codec.Stop) -> None:
        """Neighbour sync: the coordinator's ``Stop(ok=False)`` read by the ``StopWatch`` (on
        the watchdog thread) fails whatever wait the node is in, so that it hands its record
        over within the coordinator's partial-record window; after the Result (or a
        scheduled crash) the Stop is ``await_stop``'s (``await_kill``'s) business."""
        if not stop.ok and not self.done():
            self.wd.fail(CoordinatorLost(f"{self.me}: the coordinator stopped the run at tick {stop.tick}: "
                                         f"{stop.reason}"))

    def await_collect(self) -> None:
        """Neighbour sync: the coordinator's ``Grant(n_ticks)`` releases the Result (it comes
        after the launcher's kernel sample, which the Results would otherwise swell)."""
        wait = protocol.end_timeout(self.wait_timeout)
        deadline = time.monotonic() + wait
        while True:
            msg = self.wd.recv(self.grant_sub, self.grant_key, deadline)
            if msg is None:
                raise LockstepTimeout(sender="coordinator", receiver=self.me, tick=self.n_ticks,
                                      waited=wait, what="the last grant")
            if type(msg) is codec.Stop:
                raise CoordinatorLost(f"{self.me}: the coordinator stopped the run at tick {msg.tick}: {msg.reason}")
            if type(msg) is codec.Grant and msg.tick == self.n_ticks:
                return
            self.reject("replay" if type(msg) is codec.Grant else "unexpected")

    def await_stop(self, counters: dict) -> dict:
        """After the Result: the coordinator's ``Stop``; ``counters`` with the final
        rejection counts when it says ok, else ``CoordinatorLost``."""
        wait = protocol.end_timeout(self.wait_timeout)
        while True:
            try:
                msg = self.wd.recv(self.grant_sub, self.grant_key, time.monotonic() + wait)
            except CoordinatorLost:
                # The coordinator's token may go before we read its Stop: look for it.
                msg = find_stop(self.grant_sub, self.cod)
                if msg is None:
                    raise
            if msg is None:
                raise LockstepTimeout(sender="coordinator", receiver=self.me, tick=self.n_ticks,
                                      waited=wait, what="stop")
            if type(msg) is codec.Stop:
                break
            self.reject("replay" if type(msg) is codec.Grant else "unexpected")
        if not msg.ok:
            raise CoordinatorLost(f"{self.me}: the run ended abnormally after the last tick: {msg!r}")
        counters["rejected"] = self.cod.counts()
        return counters

    def await_kill(self, counters: dict) -> dict:
        """Crashed: wait to be killed (SIGKILL by the launcher), or for the coordinator's
        Stop when no launcher holds this process; then ``counters`` (the crash record's)."""
        while find_stop(self.grant_sub, self.cod) is None:
            self.wd.check()
            time.sleep(0.02)
        return counters

    def abort(self, exc: BaseException, record: Callable[[], codec.Result] | None, k: int,
              gone: Callable[[], bool]) -> None:
        """Aborting at tick ``k`` on ``exc``: hand over ``record()`` (None: published
        already) and keep the session open until ``gone()`` (the coordinator collected and
        dropped its token) or ``ABORT_LINGER``; then a ``Fault`` saying why, unless the
        coordinator was lost. A failing put is swallowed: ``exc`` is what the node raises."""
        if record is not None:
            # A clean abort: hand over the record so far (the coordinator keeps it in the run
            # directory as the partial record), then say why.
            try:
                self.result_pub.put(self.cod.encode(record()))
                # keep the session open until the coordinator has collected (it drops its
                # token when done): closing at once can lose a queued large put
                linger = time.monotonic() + protocol.ABORT_LINGER
                while not gone() and time.monotonic() < linger:
                    time.sleep(0.01)
            except Exception:
                pass
        if not isinstance(exc, CoordinatorLost):
            try:
                self.ack_pub.put(self.cod.encode(codec.Fault(self.run_id, self.i, max(k, 0), fault_reason(exc))))
                setattr(exc, REPORTED, True)
            except Exception:
                pass
