"""The end of one agent node's run: its record, the last waits, the hand-over on an abort.

``result_of`` makes the node's ``Result`` (the agent's history, its trigger ticks, its
counters with the CPU time, the fault inbox's drops, delays and events, a crash tick and
the pace record). After the last tick the node publishes it and waits for the
coordinator's ``Stop`` (``EndOfRun.await_stop``); under neighbour sync it first waits for
``Grant(n_ticks)``, which releases the Results (``await_collect``). A node that crashed on
schedule has published its record already and waits to be SIGKILLed by the launcher, or
for the coordinator's Stop when no launcher holds its process (``await_kill``).

On an abort (any exception, a Stop(ok=False) heard mid-wait included: ``on_stop``) a node
that has not published yet hands over its record so far, which the coordinator keeps in
the run directory as the partial record, and keeps its session open until the coordinator
has collected (its token gone) or ``protocol.ABORT_LINGER`` has passed; then, unless the
coordinator was lost, it says why in a ``Fault`` (``EndOfRun.abort``).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from zenform.runtime.wire import codec, protocol
from zenform.runtime.lockstep import cpu
from zenform.runtime.transport.bus import Watchdog, find_stop
from zenform.runtime.errors import CoordinatorLost, LockstepTimeout
from zenform.runtime.lockstep.stop_watch import StopWatch


def result_of(run_id: str, i: int, agent, triggers, c: dict, *, k: int, cpu_start, inbox, late,
              rejected: dict, crashed_at: int | None = None) -> codec.Result:
    """Follower ``i``'s ``Result`` at tick ``k``: ``agent``'s history, ``triggers`` and the
    counters ``c`` (updated in place: CPU time since ``cpu_start``, the fault ``inbox``'s
    totals when there is one, ``crashed_at``, the ``pacing.LateTicks`` ``late``), with the
    codec's ``rejected`` counts."""
    c.update(cpu.since(cpu_start))
    if inbox is not None:
        inbox.finish()
        c["state_dropped"], c["state_delayed"] = inbox.dropped, inbox.delayed
        c["fault_events"] = inbox.flat_events()
    if crashed_at is not None:
        c["crashed_at_tick"] = int(crashed_at)
    if late is not None:
        c["pace_late"] = late.counters()
    counters = dict(c)
    counters["delivered_from"] = {str(j): v for j, v in c["delivered_from"].items()}
    counters["delivered_bytes_from"] = {str(j): v for j, v in c["delivered_bytes_from"].items()}
    counters["rejected"] = rejected
    counters["last_tick"] = int(k)
    return codec.Result(run_id, int(i), dict(agent.history()), tuple(triggers), counters)


class EndOfRun:
    """Follower ``i`` (``me``) of run ``run_id`` after its ticks, or aborting.

    ``grant_sub``: its subscriber of ``grant_key`` (the coordinator's Grants and Stop);
    ``result_pub``, ``ack_pub``: its Result and Ack publishers (clock plane); ``done()``:
    whether its record is handed over already (published, or at a scheduled crash).
    """

    def __init__(self, me: str, run_id: str, i: int, cod: codec.Codec, wd: Watchdog, grant_sub,
                 grant_key: str, *, result_pub, ack_pub, n_ticks: int, wait_timeout: float,
                 done: Callable[[], bool]):
        self.me, self.run_id, self.i, self.cod, self.reject = me, run_id, int(i), cod, cod.reject
        self.wd, self.grant_sub, self.grant_key = wd, grant_sub, grant_key
        self.result_pub, self.ack_pub = result_pub, ack_pub
        self.n_ticks, self.wait_timeout, self.done = int(n_ticks), wait_timeout, done
        self.stop_watch = None

    def watch_stop(self, clock) -> None:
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
                self.ack_pub.put(self.cod.encode(codec.Fault(self.run_id, self.i, max(k, 0),
                                                             f"{type(exc).__name__}: {exc}")))
            except Exception:
                pass
