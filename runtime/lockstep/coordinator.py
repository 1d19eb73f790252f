"""The lock-step clock: grants ticks, collects acknowledgements, watches membership.

Protocol, one round trip per tick:

1. Start-up: wait (bounded) until every agent is admitted by a valid ``Hello``. An agent
   declares its ``alive`` token after all its subscribers, and its ``ready`` token and
   ``Hello`` once it has seen the ``alive`` tokens of all the agents that listen to it (so
   it knows their subscribers). The tokens are hints only (anyone may declare one): the
   sealed ``Hello`` admits (``protocol`` "Membership"), and only an admitted agent's
   token loss ends the run (``runtime/lockstep/admission.py``: the start-up wait and membership,
   bounded under a flood of forged Hellos).
2. Tick k: publish one ``Grant(k, B)`` to all agents, B = the agents that broadcast at the
   end of tick k-1 (empty at k = 0: the t = 0 states are known to all without messages).
3. Collect one ``Ack(k, broadcast, seq)`` from every agent (bounded wait; a missing ack is a
   ``LockstepTimeout`` naming the agents and tick); B' = those with ``broadcast``.
4. After tick n_ticks-1: ``Grant(n_ticks, B')`` lets receivers drain the last broadcasts;
   collect every agent's ``Result``; publish ``Stop(ok=True)``.

A receiver never computes tick k before it holds every state it is owed for tick k: the
grant tells it exactly which of its neighbours broadcast, and each state carries tick and
seq, so a stale, future or duplicated state is an error, not a silent skip. An agent's token
going, or a ``Fault`` from it, ends the run with an error naming the agent and tick, after
a ``Stop(ok=False)`` to everyone.

Crashes (``[faults] crash``): an agent scheduled to crash before tick ``k_c`` answers
``Grant(k_c)`` with its ``Result`` instead of an ``Ack``; once every other agent has
acknowledged tick ``k_c`` (so each has received the crashed agent's last broadcast) the
coordinator calls ``on_crash(agent, tick)`` (the launcher SIGKILLs the process), stops
expecting it and ignores the loss of its liveliness token; the run goes on without it.

Hostile traffic: every payload is opened by the run's ``codec.Codec`` (tag, layout, run id);
an acknowledgement from an agent the run does not have, of another tick, or a second one for
the same tick, is rejected, counted by kind (``counters["rejected"]``) and otherwise ignored;
so are liveliness tokens of agent indices outside ``0..N-1``. An abort (``Stop(ok=False)``)
is followed by a bounded wait (2 s) for the surviving agents' records (``partial``), not
for the agents its cause names as gone (``AgentLost.agent``, ``HostLost.indices``). Under
neighbour sync an agent may be blocked on a neighbour's tick note when the Stop comes: it
hears it through its ``stop_watch.StopWatch`` and hands its record over at once.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from zenform.runtime.wire import codec, protocol
from zenform.runtime.lockstep import cpu, pacing
from zenform.runtime.lockstep.admission import DRAIN_BATCH, Membership
from zenform.runtime.transport.bus import Transport, Watchdog, read_batch
from zenform.runtime.lockstep.clocks import GrantClock, NeighbourClock
from zenform.runtime.lockstep.options import ClockOptions, CoordinatorHooks, Progress
from zenform.runtime.errors import AgentFailed, LockstepTimeout
from zenform.runtime.wire.keys import Keys


@dataclass
class CoordinatorReport:
    """What the coordinator saw: every agent's ``Result`` and the sync-traffic counters."""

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
    from zenform.runtime.transport.zenoh_transport import ZenohTransport
    return ZenohTransport(session)


