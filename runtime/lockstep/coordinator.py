"""The lock-step coordinator: admits the agents, runs the run's clock, collects the results.

``Coordinator`` waits until every agent is admitted (``admission``) and runs the clock that
its ``ClockOptions`` name (``clocks``). It then collects every agent's ``Result`` and
publishes ``Stop``. A lost agent, a ``Fault`` or a missing message ends the run with an
error naming the agent and the tick. The coordinator then sends ``Stop(ok=False)`` and waits
briefly for the survivors' partial records. Foreign traffic is rejected and counted.
docs/runtime.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from zenform.runtime.errors import AgentFailed, LockstepTimeout
from zenform.runtime.lockstep import cpu, pacing
from zenform.runtime.lockstep.admission import DRAIN_BATCH, Membership
from zenform.runtime.lockstep.clocks import ClockWire, Duties, GrantClock, NeighbourClock, Schedule
from zenform.runtime.lockstep.options import ClockOptions, CoordinatorHooks, Progress
from zenform.runtime.network.faults import crash_ticks
from zenform.runtime.results.traffic import CoordinatorCounters
from zenform.runtime.transport.bus import Subscriber, Transport, Watchdog, read_batch
from zenform.runtime.wire import codec, protocol
from zenform.runtime.wire.keys import Keys


@dataclass
class CoordinatorReport:
    """What the coordinator saw: every agent's ``Result`` and the sync-traffic counters
    (``CoordinatorCounters.as_dict()``)."""

    run_id: str
    n_ticks: int
    results: dict[int, codec.Result] = field(repr=False)
    counters: dict
    wall_s: float
    kernel: dict | None = None


def _lost_in(exc: BaseException) -> set[int]:
    """The followers an abort's cause says are gone (``AgentLost.agent``, ``HostLost.indices``):
    no record is waited for from them."""
    agent = getattr(exc, "agent", None)
    held = {i for i in getattr(exc, "indices", ()) if isinstance(i, int)}
    return held | ({agent} if isinstance(agent, int) else set())


def _bus(session) -> Transport:
    """``session`` as a ``bus.Transport`` (an open Zenoh session is wrapped)."""
    if hasattr(session, "presence"):
        return session
    # lazy: zenoh loads only for a run on a raw Zenoh session (start-up of in-process runs)
    from zenform.runtime.transport.zenoh_transport import ZenohTransport
    return ZenohTransport(session)


class Coordinator:
    """The clock of one run on an open transport or Zenoh session, its clock-plane session
    (``bus.Planes``: it never sends or reads a State; ``run()`` drives it to the end). Its
    parts: ``members`` (``admission.Membership``: start-up and membership) and, once tick 0
    comes, ``clock`` (``clocks.GrantClock`` or ``clocks.NeighbourClock``). ``broadcast_length``:
    the law's B, for the state byte counts it reports; ``progress.say`` hears the start-up
    ("waiting for agents k/N", "tick 0").

    ``fail(exc)`` may be called from any thread (the launcher reports dead child processes
    through it); the coordinator then stops the run and raises ``exc``.
    """

    def __init__(self, session, scenario, *, run_id: str, secret: bytes | None = None,
                 clock: ClockOptions | None = None, progress: Progress | None = None,
                 hooks: CoordinatorHooks | None = None, broadcast_length: int = 6):
        clock = clock or ClockOptions()
        self.progress, self.hooks, self.pacing = progress or Progress(), hooks or CoordinatorHooks(), clock.pacing
        sync = protocol.check_sync(scenario, clock.sync)
        self.by_neighbours = sync == protocol.NEIGHBOURS
        self.bus = _bus(session)
        self.keys = Keys(run_id)
        self.run_id = run_id
        self.codec = codec.Codec(run_id, codec.insecure_secret(run_id) if secret is None else secret)
        self.schedule = Schedule(int(scenario.n_followers), int(scenario.n_ticks), clock.timeouts,
                                 crash_ticks(scenario) if not scenario.plain else {}, int(broadcast_length))
        self.tick_s = float(scenario.time.tick)
        self.members = Membership(self.bus, self.keys, self.codec, self.schedule.n, tick=lambda: self.tick)
        self.counters = CoordinatorCounters(sync=sync)
        self.clock: GrantClock | NeighbourClock | None = None
        self.partial: dict[int, codec.Result] = {}   # records handed over on an abort
        self.crashed: dict[int, dict] = {}    # agent -> what on_crash reported
        self.hello_sub: Subscriber | None = None
        self._pending: list[BaseException] = []
        self.wd: Watchdog | None = None
        self.results: dict[int, codec.Result] = {}
        self._t_ticks = self._next_progress = 0.0

    @property
    def tick(self) -> int | None:
        """The run's tick: the last granted or reached (None before tick 0)."""
        return None if self.clock is None else self.clock.tick

    @property
    def running(self) -> bool:
        """Whether the run is going (every agent admitted, not yet stopped)."""
        return self.members.running

    @property
    def dead(self) -> set[int]:
        """The agents crashed on schedule so far."""
        return self.members.dead

    @property
    def admitted(self) -> set[int]:
        """The agents admitted by a valid ``Hello`` so far."""
        return self.members.admitted

    def _watchdog(self) -> Watchdog:
        """The watchdog of the run (``run()`` makes it)."""
        if self.wd is None:
            raise RuntimeError("the coordinator waits only within run()")
        return self.wd

    def fail(self, exc: BaseException) -> None:
        if self.wd is not None:
            self.wd.fail(exc)
        else:
            self._pending.append(exc)
        self.members.wake()

    # --- the run --------------------------------------------------------------------------

    def run(self) -> CoordinatorReport:
        keys, bus = self.keys, self.bus
        t_start = time.monotonic()
        self.hello_sub = bus.subscriber(keys.all_hellos)
        self.ack_sub = bus.subscriber(keys.all_acks)
        self.result_sub = bus.subscriber(keys.all_results)
        self.grant_pub = bus.publisher(keys.grant)
        self.wake_ack, self.wake_result = keys.ack(0), keys.result(0)   # the keys a wait is woken on
        with Watchdog(bus, self.codec) as wd:
            self.wd = wd
            for exc in self._pending:
                wd.fail(exc)
            live, ready = self.members.watch(wd)
            token = bus.token(keys.alive_coordinator)
            try:
                self._wait_for_agents()
                self.counters.startup_s = time.monotonic() - t_start
                self._ticks()
                self._collect_results()
                return self._stop(t_start)
            except BaseException as exc:
                self._abort(exc)
                raise
            finally:
                self.members.stop()
                self._drop_hellos()
                token.undeclare()
                live.undeclare()
                ready.undeclare()
                self.wd = None

    def _wait_for_agents(self) -> None:
        """Until every agent is admitted (``Membership.wait_for_agents``); then no more
        Hellos are read."""
        if self.hello_sub is None:
            raise RuntimeError("the coordinator admits agents only within run()")
        self.members.wait_for_agents(self.hello_sub, self._watchdog(), self.schedule.timeouts.startup,
                                     self.progress.say)
        self._drop_hellos()
        self.progress.say("tick 0")

    def _drop_hellos(self) -> None:
        """Admission is over: later (repeated or foreign) Hellos are not read."""
        if self.hello_sub is not None:
            self.hello_sub.undeclare()
            self.hello_sub = None

    def _ticks(self) -> None:
        """Every tick, by the clock of the sync mode; timing and CPU counters."""
        c = self.counters
        self._t_ticks = t_ticks = time.monotonic()
        self._next_progress = t_ticks + self.progress.interval
        cpu_start = cpu.thread_split()
        pace, late = (None, None) if (rate := self.pacing.rate) is None else self._start_pace(rate)
        self.clock = clock = self._new_clock(pace, late)
        clock.run()
        if late is not None:
            c.pace_late = late.counters()
        c.ticks_s = time.monotonic() - t_ticks
        split = cpu.since(cpu_start)
        c.cpu_main_s, c.cpu_other_s = split.get("cpu_main_s"), split.get("cpu_other_s")
        if self.hooks.after_ticks is not None:
            self.hooks.after_ticks()      # the kernel's sample: before the Results are released
        clock.finish()
        c.grant_deliveries = self.schedule.n * c.grants_sent

    def _new_clock(self, pace: pacing.Pace | None, late: pacing.LateTicks | None):
        """The clock of the sync mode, given what it may use."""
        wd, acks, wake = self._watchdog(), self.ack_sub, self.wake_ack
        wire = ClockWire(self.run_id, self.codec, self.grant_pub, lambda deadline: wd.recv(acks, wake, deadline))
        duties = Duties(self.crash, self.drain_results, self._progress, self.members.dead)
        if self.by_neighbours:
            return NeighbourClock(self.schedule, wire, duties, self.counters, pace)
        return GrantClock(self.schedule, wire, duties, self.counters, pace, late)

    def _start_pace(self, rate: float) -> tuple[pacing.Pace, pacing.LateTicks | None]:
        """The run's ``pacing.Pace`` at ``rate`` (t0 = now + ``pacing.LEAD_S``), recorded in the
        counters, and the late ticks the coordinator notes (grant clock only)."""
        p = pacing.new_pace(self.tick_s, rate, self.pacing.tolerance)
        self.counters.pace = {"rate": rate, "period_s": p.period_ns / 1e9,
                              "tolerance_s": p.tolerance_ns / 1e9, "t0_ns": p.t0_ns,
                              "measured_by": "agents" if self.by_neighbours else "coordinator"}
        return p, None if self.by_neighbours else pacing.LateTicks(p)

    def _progress(self, ticks_done: int) -> None:
        """A progress report, at most every ``progress.interval`` s (the clocks' duty)."""
        report = self.progress.report
        if report is not None and (now := time.monotonic()) >= self._next_progress:
            self._next_progress = now + self.progress.interval
            report(self.progress_report(ticks_done, now - self._t_ticks))

    def _collect_results(self) -> None:
        """Every agent's ``Result`` (bounded), then any late ``Fault`` after the last ack."""
        n, wait = self.schedule.n, protocol.end_timeout(self.schedule.timeouts.wait)
        deadline = time.monotonic() + wait
        wd = self._watchdog()
        while len(self.results) < n:
            msg = wd.recv(self.result_sub, self.wake_result, deadline, codec.MAX_RESULT)
            if msg is None:
                missing = ", ".join(f"agent {a}" for a in range(n) if a not in self.results)
                raise LockstepTimeout(sender=missing, receiver="coordinator", tick=self.schedule.n_ticks,
                                      waited=wait, what="result")
            self._offer_result(msg)
        for m in read_batch(self.ack_sub, self.codec, DRAIN_BATCH)[0]:     # (bounded under a flood)
            match m:
                case codec.Fault() if m.sender < n:
                    raise AgentFailed(m.sender, m.tick, m.reason)
                case codec.Ack():
                    self.codec.reject("replay")
                case _:
                    self.codec.reject("unexpected")

    def _stop(self, t_start: float) -> CoordinatorReport:
        """``Stop(ok)`` to everyone; keep the token until they have left (bounded)."""
        c, n_ticks = self.counters, self.schedule.n_ticks
        self.members.stop()
        kernel = self.hooks.before_stop() if self.hooks.before_stop is not None else None
        self.grant_pub.put(self.codec.encode(codec.Stop(self.run_id, True, n_ticks, "complete")))
        c.stops_sent += 1
        # Keep our token until the agents have read the Stop and left: Zenoh may
        # deliver the token's removal (control priority) before the Stop (data).
        self.members.linger(protocol.STOP_LINGER)
        if self.progress.report is not None:
            self.progress.report(self.progress_report(n_ticks, c.ticks_s))
        c.crashed = [self.crashed[a] for a in sorted(self.crashed)]
        c.rejected = self.codec.counts()
        return CoordinatorReport(self.run_id, n_ticks, self.results, c.as_dict(),
                                 time.monotonic() - t_start, kernel)

    def _abort(self, exc: BaseException) -> None:
        """``Stop(ok=False)`` to everyone, then the survivors' records (``partial``)."""
        self.members.stop()
        try:
            self.grant_pub.put(self.codec.encode(codec.Stop(self.run_id, False, self.tick or 0,
                                                            f"{type(exc).__name__}: {exc}")))
            if self.tick is not None:
                self._collect_partial(exclude=_lost_in(exc))
        except BaseException:
            pass

    # --- the clocks' duties ---------------------------------------------------------------

    def crash(self, agents, k: int) -> None:
        """Collect the crashing agents' records, then have them killed (``on_crash``)."""
        wait = protocol.end_timeout(self.schedule.timeouts.wait)
        deadline = time.monotonic() + wait
        want = set(agents) - set(self.results)
        wd = self._watchdog()
        while want:
            msg = wd.recv(self.result_sub, self.wake_result, deadline, codec.MAX_RESULT)
            if msg is None:
                raise LockstepTimeout(sender=", ".join(f"agent {a}" for a in sorted(want)),
                                      receiver="coordinator", tick=k, waited=wait,
                                      what="record of a crashing agent")
            self._offer_result(msg)
            want -= set(self.results)
        on_crash = self.hooks.on_crash
        for a in agents:
            self.members.mark_dead(a)
            info = on_crash(a, k) if on_crash is not None else None
            self.crashed[a] = {"agent": a, "tick": k, "time": k * self.tick_s, **(info or {})}

    def _offer_result(self, msg) -> None:
        kind = protocol.admit_result(msg, self.schedule.n, self.results)
        if kind is None:
            self.results[msg.sender] = msg
        else:
            self.codec.reject(kind)

    def drain_results(self) -> None:
        """Read what waits on ``agent/*/result`` during the ticks (a crashing agent's record
        is kept; foreign traffic is counted), so that nothing piles up there; at most
        ``DRAIN_BATCH`` payloads, so that a flood there cannot hold the ticks."""
        for msg in read_batch(self.result_sub, self.codec, DRAIN_BATCH, codec.MAX_RESULT)[0]:
            self._offer_result(msg)

    def _collect_partial(self, wait: float = protocol.PARTIAL_WAIT, exclude=frozenset()) -> None:
        """After an abort: the records the surviving agents hand over (bounded wait)."""
        deadline = time.monotonic() + wait
        want = set(range(self.schedule.n)) - self.members.dead - set(exclude)
        while not want <= set(self.results) and time.monotonic() < deadline:
            payload = self.result_sub.try_recv()
            if payload is None:
                time.sleep(0.01)
                continue
            try:
                self._offer_result(self.codec.decode(payload, codec.MAX_RESULT))
            except codec.Rejected as exc:
                self.codec.reject(exc.kind)
        self.partial = dict(self.results)

    def progress_report(self, ticks_done: int, elapsed: float) -> dict:
        c = self.counters
        return {"tick": ticks_done, "n_ticks": self.schedule.n_ticks, "sim_time": ticks_done * self.tick_s,
                "ticks_per_s": ticks_done / elapsed if elapsed > 0 else 0.0,
                "state_messages": c.state_messages, "state_bytes": c.state_bytes,
                "sync_messages": self._clock_messages(ticks_done)}

    def _clock_messages(self, ticks_done: int) -> int:
        """The clock plane's messages so far: grants and one ack per agent per tick, or under
        neighbour sync the grant, the progress acks and a quiet note per tick without a State."""
        c, n = self.counters, self.schedule.n
        if not self.by_neighbours:
            return c.grants_sent + ticks_done * n
        return c.grants_sent + c.acks_received + max(0, ticks_done * n - c.state_messages)
