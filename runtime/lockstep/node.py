"""One follower of a distributed run: the agent node, on its two planes (``bus.Planes``).

In tick k the node waits for what it is owed: the grant and the owed States, or under
neighbour sync each neighbour's message of tick k-1. It then runs ``agent.step(k, held)``,
publishes its ``State`` if it triggered, and then its ``Ack`` or quiet note. After the last
tick it sends its ``Result`` and waits for ``Stop``. ``phases()`` runs the node as a
generator, so that one thread can drive several nodes (scale mode), pausing in each tick
once it has gathered what it is owed (``GATHERED``: a driver may step a group of agents at
once and send each node its outcome) and once it has sent (``TICK``). docs/runtime.md, "Inside
an agent node"; docs/architecture.md, "One tick".
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable

from zenform.agents.graphs import listeners
from zenform.runtime.engine.factory import (
    agent_factory_for,
    held_rows,
    initial_broadcasts,
    law_info,
    neighbours_of,
    warm_up,
)
from zenform.runtime.errors import CoordinatorLost, LockstepTimeout
from zenform.runtime.lockstep import cpu, pacing
from zenform.runtime.lockstep.feeds import Feeds
from zenform.runtime.lockstep.finish import EndOfRun, final_counts, result_of
from zenform.runtime.lockstep.inbound import Inbound
from zenform.runtime.lockstep.options import NodeOptions
from zenform.runtime.lockstep.presence import Roster
from zenform.runtime.lockstep.seat import Recorder, Seat
from zenform.runtime.network import faults
from zenform.runtime.results.traffic import AgentCounters
from zenform.runtime.transport.bus import (
    Planes,
    Publisher,
    Ticker,
    Token,
    Transport,
    Watchdog,
    as_planes,
    find_stop,
)
from zenform.runtime.wire import codec, protocol
from zenform.runtime.wire.keys import Keys

#: where ``phases`` pauses: alive token declared; ready; a tick gathered (its step owed); a
#: tick done (sent); Result published
DECLARED, READY, GATHERED, TICK, PUBLISHED = "declared", "ready", "gathered", "tick", "published"


class AgentNode:
    """Follower ``index`` on the transport ``open_bus()`` opens (``spawn.NodeSpec`` options).

    ``secret``: the run's key for the message tags (None: the insecure key derived from the
    run id). Anything arriving that is not a valid message of this run is rejected, counted
    by kind and changes nothing. ``options``: its sync, timeouts and whether it is a client
    (``options.NodeOptions``). ``recorder()``: an ``AgentRecorder`` (None: unrecorded).
    Raises ``TransportError`` subclasses: ``LockstepTimeout`` naming sender, receiver and
    tick; ``CoordinatorLost``. The counters (``AgentCounters.as_dict()``) are the value of
    ``phases()``.
    """

    def __init__(self, scenario, index: int, open_bus: Callable[[], Transport | Planes], *, run_id: str,
                 secret: bytes | None = None, agent_factory=None, options: NodeOptions | None = None,
                 recorder: Callable[[], Recorder] | None = None):
        options = options or NodeOptions()
        self.by_neighbours = protocol.check_sync(scenario, options.sync) == protocol.NEIGHBOURS
        self.scenario, self.i, self.open_bus = scenario, int(index), open_bus
        self.run_id, self.keys = run_id, Keys(run_id)
        self.cod = codec.Codec(run_id, codec.insecure_secret(run_id) if secret is None else secret)
        self.reject = self.cod.reject
        self.agent_factory, self.recorder = agent_factory, recorder
        self.wait_timeout, self.startup_timeout = options.timeouts.wait, options.timeouts.startup
        self.client = options.client
        self.n_ticks = int(scenario.n_ticks)
        self.seat = Seat(run_id, self.i, self.cod, self.n_ticks, self.wait_timeout)
        self.me = self.seat.me
        self.k = -1
        self.published = self.crashed = False
        self.tokens: list = []
        self.ready: Token | None = None
        self.triggers: list[int] = []
        self.pace: pacing.Pace | None = None         # neighbour sync, paced: from Grant(0) (``pacing``)
        self.late: pacing.LateTicks | None = None
        self.mates: frozenset[int] = frozenset()    # the followers of its process (scale mode)
        self.ticker: Ticker | None = None           # its process's watchdog thread (None: its own)
        self.feeds: Feeds | None = None             # its process's feeds (None: its own)
        self.dismissed = False      # set by its driver: closed, it ends without record or Fault
        self.company: list[AgentNode] = []          # the nodes one thread drives with it, itself too

    # --- start-up -------------------------------------------------------------------------

    def _build(self) -> None:
        """The agent, what it holds at t = 0, its fault inbox and counters (before the bus)."""
        sc, i = self.scenario, self.i
        factory = agent_factory_for(self.agent_factory, sc)
        self.agent = factory(sc, i)
        self.nbrs = nbrs = neighbours_of(self.agent, sc, i)
        init = initial_broadcasts(factory, sc, nbrs)
        law = law_info(factory, sc, self.agent)
        held = held_rows(nbrs, init, law.broadcast_length)
        warm_up(factory, sc, i, held)
        self.rec = self.recorder() if self.recorder is not None else None
        self.c = AgentCounters.for_neighbours(nbrs, pid=os.getpid(), host=socket.gethostname())
        self.c.mates = sorted(set(nbrs) & self.mates) or None
        self.seq = 0
        faulted = not sc.plain
        self.inbox = faults.DelayLine(sc, i, nbrs, held, predictor=law.supports_predictor) if faulted else None
        self.crash = faults.crash_ticks(sc) if faulted else {}
        self.crash_at = self.crash.get(i)
        self.cpu_start: tuple[float, float] | None = None
        self.inbound = Inbound(self.seat, nbrs, held, inbox=self.inbox, counters=self.c, rec=self.rec,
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
        self.inbound.bind(planes, keys, wd, notes=self.by_neighbours, feeds=self.feeds)
        self.state_pub = control.publisher(keys.state(i))
        self.note_pub: Publisher | None = clock.publisher(keys.note(i)) if self.by_neighbours else None
        self.ack_pub = clock.publisher(keys.ack(i))
        self.result_pub = clock.publisher(keys.result(i))
        self.hello_pub = clock.publisher(keys.hello(i))
        self.roster.watch(planes, wd)
        self.end = EndOfRun(self.seat, wd, self.grant_sub, self.grant_key, result_pub=self.result_pub,
                            ack_pub=self.ack_pub, done=lambda: self.published or self.crashed)
        if self.by_neighbours:
            self.end.watch_stop(clock)      # an abort heard mid-wait (``stop_watch``)
        self.tokens = [control.token(keys.alive_control(i)), clock.token(keys.alive_agent(i))]

    def _await_listeners(self) -> None:
        """Block until the ``alive`` token of every listener is seen (bounded), then ready."""
        self.roster.await_listeners(listeners(self.scenario.adjacency, self.i), self.startup_timeout)
        self.ready = self.bus.clock.token(self.keys.ready_agent(self.i))
        self._hello()

    def _hello(self) -> None:
        """The sealed ``Hello`` that admits this agent (``protocol`` "Membership")."""
        self.hello_pub.put(self.cod.encode(codec.Hello(self.run_id, self.i)))
        self.next_hello = time.monotonic() + protocol.HELLO_EVERY

    def _hellos(self) -> None:
        """Its ``Hello`` again, and those of its ``company`` that are ready and wait for their
        first grant too: a ``Hello`` may be lost (a publisher's first put can go before its
        router has matched it), and while this node blocks their thread cannot repeat theirs."""
        for node in self.company or [self]:
            if node is self or (node.ready is not None and node.k < 0):
                node._hello()

    def _start_ticks(self) -> None:
        """The first grant is owed within the start-up wait; CPU time counts from here."""
        self.deadline = time.monotonic() + self.startup_timeout
        self.cpu_start = cpu.thread_split()

    # --- ticks ----------------------------------------------------------------------------

    def tick(self) -> bool:
        """One tick alone: ``gather``, the agent's own step, ``finish``. False once the last
        grant's broadcasts are drained, or at a scheduled crash (``crashed``)."""
        if not self.gather():
            return False
        self.finish(self.step_alone())
        return True

    def gather(self) -> bool:
        """The first half of a tick: its start, the owed states taken, the inbox drained.
        False once the last grant's broadcasts are drained, or at a scheduled crash."""
        perf = time.perf_counter
        if self.pace is not None and self.k + 1 < self.n_ticks:      # paced: not before its start
            self.c.pace_wait_s += pacing.wait_until(self.pace.start(self.k + 1))
        t0 = perf()
        owed = self._neighbour_round() if self.by_neighbours and self.k >= 0 else self._await_grant()
        if owed is None:
            return False
        self.inbound.take(owed, self.k, self.deadline)
        # every tick, either clock: what waits in the inbox is read and kept, so a flood on
        # a key no tick needs yet cannot pile up unread (past its capacity the inbox fails
        # the run: ``bus.InboxOverflow``; docs/wire-format.md, Floods)
        self.inbound.drain(self.k)
        self.c.wait_s += perf() - t0
        return self.k < self.n_ticks

    def held(self):
        """The rows the agent integrates the gathered tick with."""
        return self.inbound.held_for(self.k)

    def step_alone(self) -> bool:
        """The agent's own ``step`` of the gathered tick; whether it broadcasts."""
        t1 = time.perf_counter()
        if self.rec is not None:
            self.rec.maybe_flush(self.agent, self.k)
        triggered = bool(self.agent.step(self.k, self.held()))
        self.c.compute_s += time.perf_counter() - t1
        return triggered

    def finish(self, triggered: bool) -> None:
        """The second half of a tick: the sends of the step's outcome ``triggered``."""
        t2 = time.perf_counter()
        k = self.k
        self._send(k, triggered)
        if self.late is not None:
            self.late.note(k, time.monotonic_ns(), self.i)
        self.c.send_s += time.perf_counter() - t2

    def _await_grant(self):
        """The next grant's broadcasters; None at a scheduled crash (the record published)."""
        while True:
            first = self.k < 0          # until the first grant: repeat the Hello
            wait_to = min(self.deadline, self.next_hello) if first else self.deadline
            msg = self.wd.recv(self.grant_sub, self.grant_key, wait_to)
            if msg is None and first and time.monotonic() < self.deadline:
                self._hellos()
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
        self.c.grants_received += 1
        if msg.pace is not None and self.by_neighbours and self.pace is None:
            self._take_pace(msg.pace)
        if self.crash_at is not None and k >= self.crash_at:
            self._crash_out(k)
            return None
        self.deadline = time.monotonic() + self.wait_timeout
        return msg.broadcasters

    def _take_pace(self, pace) -> None:
        """Grant(0)'s pace (t0, period, tolerance; ``pacing``): wait for tick 0's start."""
        self.pace = pacing.Pace(*pace).local()
        self.late = pacing.LateTicks(self.pace)
        self.c.pace_wait_s += pacing.wait_until(self.pace.start(0))

    def _neighbour_round(self) -> list[int] | None:
        """Neighbour sync: tick k starts once every neighbour's message of tick k-1 (its
        State or its quiet note) is in; returns those that broadcast (None at a scheduled
        crash, the record published)."""
        self.k = k = self.k + 1
        if self.crash_at is not None and k >= self.crash_at:
            self._crash_out(k)
            return None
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
            c.state_sent += 1
            c.state_bytes += len(payload)
        if not self.by_neighbours:
            ack_to: tuple[Publisher, ...] = (self.ack_pub,)
        else:
            ack_to = () if triggered or self.note_pub is None else (self.note_pub,)
            if protocol.progress_due(k, self.n_ticks):
                ack_to += (self.ack_pub,)
            if not ack_to:
                return
            c.note_sent += not triggered
        payload = self.cod.encode(codec.Ack(self.run_id, self.i, k, triggered, self.seq))
        for pub in ack_to:
            pub.put(payload)
        c.ack_sent += len(ack_to)
        c.ack_bytes += len(payload) * len(ack_to)

    # --- the end ----------------------------------------------------------------------------

    def _record(self, crashed_at: int | None = None) -> codec.Result:
        """Its ``Result`` so far (``finish.final_counts``, ``finish.result_of``)."""
        final_counts(self.c, cpu_start=self.cpu_start, inbox=self.inbox, late=self.late, crashed_at=crashed_at)
        return result_of(self.seat, self.agent, self.triggers, self.c, self.k)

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
        with as_planes(self.open_bus()) as bus, Watchdog(bus, self.cod, ticker=self.ticker) as wd:
            self._declare(bus, wd)
            try:
                yield DECLARED
                self._await_listeners()
                yield READY
                self._start_ticks()
                while self.gather():
                    # a group's driver sends the step's outcome (``spawn.run_nodes``); None: step alone
                    triggered = yield GATHERED
                    self.finish(self.step_alone() if triggered is None else bool(triggered))
                    yield TICK
                if self.crashed:
                    return self.end.await_kill(self.crash_counters)
                counters = self._publish_result()
                yield PUBLISHED
                return self.end.await_stop(counters)
            except BaseException as exc:
                if not self.dismissed:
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
