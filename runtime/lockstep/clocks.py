"""The coordinator's two clocks (``protocol.COORDINATOR`` and ``protocol.NEIGHBOURS``).

``GrantClock``: one round trip per tick: ``Grant(k, B)`` to all agents, then one ``Ack`` from
every agent (B' = those that broadcast), crashes handled between ticks; ``Grant(n_ticks, B')``
lets the receivers drain the last broadcasts. ``NeighbourClock``: ``Grant(0)`` starts the run,
after which the agents clock each other; it follows their progress acknowledgements (every
``protocol.PROGRESS_EVERY`` ticks and at the last tick) and crash notices until every agent
is done (the crash rule: ``protocol``'s docstring).

Paced (``co.pace``, a ``pacing.Pace``): the grant clock grants no tick k before its start
``t0 + k * tick / R`` and notes when each tick's last Ack came in, and from whom
(``co.late``, a ``pacing.LateTicks``); under neighbour sync ``Grant(0)`` carries the pace to
the agents, which wait and measure themselves (``node.AgentNode``).

Both work on a ``coordinator.Coordinator`` (its subscriptions, watchdog, counters ``c``).
"""

from __future__ import annotations

import time

from zenform.runtime.wire import codec, protocol
from zenform.runtime.lockstep import pacing
from zenform.runtime.errors import AgentFailed, LockstepTimeout


class _Clock:
    def __init__(self, co):
        self.co = co
        self.next_progress = 0.0

    def grant(self, k: int, broadcasters, pace=None) -> None:
        co, c = self.co, self.co.c
        co.tick = k
        payload = co.codec.encode(codec.Grant(co.run_id, k, tuple(broadcasters), pace))
        co.grant_pub.put(payload)
        c["grants_sent"] += 1
        c["grant_bytes"] += len(payload)

    def report(self, ticks_done: int, t_ticks: float) -> None:
        """A progress report, at most every ``progress_interval`` s."""
        co = self.co
        if co.progress is not None and (now := time.monotonic()) >= self.next_progress:
            self.next_progress = now + co.progress_interval
            co.progress(co.progress_report(ticks_done, now - t_ticks))


class GrantClock(_Clock):
    """Every tick starts on the coordinator's grant; ``finish`` sends ``Grant(n_ticks, B')``
    (after the launcher's kernel sample, so the Results it releases are not in it)."""

    final: list[int] = []

    def finish(self) -> None:
        self.grant(self.co.n_ticks, self.final)

    def run(self, t_ticks: float) -> None:
        co = self.co
        self.next_progress = t_ticks + co.progress_interval
        broadcasters: list[int] = []
        pace = co.pace
        for k in range(co.n_ticks):
            if pace is not None:
                pacing.wait_until(pace.start(k))
            self.grant(k, broadcasters)
            crashing = [a for a, kc in co.crash_at.items() if kc == k]
            broadcasters = self.collect(k, crashing)
            if pace is not None:
                co.late.note(k, time.monotonic_ns(), self.last_acker)
            if crashing:
                co.crash(crashing, k)
            if protocol.every(k, protocol.RESULT_DRAIN_EVERY):
                co.drain_results()
            if protocol.every(k, protocol.PROGRESS_CHECK_EVERY):
                self.report(k + 1, t_ticks)
        self.final = broadcasters

    def collect(self, k: int, crashing) -> list[int]:
        """Every live agent's acknowledgement of tick k; returns the broadcasters, sorted."""
        co, c, n = self.co, self.co.c, self.co.n
        seen = bytearray(1 if (a in co.dead or a in crashing) else 0 for a in range(n))
        got = sum(seen)
        wait = co.wait_timeout if k else max(co.wait_timeout, co.startup_timeout)
        deadline = time.monotonic() + wait
        broadcasters = []
        self.last_acker = -1
        t0 = time.perf_counter()
        while got < n:
            msg = co.wd.recv(co.ack_sub, co.wake_ack, deadline)
            match msg:
                case None:
                    missing = ", ".join(f"agent {a}" for a in range(n) if not seen[a])
                    raise LockstepTimeout(sender=missing, receiver="coordinator", tick=k,
                                          waited=wait, what="acknowledgement")
                case codec.Ack():
                    kind = protocol.admit_ack(msg, k, n, seen)
                    if kind is not None:
                        co.codec.reject(kind)
                        continue
                    seen[msg.sender] = 1
                    got += 1
                    self.last_acker = msg.sender
                    if msg.broadcast:
                        broadcasters.append(msg.sender)
                        co.count_states(msg.sender, k, msg.seq - 1, msg.seq)
                case codec.Fault() if msg.sender < n and msg.tick <= k:
                    raise AgentFailed(msg.sender, msg.tick, msg.reason)
                case codec.Fault():
                    co.codec.reject("tick")
                case _:
                    co.codec.reject("unexpected")
        c["wait_s"] += time.perf_counter() - t0
        c["acks_received"] += n - len(co.dead) - len(crashing)
        return sorted(broadcasters)


