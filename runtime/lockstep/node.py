"""One follower of a distributed run: the agent node, on ``bus.Planes`` (or one transport).

Two planes (``bus.Planes``): its States go out on the control plane, everything else (acks,
tick notes, its Result, tokens) on the clock plane; grants come in on the clock plane.

Per tick k the node (1) waits for ``Grant(k, B)`` where B is the set of agents that
broadcast at the end of tick k-1 (under neighbour sync, after tick 0, for each neighbour's
message of tick k-1 instead, its State or its quiet note: ``protocol``); (2) for every
neighbour j in B waits for j's ``State`` of tick k-1 and holds it (``inbound.Inbound``,
``delivery.held_from``); (3) runs ``agent.step(k, held)``; (4) if it triggered, publishes its
``State`` (tick k) and then (5) its ``Ack(k, broadcast, seq)`` (under neighbour sync only
when it did not broadcast, and at progress ticks). ``Grant(n_ticks, B)`` ends the run: the
node drains the last broadcasts, publishes its ``Result`` and waits for ``Stop``.

Before tick 0 the node declares its subscribers, publishers and presence watches, then its
``alive`` tokens, waits for its listeners' tokens and says ``Hello`` until the first grant
(``node_presence.Roster``: who it has seen, and when a lost token fails the run). Its
record, the waits after the last tick and the partial record it hands over on an abort are
``node_finish``'s; what it is owed and holds is ``inbound.Inbound``'s.

Under a fault schedule (``runtime/network/faults.py``) every owed ``State`` is still received from
the wire, then handed to the node's ``Inbox``, which drops it, holds it back until its due
tick, or holds it (with the predictor applied), exactly as in the in-process engine. A node
scheduled to crash before tick ``k_c`` publishes its ``Result`` (its record up to the crash)
when it gets ``Grant(k_c)`` (under neighbour sync: when it reaches tick ``k_c``, then its
crash notice; its listeners stop waiting for it, ``protocol``) and then waits: the
launcher SIGKILLs it (``node_finish.EndOfRun.await_kill``).

Paced under neighbour sync (``--pace R``, ``runtime/lockstep/pacing.py``): ``Grant(0)`` carries the
pace (t0, period, tolerance); the node starts no tick k before ``t0 + k * period`` and notes
each tick's end against its deadline (``pacing.LateTicks``, ``pace_late`` in its Result's
counters). Under the grant clock the coordinator paces and measures.

``AgentNode.phases()`` runs the node as a generator that pauses where another node of the
same thread may have to act first (``DECLARED``, ``READY``, ``TICK``, ``PUBLISHED``), so one
thread can drive several round-robin (scale mode, ``spawn.run_nodes``).
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable

from zenform.runtime.wire import codec, protocol
from zenform.runtime.lockstep import cpu, pacing
from zenform.runtime.network import faults
from zenform.runtime.transport.bus import Planes, Transport, Watchdog, as_planes, find_stop
from zenform.runtime.errors import CoordinatorLost, LockstepTimeout
from zenform.runtime.engine.factory import (agent_factory_for, held_rows, initial_broadcasts, listeners_of,
                                     neighbours_of, warm_up)
from zenform.runtime.lockstep.inbound import Inbound
from zenform.runtime.wire.keys import Keys
from zenform.runtime.lockstep.finish import EndOfRun, result_of
from zenform.runtime.lockstep.presence import Roster

#: where ``phases`` pauses: alive token declared; ready; a tick done; Result published
DECLARED, READY, TICK, PUBLISHED = "declared", "ready", "tick", "published"


class AgentNode:
    """Follower ``index`` on the transport ``open_bus()`` opens (``spawn.NodeSpec`` options).

    ``secret``: the run's key for the message tags (None: the insecure key derived from the
    run id). Anything arriving that is not a valid message of this run is rejected, counted
    by kind and changes nothing. ``recording``: an ``AgentRecorder`` or None. Raises
    ``TransportError`` subclasses: ``LockstepTimeout`` naming sender, receiver and tick;
    ``CoordinatorLost``. The counters are the value of ``phases()``.
    """

    def __init__(self, scenario, index: int, open_bus: Callable[[], Transport], *, run_id: str,
                 secret: bytes | None = None, agent_factory=None,
                 wait_timeout: float = protocol.WAIT_TIMEOUT,
                 startup_timeout: float = protocol.STARTUP_TIMEOUT, client: bool = True,
                 recorder: Callable[[], object] | None = None, sync: str = protocol.COORDINATOR):
        self.by_neighbours = protocol.check_sync(scenario, sync) == protocol.NEIGHBOURS
        self.scenario, self.i, self.open_bus = scenario, int(index), open_bus
        self.run_id, self.keys = run_id, Keys(run_id)
        self.cod = codec.Codec(run_id, codec.insecure_secret(run_id) if secret is None else secret)
        self.reject = self.cod.reject
        self.agent_factory, self.recorder = agent_factory, recorder
        self.wait_timeout, self.startup_timeout, self.client = wait_timeout, startup_timeout, client
        self.n_ticks = int(scenario.n_ticks)
        self.me = f"agent {self.i}"
        self.k = -1
        self.published = self.crashed = False
        self.tokens: list = []
        self.ready = None
        self.triggers: list[int] = []
        self.pace = self.late = None         # neighbour sync, paced: from Grant(0) (``pacing``)

    # --- start-up -------------------------------------------------------------------------

    def _build(self) -> None:
        """The agent, what it holds at t = 0, its fault inbox and counters (before the bus)."""
        sc, i = self.scenario, self.i
        factory = agent_factory_for(self.agent_factory, sc)
        self.agent = factory(sc, i)
        self.nbrs = nbrs = neighbours_of(self.agent, sc, i)
        init = initial_broadcasts(factory, sc, nbrs)
        held = held_rows(nbrs, init)
        warm_up(factory, sc, i, held)
        self.rec = self.recorder() if self.recorder is not None else None
        self.c = {"state_sent": 0, "state_bytes": 0, "ack_sent": 0, "ack_bytes": 0, "note_sent": 0,
                  "grants_received": 0,
                  "delivered_from": {j: 0 for j in nbrs}, "delivered_bytes_from": {j: 0 for j in nbrs},
                  "wait_s": 0.0, "compute_s": 0.0, "send_s": 0.0, "pace_wait_s": 0.0, "pid": os.getpid(),
                  "host": socket.gethostname()}
        self.seq = 0
        faulted = not getattr(sc, "plain", True)
        self.inbox = faults.Inbox(sc, i, nbrs, init) if faulted else None
        self.crash = faults.crash_ticks(sc) if faulted else {}
        self.crash_at = self.crash.get(i)
        self.cpu_start = None
        self.inbound = Inbound(self.me, self.run_id, self.cod, nbrs, held,
                               {j: len(v) for j, v in init.items()}, inbox=self.inbox, counters=self.c,
                               rec=self.rec, n_ticks=self.n_ticks, wait_timeout=self.wait_timeout,
                               crash=self.crash)
        self.roster = Roster(self.keys, self.me, nbrs, self.crash, n_ticks=self.n_ticks,
                             tick=lambda: self.k, client=self.client, clock=self.by_neighbours)

    def _declare(self, planes: Planes, wd: Watchdog) -> None:
        """Subscribers and publishers of both planes (``bus.Planes``: the State on the
        control plane, all else on the clock plane), the presence watches, then the
        tokens: ``alive/control/<i>`` (after the control subscribers), then ``alive/agent/<i>``
        on the clock plane (last of all: what the coordinator and membership watch)."""
        keys, i = self.keys, self.i
        control, clock = planes.control, planes.clock
        self.bus, self.wd = planes, wd
        self.grant_key = keys.grant
        self.grant_sub = clock.subscriber(self.grant_key)
        self.inbound.bind(planes, keys, wd, notes=self.by_neighbours)
        self.state_pub = control.publisher(keys.state(i))
        self.note_pub = clock.publisher(keys.note(i)) if self.by_neighbours else None
        self.ack_pub = clock.publisher(keys.ack(i))
        self.result_pub = clock.publisher(keys.result(i))
        self.hello_pub = clock.publisher(keys.hello(i))
        self.roster.watch(planes, wd)
        self.end = EndOfRun(self.me, self.run_id, i, self.cod, wd, self.grant_sub, self.grant_key,
                            result_pub=self.result_pub, ack_pub=self.ack_pub, n_ticks=self.n_ticks,
                            wait_timeout=self.wait_timeout, done=lambda: self.published or self.crashed)
        if self.by_neighbours:
            self.end.watch_stop(clock)      # an abort heard mid-wait (``stop_watch``)
        self.tokens = [control.token(keys.alive_control(i)), clock.token(keys.alive_agent(i))]

    def _await_listeners(self) -> None:
        """Block until the ``alive`` token of every listener is seen (bounded), then ready."""
        self.roster.await_listeners(listeners_of(self.scenario, self.i), self.startup_timeout)
        self.ready = self.bus.clock.token(self.keys.ready_agent(self.i))
        self._hello()

    def _hello(self) -> None:
        """The sealed ``Hello`` that admits this agent (``protocol`` "Membership")."""
        self.hello_pub.put(self.cod.encode(codec.Hello(self.run_id, self.i)))
        self.next_hello = time.monotonic() + protocol.HELLO_EVERY

    def _start_ticks(self) -> None:
        """The first grant is owed within the start-up wait; CPU time counts from here."""
        self.deadline = time.monotonic() + self.startup_timeout
        self.cpu_start = cpu.thread_split()

    # --- ticks ----------------------------------------------------------------------------

    def tick(self) -> bool:
        """One tick: its start, the owed states, the step, the sends. False once the last
        grant's broadcasts are drained, or at a scheduled crash (``crashed``)."""
        perf = time.perf_counter
        if self.pace is not None and self.k + 1 < self.n_ticks:      # paced: not before its start
            self.c["pace_wait_s"] += pacing.wait_until(self.pace.start(self.k + 1))
        t0 = perf()
        owed = self._neighbour_round() if self.by_neighbours and self.k >= 0 else self._await_grant()
        if owed is None:
            return False
        self.inbound.take(owed, self.k, self.deadline)
        # every tick, either clock: what waits in the inbox is read and kept, so a flood on
        # a key no tick needs yet cannot pile up unread (past its capacity the inbox fails
        # the run: ``bus.InboxOverflow``; docs/wire-format.md, Floods)
        self.inbound.drain(self.k)
        t1 = perf()
        c, k = self.c, self.k
        c["wait_s"] += t1 - t0
        if k >= self.n_ticks:
            return False
        if self.rec is not None:
            self.rec.maybe_flush(self.agent, k)
        triggered = bool(self.agent.step(k, self.inbound.held_for(k)))
        t2 = perf()
        self._send(k, triggered)
        if self.late is not None:
            self.late.note(k, time.monotonic_ns(), self.i)
        c["compute_s"] += t2 - t1
        c["send_s"] += perf() - t2
        return True

    def _await_grant(self):
        """The next grant's broadcasters; None at a scheduled crash (the record published)."""
        while True:
            first = self.k < 0          # until the first grant: repeat the Hello
            wait_to = min(self.deadline, self.next_hello) if first else self.deadline
            msg = self.wd.recv(self.grant_sub, self.grant_key, wait_to)
            if msg is None and first and time.monotonic() < self.deadline:
                self._hello()
                continue
            if msg is None:
                raise LockstepTimeout(sender="coordinator", receiver=self.me, tick=self.k + 1,
                                      waited=self.startup_timeout if self.k < 0 else self.wait_timeout,
                                      what="grant")
            if type(msg) is codec.Stop:
                raise CoordinatorLost(f"{self.me}: the coordinator stopped the run at tick {msg.tick}: {msg.reason}")
            kind = protocol.admit_grant(msg, self.k)
            if kind is None:
                break
            self.reject(kind)
        if self.k < 0:
            self.roster.trust_coordinator()
        self.k = k = msg.tick
        self.c["grants_received"] += 1
        if msg.pace is not None and self.by_neighbours and self.pace is None:
            self._take_pace(msg.pace)
        if self.crash_at is not None and k >= self.crash_at:
            return self._crash_out(k)
        self.deadline = time.monotonic() + self.wait_timeout
        return msg.broadcasters

    def _take_pace(self, pace) -> None:
        """Grant(0)'s pace (t0, period, tolerance; ``pacing``): wait for tick 0's start."""
        self.pace = pacing.Pace(*pace).local()
        self.late = pacing.LateTicks(self.pace)
        self.c["pace_wait_s"] += pacing.wait_until(self.pace.start(0))

    def _neighbour_round(self) -> list[int] | None:
        """Neighbour sync: tick k starts once every neighbour's message of tick k-1 (its
        State or its quiet note) is in; returns those that broadcast (None at a scheduled
        crash, the record published)."""
        self.k = k = self.k + 1
        if self.crash_at is not None and k >= self.crash_at:
            return self._crash_out(k)
        # (not in the last round: the Grant(n_ticks) releasing the Result may wait there already)
        if k < self.n_ticks and protocol.every(k, protocol.STOP_POLL_EVERY) and \
                (stop := find_stop(self.grant_sub, self.cod)):
            raise CoordinatorLost(f"{self.me}: the coordinator stopped the run at tick {stop.tick}: {stop.reason}")
        self.deadline = time.monotonic() + self.wait_timeout
        return self.inbound.round(k, self.deadline)

    def _crash_out(self, k: int) -> None:
        """The scheduled crash before tick k: publish the record (before the launcher's
        SIGKILL); under neighbour sync then the crash notice (``protocol``: an Ack of tick k)."""
        self.published = self.crashed = True
        if self.rec is not None:
            self.rec.finish(self.agent, k)
        record = self._record(k)
        self.result_pub.put(self.cod.encode(record))
        if self.by_neighbours:
            self.ack_pub.put(self.cod.encode(codec.Ack(self.run_id, self.i, k, False, self.seq)))
        self.crash_counters = record.counters
        return None

    def _send(self, k: int, triggered: bool) -> None:
        """The State (if triggered, control plane), then the Ack (clock plane): to the
        coordinator every tick, or under neighbour sync as the quiet note to the listeners
        (only when it did not broadcast: a State stands for its tick's note) and to the
        coordinator for progress (``protocol.progress_due``)."""
        c = self.c
        if triggered:
            self.triggers.append(k)
            if self.rec is not None:
                self.rec.broadcast(k)
            self.seq += 1
            payload = self.cod.encode(codec.state_from_vector(self.run_id, self.i, k, self.seq,
                                                              self.agent.broadcast()))
            self.state_pub.put(payload)
            c["state_sent"] += 1
            c["state_bytes"] += len(payload)
        if not self.by_neighbours:
            ack_to = (self.ack_pub,)
        else:
            ack_to = () if triggered else (self.note_pub,)
            if protocol.progress_due(k, self.n_ticks):
                ack_to += (self.ack_pub,)
            if not ack_to:
                return
            c["note_sent"] += not triggered
        payload = self.cod.encode(codec.Ack(self.run_id, self.i, k, triggered, self.seq))
        for pub in ack_to:
            pub.put(payload)
        c["ack_sent"] += len(ack_to)
        c["ack_bytes"] += len(payload) * len(ack_to)

    # --- the end ----------------------------------------------------------------------------

    def _record(self, crashed_at: int | None = None) -> codec.Result:
        """Its ``Result`` so far (``node_finish.result_of``)."""
        return result_of(self.run_id, self.i, self.agent, self.triggers, self.c, k=self.k,
                         cpu_start=self.cpu_start, inbox=self.inbox, late=self.late,
                         rejected=self.cod.counts(), crashed_at=crashed_at)

    def _publish_result(self) -> dict:
        """After the last tick (under neighbour sync once ``Grant(n_ticks)`` came): the Result."""
        if self.by_neighbours:
            self.end.await_collect()
        if self.rec is not None:
            self.rec.finish(self.agent, self.n_ticks)
        result = self._record()
        self.published = True
        self.result_pub.put(self.cod.encode(result))
        return result.counters

    def _abort(self, exc: BaseException) -> None:
        self.end.abort(exc, None if self.published else self._record, self.k,
                       lambda: self.roster.coordinator_gone)

    def _close(self) -> None:
        if self.rec is not None:
            self.rec.finish(self.agent, self.k)        # what an aborted run got to (no-op when done)
        for t in (self.ready, *self.tokens, *self.roster.channels(), self.end.stop_watch):
            if t is not None:
                t.undeclare()

    def phases(self):
        """The node as a generator (see the module docstring); its value is the counters."""
        self._build()
        with as_planes(self.open_bus()) as bus, Watchdog(bus, self.cod) as wd:
            self._declare(bus, wd)
            try:
                yield DECLARED
                self._await_listeners()
                yield READY
                self._start_ticks()
                while self.tick():
                    yield TICK
                if self.crashed:
                    return self.end.await_kill(self.crash_counters)
                counters = self._publish_result()
                yield PUBLISHED
                return self.end.await_stop(counters)
            except BaseException as exc:
                self._abort(exc)
                raise
            finally:
                self._close()

    def run(self) -> dict:
        """Drive ``phases`` to its end; returns the counters."""
        phases = self.phases()
        while True:
            try:
                next(phases)
            except StopIteration as done:
                return done.value
