"""The lock-step clock: grants ticks, collects acknowledgements, watches membership.

Protocol, one round trip per tick:

1. Start-up: wait (bounded) until the ``ready`` liveliness token of every agent is present.
   An agent declares its ``alive`` token after all its subscribers, and its ``ready`` token
   once it has seen the ``alive`` tokens of all the agents that listen to it (so it knows
   their subscribers), so present means ready to receive and to be heard.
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
is followed by a bounded wait (2 s) for the surviving agents' records (``partial``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from zenform.runtime import codec, cpu, transport
from zenform.runtime.errors import AgentFailed, AgentLost, LockstepTimeout, StartupTimeout
from zenform.runtime.keys import Keys


@dataclass
class CoordinatorReport:
    """What the coordinator saw: every agent's ``Result`` and the sync-traffic counters."""

    run_id: str
    n_ticks: int
    results: dict[int, codec.Result] = field(repr=False)
    counters: dict
    wall_s: float
    kernel: dict | None = None


class Coordinator:
    """The clock of one run on an open session (``run()`` drives it to the end).

    ``fail(exc)`` may be called from any thread (the launcher reports dead child processes
    through it); the coordinator then stops the run and raises ``exc``.
    """

    def __init__(self, session: zenoh.Session, scenario, *, run_id: str, secret: bytes | None = None,
                 startup_timeout: float = 60.0, wait_timeout: float = 10.0,
                 progress: Callable[[dict], None] | None = None, progress_interval: float = 0.5,
                 after_ticks: Callable[[], None] | None = None,
                 before_stop: Callable[[], dict | None] | None = None,
                 on_crash: Callable[[int, int], dict | None] | None = None,
                 sync: str = "coordinator"):
        from zenform.runtime.agent_process import NEIGHBOURS, check_sync
        self.by_neighbours = check_sync(scenario, sync) == NEIGHBOURS
        self.session = session
        self.keys = Keys(run_id)
        self.run_id = run_id
        self.codec = codec.Codec(run_id, codec.insecure_secret(run_id) if secret is None else secret)
        self.partial: dict[int, codec.Result] = {}   # records handed over on an abort
        self.n = int(scenario.n_followers)
        self.n_ticks = int(scenario.n_ticks)
        self.tick_s = float(scenario.time.tick)
        self.startup_timeout = startup_timeout
        self.wait_timeout = wait_timeout
        self.progress = progress
        self.progress_interval = progress_interval
        self.after_ticks = after_ticks
        self.before_stop = before_stop
        self.on_crash = on_crash
        from zenform.runtime.faults import crash_ticks
        self.crash_at = crash_ticks(scenario) if hasattr(scenario, "faults") else {}
        self.crashed: dict[int, dict] = {}    # agent -> what on_crash reported
        self._dead: set[int] = set()
        self.tick: int | None = None  # None before tick 0
        self.running = False
        self._present: set[int] = set()
        self._ready: set[int] = set()
        self._cond = threading.Condition()
        self._pending: list[BaseException] = []
        self._wd: transport.Watchdog | None = None

    def fail(self, exc: BaseException) -> None:
        if self._wd is not None:
            self._wd.fail(exc)
        else:
            self._pending.append(exc)
        with self._cond:
            self._cond.notify_all()

    def _token_agent(self, sample: zenoh.Sample) -> int | None:
        """The follower a liveliness sample is about; None for a key of no agent of this run."""
        try:
            i = self.keys.agent_of(str(sample.key_expr))
        except ValueError:
            return None
        return i if 0 <= i < self.n else None

    def _on_token(self, sample: zenoh.Sample, members: set[int], lost: bool) -> None:
        """An agent's token appeared or went: update ``members``; a vanished ``alive``
        token (``lost``) mid-run fails the run."""
        i = self._token_agent(sample)
        if i is None:
            return
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                members.add(i)
            else:
                members.discard(i)
                if lost and self.running and i not in self._dead:
                    detail = "its liveliness token disappeared"
                    if not transport.router_connected(self.session):
                        detail += " (this process lost the router too)"
                    self._wd.fail(AgentLost(i, self.tick, detail))
            self._cond.notify_all()

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        self._on_token(sample, self._present, lost=True)

    def _on_ready(self, sample: zenoh.Sample) -> None:
        self._on_token(sample, self._ready, lost=False)

    def _wait_for_agents(self) -> None:
        deadline = time.monotonic() + self.startup_timeout
        with self._cond:
            while len(self._ready & self._present) < self.n:
                self._wd.check()
                left = deadline - time.monotonic()
                if left <= 0:
                    missing = [f"agent {i}" for i in range(self.n)
                               if i not in self._ready or i not in self._present]
                    raise StartupTimeout(missing, self.startup_timeout)
                self._cond.wait(min(left, 0.05))
            self.running = True

    def run(self) -> CoordinatorReport:
        keys, run_id, n = self.keys, self.run_id, self.n
        t_start = time.monotonic()
        c = {"grants_sent": 0, "grant_bytes": 0, "grant_deliveries": 0, "acks_received": 0,
             "ack_bytes": 0, "state_messages": 0, "state_bytes": 0,
             "wait_s": 0.0, "startup_s": 0.0, "ticks_s": 0.0}
        ack_sub = transport.subscriber(self.session, keys.all_acks)
        result_sub = transport.subscriber(self.session, keys.all_results)
        grant_pub = transport.publisher(self.session, keys.grant)
        wake_ack, wake_result = keys.ack(0), keys.result(0)
        cod, reject = self.codec, self.codec.reject
        results: dict[int, codec.Result] = {}
        self._results = results
        with transport.Watchdog(self.session, cod) as wd:
            self._wd = wd
            for exc in self._pending:
                wd.fail(exc)
            live = self.session.liveliness().declare_subscriber(
                keys.all_alive_agents, zenoh.handlers.FifoChannel(1024), history=True)
            wd.watch(live, self._on_liveliness)
            ready = self.session.liveliness().declare_subscriber(
                keys.all_ready_agents, zenoh.handlers.FifoChannel(1024), history=True)
            wd.watch(ready, self._on_ready)
            token = self.session.liveliness().declare_token(keys.alive_coordinator)
            try:
                self._wait_for_agents()
                c["startup_s"] = time.monotonic() - t_start
                t_ticks = time.monotonic()
                next_progress = t_ticks + self.progress_interval
                perf = time.perf_counter
                cpu_start = cpu.thread_split()
                broadcasters: list[int] = []
                seen = bytearray(n)
                if self.by_neighbours:     # the agents clock each other after Grant(0)
                    self._neighbour_ticks(c, ack_sub, grant_pub, wd, t_ticks)
                for k in (() if self.by_neighbours else range(self.n_ticks + 1)):
                    self.tick = k
                    payload = cod.encode(codec.Grant(run_id, k, tuple(broadcasters)))
                    grant_pub.put(payload)
                    c["grants_sent"] += 1
                    c["grant_bytes"] += len(payload)
                    if k == self.n_ticks:
                        break
                    broadcasters = []
                    crashing = [a for a, kc in self.crash_at.items() if kc == k]
                    for a in range(n):
                        seen[a] = 1 if (a in self._dead or a in crashing) else 0
                    got = sum(seen)
                    wait = self.wait_timeout if k else max(self.wait_timeout, self.startup_timeout)
                    deadline = time.monotonic() + wait
                    t0 = perf()
                    while got < n:
                        msg = wd.recv(ack_sub, wake_ack, deadline)
                        if msg is None:
                            missing = ", ".join(f"agent {a}" for a in range(n) if not seen[a])
                            raise LockstepTimeout(sender=missing, receiver="coordinator", tick=k,
                                                  waited=wait, what="acknowledgement")
                        t = type(msg)
                        if t is codec.Ack:
                            a = msg.sender
                            if a >= n:
                                reject("sender")
                                continue
                            if msg.tick != k:
                                reject("replay" if msg.tick < k else "tick")
                                continue
                            if seen[a]:
                                reject("replay")
                                continue
                            seen[a] = 1
                            got += 1
                            if msg.broadcast:
                                broadcasters.append(msg.sender)
                                c["state_messages"] += 1
                                c["state_bytes"] += codec.state_size(run_id, msg.sender, k, msg.seq)
                        elif t is codec.Fault and msg.sender < n and msg.tick <= k:
                            raise AgentFailed(msg.sender, msg.tick, msg.reason)
                        else:
                            reject("unexpected" if t is not codec.Fault else "tick")
                    c["wait_s"] += perf() - t0
                    c["acks_received"] += n - len(self._dead) - len(crashing)
                    if crashing:
                        self._crash(crashing, k, result_sub, wake_result, wd, results)
                    broadcasters.sort()
                    if (k & 15) == 0:
                        self._drain_results(result_sub)
                    if self.progress is not None and (k & 63) == 0 and time.monotonic() >= next_progress:
                        now = time.monotonic()
                        next_progress = now + self.progress_interval
                        self.progress(self._progress(k + 1, now - t_ticks, c))
                c["ticks_s"] = time.monotonic() - t_ticks
                c.update(cpu.since(cpu_start))
                if self.after_ticks is not None:
                    self.after_ticks()
                c["grant_deliveries"] = n * c["grants_sent"]
                deadline = time.monotonic() + max(self.wait_timeout, 30.0)
                while len(results) < n:
                    msg = wd.recv(result_sub, wake_result, deadline, codec.MAX_RESULT)
                    if msg is None:
                        missing = ", ".join(f"agent {a}" for a in range(n) if a not in results)
                        raise LockstepTimeout(sender=missing, receiver="coordinator",
                                              tick=self.n_ticks, waited=max(self.wait_timeout, 30.0),
                                              what="result")
                    self._offer_result(msg)
                while (msg := ack_sub.try_recv()) is not None:  # a late Fault after the last ack
                    try:
                        m = cod.decode(msg.payload.to_bytes())
                    except codec.Rejected as exc:
                        reject(exc.kind)
                        continue
                    if type(m) is codec.Fault and m.sender < n:
                        raise AgentFailed(m.sender, m.tick, m.reason)
                    reject("replay" if type(m) is codec.Ack else "unexpected")
                self.running = False
                kernel = self.before_stop() if self.before_stop is not None else None
                grant_pub.put(cod.encode(codec.Stop(run_id, True, self.n_ticks, "complete")))
                # Keep our token until the agents have read the Stop and left: Zenoh may
                # deliver the token's removal (control priority) before the Stop (data).
                linger = time.monotonic() + 5.0
                with self._cond:
                    while self._present and time.monotonic() < linger:
                        self._cond.wait(0.05)
                if self.progress is not None:
                    self.progress(self._progress(self.n_ticks, c["ticks_s"], c))
                c["crashed"] = [self.crashed[a] for a in sorted(self.crashed)]
                c["rejected"] = cod.counts()
                return CoordinatorReport(run_id, self.n_ticks, results, c,
                                         time.monotonic() - t_start, kernel)
            except BaseException as exc:
                self.running = False
                try:
                    grant_pub.put(cod.encode(codec.Stop(run_id, False, self.tick or 0,
                                                        f"{type(exc).__name__}: {exc}")))
                    if self.tick is not None:
                        gone = getattr(exc, "agent", None)
                        self._collect_partial(result_sub, exclude={gone} if isinstance(gone, int) else set())
                except BaseException:
                    pass
                raise
            finally:
                self.running = False
                token.undeclare()
                live.undeclare()
                ready.undeclare()
                self._wd = None

    def _crash(self, agents, k, result_sub, wake_result, wd, results) -> None:
        """Collect the crashing agents' records, then have them killed (``on_crash``)."""
        deadline = time.monotonic() + max(self.wait_timeout, 30.0)
        want = set(agents) - set(results)
        while want:
            msg = wd.recv(result_sub, wake_result, deadline, codec.MAX_RESULT)
            if msg is None:
                raise LockstepTimeout(sender=", ".join(f"agent {a}" for a in sorted(want)),
                                      receiver="coordinator", tick=k, waited=max(self.wait_timeout, 30.0),
                                      what="record of a crashing agent")
            self._offer_result(msg)
            want -= set(results)
        for a in agents:
            with self._cond:
                self._dead.add(a)
            info = self.on_crash(a, k) if self.on_crash is not None else None
            self.crashed[a] = {"agent": a, "tick": k, "time": k * self.tick_s, **(info or {})}

    def _offer_result(self, msg) -> None:
        if type(msg) is not codec.Result:
            self.codec.reject("unexpected")
        elif msg.sender >= self.n:
            self.codec.reject("sender")
        elif msg.sender in self._results:
            self.codec.reject("replay")
        else:
            self._results[msg.sender] = msg

    def _drain_results(self, sub) -> None:
        """Read what waits on ``agent/*/result`` during the ticks (a crashing agent's record
        is kept; foreign traffic is counted), so that nothing piles up there."""
        while (sample := sub.try_recv()) is not None:
            try:
                self._offer_result(self.codec.decode(sample.payload.to_bytes(), codec.MAX_RESULT))
            except codec.Rejected as exc:
                self.codec.reject(exc.kind)

    def _collect_partial(self, sub, wait: float = 2.0, exclude=frozenset()) -> None:
        """After an abort: the records the surviving agents hand over (bounded wait)."""
        deadline = time.monotonic() + wait
        want = set(range(self.n)) - self._dead - set(exclude)
        while not want <= set(self._results) and time.monotonic() < deadline:
            sample = sub.try_recv()
            if sample is None:
                time.sleep(0.01)
                continue
            try:
                self._offer_result(self.codec.decode(sample.payload.to_bytes(), codec.MAX_RESULT))
            except codec.Rejected as exc:
                self.codec.reject(exc.kind)
        self.partial = dict(self._results)

    def _neighbour_ticks(self, c: dict, ack_sub, grant_pub, wd, t_ticks: float) -> None:
        """Neighbour sync: ``Grant(0)`` starts the run; from then on the agents start each
        tick on their neighbours' messages, and this follows their progress acknowledgements
        (every ``PROGRESS_EVERY`` ticks and at the last tick) until every agent is done."""
        from zenform.runtime.agent_process import progress_due
        n, run_id, cod, reject = self.n, self.run_id, self.codec, self.codec.reject
        self.tick = 0
        payload = cod.encode(codec.Grant(run_id, 0, ()))
        grant_pub.put(payload)
        c["grants_sent"] += 1
        c["grant_bytes"] += len(payload)
        last = [-1] * n
        sent = [0] * n
        done = 0
        window = max(self.wait_timeout, 30.0)
        deadline = time.monotonic() + max(window, self.startup_timeout)
        next_progress = t_ticks + self.progress_interval
        t0 = time.perf_counter()
        while done < n:
            msg = wd.recv(ack_sub, self.keys.ack(0), deadline)
            if msg is None:
                missing = ", ".join(f"agent {a}" for a in range(n) if last[a] < self.n_ticks - 1)
                raise LockstepTimeout(sender=missing, receiver="coordinator", tick=min(last) + 1,
                                      waited=window, what="progress acknowledgement")
            t = type(msg)
            if t is codec.Ack and msg.sender < n:
                a, k = msg.sender, msg.tick
                if k <= last[a] or k >= self.n_ticks or not progress_due(k, self.n_ticks):
                    reject("replay" if k <= last[a] else "tick")
                    continue
                if k == self.n_ticks - 1:
                    done += 1
                for s_ in range(sent[a] + 1, msg.seq + 1):   # the broadcasts since its last ack
                    c["state_bytes"] += codec.state_size(run_id, a, k, s_)
                c["state_messages"] += msg.seq - sent[a]
                sent[a], last[a] = msg.seq, k
                c["acks_received"] += 1
                deadline = time.monotonic() + window
                self.tick = min(last) + 1
            elif t is codec.Fault and msg.sender < n:
                raise AgentFailed(msg.sender, msg.tick, msg.reason)
            else:
                reject("sender" if t is codec.Ack else "unexpected")
            if self.progress is not None and time.monotonic() >= next_progress:
                now = time.monotonic()
                next_progress = now + self.progress_interval
                self.progress(self._progress(self.tick, now - t_ticks, c))
        c["wait_s"] += time.perf_counter() - t0
        self.tick = self.n_ticks

    def _progress(self, ticks_done: int, elapsed: float, c: dict) -> dict:
        return {"tick": ticks_done, "n_ticks": self.n_ticks, "sim_time": ticks_done * self.tick_s,
                "ticks_per_s": ticks_done / elapsed if elapsed > 0 else 0.0,
                "state_messages": c["state_messages"], "state_bytes": c["state_bytes"],
                "sync_messages": c["grants_sent"] + ticks_done * self.n}


def run_coordinator(scenario, *, run_id: str, connect=None, listen=None, **options) -> CoordinatorReport:
    # ``options`` include ``secret`` (the run's key; None: the insecure run-id key)
    """The coordinator as a process of its own (``zenform coordinator``).

    With ``connect``: a client of that router. With ``listen`` (and no ``connect``): it is
    the router itself, and agents connect to it. ``options`` go to ``Coordinator``.
    """
    if connect:
        opener = lambda: transport.open_client(connect)  # noqa: E731
    elif listen:
        opener = lambda: transport.open_router(listen)  # noqa: E731
    else:
        raise ValueError("the coordinator needs a router to connect to or an endpoint to listen on")
    with opener() as session:
        return Coordinator(session, scenario, run_id=run_id, **options).run()


def run_router(listen, *, stop: threading.Event | None = None) -> None:
    """A bare Zenoh router (``zenform router``) until ``stop`` is set or Ctrl-C."""
    stop = stop or threading.Event()
    with transport.open_router(listen):
        try:
            while not stop.wait(0.2):
                pass
        except KeyboardInterrupt:
            pass