class Coordinator(Membership):
    """The clock of one run on an open transport or Zenoh session, its clock-plane session
    (``bus.Planes``: it never sends or reads a State; ``run()`` drives it to the end; its
    start-up and membership: ``admission.Membership``). ``broadcast_length``: the law's B,
    for the state byte counts it reports; ``status(text)`` hears the start-up ("waiting for
    agents k/N", "tick 0").

    ``fail(exc)`` may be called from any thread (the launcher reports dead child processes
    through it); the coordinator then stops the run and raises ``exc``.
    """

    def __init__(self, session, scenario, *, run_id: str, secret: bytes | None = None,
                 clock: ClockOptions | None = None, progress: Progress | None = None,
                 hooks: CoordinatorHooks | None = None, broadcast_length: int = 6):
        clock = clock or ClockOptions()
        progress = progress or Progress()
        hooks = hooks or CoordinatorHooks()
        sync = clock.sync
        self.by_neighbours = protocol.check_sync(scenario, sync) == protocol.NEIGHBOURS
        self.bus = _bus(session)
        self.keys = Keys(run_id)
        self.run_id = run_id
        self.codec = codec.Codec(run_id, codec.insecure_secret(run_id) if secret is None else secret)
        self.partial: dict[int, codec.Result] = {}   # records handed over on an abort
        self.n = int(scenario.n_followers)
        self.n_ticks = int(scenario.n_ticks)
        self.tick_s = float(scenario.time.tick)
        self.b = int(broadcast_length)
        self.startup_timeout = clock.timeouts.startup
        self.wait_timeout = clock.timeouts.wait
        self.progress = progress.report
        self.progress_interval = progress.interval
        self.after_ticks = hooks.after_ticks
        self.before_stop = hooks.before_stop
        self.on_crash = hooks.on_crash
        self.status = progress.status
        self.pace_rate = clock.pacing.rate            # --pace R (None: as fast as it goes)
        self.pace_tolerance = clock.pacing.tolerance
        self.pace = self.late = None
        from zenform.runtime.network.faults import crash_ticks
        self.crash_at = crash_ticks(scenario) if hasattr(scenario, "faults") else {}
        self.crashed: dict[int, dict] = {}    # agent -> what on_crash reported
        self.dead: set[int] = set()
        self.tick: int | None = None  # None before tick 0
        self.running = False
        self._present: set[int] = set()
        self._ready: set[int] = set()
        self.admitted: set[int] = set()   # agents whose valid Hello came (membership)
        self.hello_sub = None
        self._cond = threading.Condition()
        self._pending: list[BaseException] = []
        self.wd: Watchdog | None = None
        self.results: dict[int, codec.Result] = {}

    def fail(self, exc: BaseException) -> None:
        if self.wd is not None:
            self.wd.fail(exc)
        else:
            self._pending.append(exc)
        with self._cond:
            self._cond.notify_all()

    # --- the run --------------------------------------------------------------------------

    def run(self) -> CoordinatorReport:
        keys, bus = self.keys, self.bus
        t_start = time.monotonic()
        self.c = {"grants_sent": 0, "grant_bytes": 0, "grant_deliveries": 0, "acks_received": 0,
                  "ack_bytes": 0, "state_messages": 0, "state_bytes": 0, "stops_sent": 0,
                  "sync": protocol.NEIGHBOURS if self.by_neighbours else protocol.COORDINATOR,
                  "wait_s": 0.0, "startup_s": 0.0, "ticks_s": 0.0}
        self.hello_sub = bus.subscriber(keys.all_hellos)
        self.ack_sub = bus.subscriber(keys.all_acks)
        self.result_sub = bus.subscriber(keys.all_results)
        self.grant_pub = bus.publisher(keys.grant)
        self.wake_ack, self.wake_result = keys.ack(0), keys.result(0)   # the keys a wait is woken on
        with Watchdog(bus, self.codec) as wd:
            self.wd = wd
            for exc in self._pending:
                wd.fail(exc)
            live, ready = self._watch_members(wd)
            token = bus.token(keys.alive_coordinator)
            try:
                self._wait_for_agents()
                self.c["startup_s"] = time.monotonic() - t_start
                self._ticks()
                self._collect_results()
                return self._stop(t_start)
            except BaseException as exc:
                self._abort(exc)
                raise
            finally:
                self.running = False
                self._drop_hellos()
                token.undeclare()
                live.undeclare()
                ready.undeclare()
                self.wd = None

    def _ticks(self) -> None:
        """Every tick, by the clock of the sync mode; timing and CPU counters."""
        c = self.c
        t_ticks = time.monotonic()
        cpu_start = cpu.thread_split()
        clock = (NeighbourClock if self.by_neighbours else GrantClock)(self)
        if self.pace_rate is not None:
            self._start_pace()
        clock.run(t_ticks)
        if self.late is not None:
            c["pace_late"] = self.late.counters()
        c["ticks_s"] = time.monotonic() - t_ticks
        c.update(cpu.since(cpu_start))
        if self.after_ticks is not None:
            self.after_ticks()      # the kernel's sample: before the Results are released
        clock.finish()
        c["grant_deliveries"] = self.n * c["grants_sent"]

    def _start_pace(self) -> None:
        """The run's ``pacing.Pace`` (t0 = now + ``pacing.LEAD_S``), recorded in the counters."""
        self.pace = p = pacing.new_pace(self.tick_s, self.pace_rate, self.pace_tolerance)
        self.late = None if self.by_neighbours else pacing.LateTicks(p)
        self.c["pace"] = {"rate": self.pace_rate, "period_s": p.period_ns / 1e9,
                          "tolerance_s": p.tolerance_ns / 1e9, "t0_ns": p.t0_ns,
                          "measured_by": "agents" if self.by_neighbours else "coordinator"}

    def _collect_results(self) -> None:
        """Every agent's ``Result`` (bounded), then any late ``Fault`` after the last ack."""
        n, wait = self.n, protocol.end_timeout(self.wait_timeout)
        deadline = time.monotonic() + wait
        while len(self.results) < n:
            msg = self.wd.recv(self.result_sub, self.wake_result, deadline, codec.MAX_RESULT)
            if msg is None:
                missing = ", ".join(f"agent {a}" for a in range(n) if a not in self.results)
                raise LockstepTimeout(sender=missing, receiver="coordinator", tick=self.n_ticks,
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
        c = self.c
        self.running = False
        kernel = self.before_stop() if self.before_stop is not None else None
        self.grant_pub.put(self.codec.encode(codec.Stop(self.run_id, True, self.n_ticks, "complete")))
        c["stops_sent"] += 1
        # Keep our token until the agents have read the Stop and left: Zenoh may
        # deliver the token's removal (control priority) before the Stop (data).
        linger = time.monotonic() + protocol.STOP_LINGER
        with self._cond:
            while self._present and time.monotonic() < linger:
                self._cond.wait(0.05)
        if self.progress is not None:
            self.progress(self.progress_report(self.n_ticks, c["ticks_s"]))
        c["crashed"] = [self.crashed[a] for a in sorted(self.crashed)]
        c["rejected"] = self.codec.counts()
        return CoordinatorReport(self.run_id, self.n_ticks, self.results, c,
                                 time.monotonic() - t_start, kernel)

    def _abort(self, exc: BaseException) -> None:
        """``Stop(ok=False)`` to everyone, then the survivors' records (``partial``)."""
        self.running = False
        try:
            self.grant_pub.put(self.codec.encode(codec.Stop(self.run_id, False, self.tick or 0,
                                                            f"{type(exc).__name__}: {exc}")))
            if self.tick is not None:
                self._collect_partial(exclude=_lost_in(exc))
        except BaseException:
            pass

    # --- what the clocks call -------------------------------------------------------------

    def count_states(self, a: int, k: int, after_seq: int, seq: int) -> None:
        """Agent a's broadcasts ``after_seq + 1 .. seq``, acknowledged at tick k."""
        c = self.c
        for s in range(after_seq + 1, seq + 1):
            c["state_bytes"] += codec.state_size(self.run_id, a, k, s, self.b)
        c["state_messages"] += seq - after_seq

    def crash(self, agents, k: int) -> None:
        """Collect the crashing agents' records, then have them killed (``on_crash``)."""
        wait = protocol.end_timeout(self.wait_timeout)
        deadline = time.monotonic() + wait
        want = set(agents) - set(self.results)
        while want:
            msg = self.wd.recv(self.result_sub, self.wake_result, deadline, codec.MAX_RESULT)
            if msg is None:
                raise LockstepTimeout(sender=", ".join(f"agent {a}" for a in sorted(want)),
                                      receiver="coordinator", tick=k, waited=wait,
                                      what="record of a crashing agent")
            self._offer_result(msg)
            want -= set(self.results)
        for a in agents:
            with self._cond:
                self.dead.add(a)
            info = self.on_crash(a, k) if self.on_crash is not None else None
            self.crashed[a] = {"agent": a, "tick": k, "time": k * self.tick_s, **(info or {})}

    def _offer_result(self, msg) -> None:
        kind = protocol.admit_result(msg, self.n, self.results)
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
        want = set(range(self.n)) - self.dead - set(exclude)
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
        c = self.c
        return {"tick": ticks_done, "n_ticks": self.n_ticks, "sim_time": ticks_done * self.tick_s,
                "ticks_per_s": ticks_done / elapsed if elapsed > 0 else 0.0,
                "state_messages": c["state_messages"], "state_bytes": c["state_bytes"],
                "sync_messages": self._clock_messages(ticks_done)}

    def _clock_messages(self, ticks_done: int) -> int:
        """The clock plane's messages so far: grants and one ack per agent per tick, or under
        neighbour sync the grant, the progress acks and a quiet note per tick without a State."""
        c = self.c
        if not self.by_neighbours:
            return c["grants_sent"] + ticks_done * self.n
        return c["grants_sent"] + c["acks_received"] + max(0, ticks_done * self.n - c["state_messages"])