class NeighbourClock(_Clock):
    """After ``Grant(0)`` the agents start each tick on their neighbours' messages.

    A follower scheduled to crash before tick ``k_c`` sends its crash notice (an Ack of tick
    ``k_c``) instead of further progress; it counts as done, and it is killed
    (``Coordinator.crash``, its record collected) once every agent that outlives ``k_c``
    has acknowledged a tick >= ``k_c``, so none can still be waiting for its last message.
    """

    def run(self, t_ticks: float) -> None:
        co, n = self.co, self.co.n
        self.next_progress = t_ticks + co.progress_interval
        pace = co.pace
        self.grant(0, (), None if pace is None else (pace.t0_ns, pace.period_ns, pace.tolerance_ns))
        self.last = [-1] * n
        self.sent = [0] * n
        self.done = 0
        self.doomed: dict[int, int] = {}     # crash notice in, not yet killed: agent -> k_c
        window = protocol.end_timeout(co.wait_timeout)
        deadline = time.monotonic() + max(window, co.startup_timeout)
        t0 = time.perf_counter()
        while self.done < n or self.doomed:
            msg = co.wd.recv(co.ack_sub, co.wake_ack, deadline)
            match msg:
                case None:
                    missing = ", ".join(f"agent {a}" for a in range(n) if self.last[a] < co.n_ticks - 1)
                    raise LockstepTimeout(sender=missing, receiver="coordinator", tick=min(self.last) + 1,
                                          waited=window, what="progress acknowledgement")
                case codec.Ack() if msg.sender < n:
                    if self.progressed(msg):
                        deadline = time.monotonic() + window
                        self.settle()
                case codec.Fault() if msg.sender < n:
                    raise AgentFailed(msg.sender, msg.tick, msg.reason)
                case codec.Ack():
                    co.codec.reject("sender")
                case _:
                    co.codec.reject("unexpected")
            self.report(co.tick, t_ticks)
        co.c["wait_s"] += time.perf_counter() - t0
        co.tick = co.n_ticks

    def finish(self) -> None:
        """``Grant(n_ticks)`` releases the agents' Results (after the launcher's kernel
        sample); counted apart (``collects_sent``), not a tick's grant."""
        co = self.co
        co.grant_pub.put(co.codec.encode(codec.Grant(co.run_id, co.n_ticks, ())))
        co.c["collects_sent"] = co.c.get("collects_sent", 0) + 1

    def progressed(self, msg) -> bool:
        """Take agent ``msg.sender``'s progress acknowledgement or crash notice (False:
        rejected)."""
        co, a, k = self.co, msg.sender, msg.tick
        k_c = co.crash_at.get(a)
        kind = protocol.admit_progress(msg, self.last[a], co.n_ticks, k_c)
        if kind is not None:
            co.codec.reject(kind)
            return False
        crashing = k == k_c
        if crashing or k == co.n_ticks - 1:
            self.done += 1
        co.count_states(a, k, self.sent[a], msg.seq)       # the broadcasts since its last ack
        self.sent[a], self.last[a] = msg.seq, (co.n_ticks - 1 if crashing else k)
        if crashing:
            self.doomed[a] = k
        co.c["acks_received"] += 1
        co.tick = min(self.last) + 1
        return True

    def settle(self) -> None:
        """Kill every doomed agent no survivor of its crash tick can still be waiting for."""
        co = self.co
        for a, k_c in sorted(self.doomed.items()):
            if all(self.last[b] >= k_c or co.crash_at.get(b, k_c + 1) <= k_c for b in range(co.n) if b != a):
                del self.doomed[a]
                co.crash([a], k_c)
