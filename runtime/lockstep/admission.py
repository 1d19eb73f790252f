"""The coordinator's start-up and membership (``coordinator.Coordinator``'s base class).

Membership (``protocol`` "Membership"): an agent is admitted by its sealed ``Hello``; the
liveliness tokens (``alive/agent/<i>``, ``ready/agent/<i>``) are hints only, since anyone on
the router may declare one. The start-up wait (``_wait_for_agents``) lasts until every agent
is admitted, or raises ``StartupTimeout`` naming the missing agents and those only a token
hinted at. Once the run is going, the loss of an admitted agent's ``alive`` token fails it
(``AgentLost``), unless the agent was scheduled to crash (``dead``).

Bounded under a flood: the Hello key is read ``HELLO_BATCH`` payloads at a time, rejected
ones included (``read_batch``), with the deadline checked between passes; a full pass is
followed at once by the next (a flood must not pile up in the channel), a short one by a
wait of at most 50 ms.
"""

from __future__ import annotations

import time

from zenform.runtime.wire import protocol
from zenform.runtime.transport.bus import read_batch
from zenform.runtime.errors import AgentLost, StartupTimeout

#: start-up: the most Hellos (or foreign payloads on their key) read between deadline checks
HELLO_BATCH = 1024
#: the most payloads a drain of a coordinator's subscriber reads at once: a subscriber
#: channel's capacity (``transport.CHANNEL_CAPACITY``), so all that waited when it began
DRAIN_BATCH = 1 << 16


class Membership:
    """Start-up and membership of a ``Coordinator`` (which sets ``n``, ``keys``, ``bus``,
    ``codec``, ``wd``, ``_cond``, the member sets and ``startup_timeout``)."""

    def _watch_members(self, wd):
        """The presence watches on every agent's ``alive`` and ``ready`` token (to undeclare)."""
        live = self.bus.presence(self.keys.all_alive_agents)
        wd.watch(live, self._on_liveliness)
        ready = self.bus.presence(self.keys.all_ready_agents)
        wd.watch(ready, self._on_ready)
        return live, ready

    def _token_agent(self, key: str) -> int | None:
        """The follower a liveliness key is about; None for a key of no agent of this run."""
        try:
            i = self.keys.agent_of(key)
        except ValueError:
            return None
        return i if 0 <= i < self.n else None

    def _on_token(self, key: str, alive: bool, members: set[int], lost: bool) -> None:
        """An agent's token appeared or went: update ``members``; a vanished ``alive``
        token (``lost``) mid-run fails the run."""
        i = self._token_agent(key)
        if i is None:
            return
        failure = None
        if not alive and lost and self.running and i in self.admitted and i not in self.dead:
            detail = "its liveliness token disappeared"
            if self._router_lost():
                detail += " (this process lost the router too)"
            failure = AgentLost(i, self.tick, detail)
        with self._cond:
            if alive:
                members.add(i)
            else:
                members.discard(i)
                if failure is not None:
                    self.wd.fail(failure)
            self._cond.notify_all()

    def _router_lost(self) -> bool:
        """Whether this process lost its router too, watched for ``ROUTER_LOSS_GRACE`` (on
        the watchdog thread, never in a Zenoh callback)."""
        deadline = time.monotonic() + protocol.ROUTER_LOSS_GRACE
        while self.bus.connected():
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.02)
        return True

    def _on_liveliness(self, key: str, alive: bool) -> None:
        self._on_token(key, alive, self._present, lost=True)

    def _on_ready(self, key: str, alive: bool) -> None:
        self._on_token(key, alive, self._ready, lost=False)

    def _admit_hellos(self) -> bool:
        """Admit the agents whose valid ``Hello`` waits (foreign traffic counted; at most
        ``HELLO_BATCH`` payloads a pass, rejected ones included, so that a flood on the key
        cannot hide the start-up deadline). True if the pass was full (more may wait)."""
        valid, read = read_batch(self.hello_sub, self.codec, HELLO_BATCH)
        for msg in valid:
            kind = protocol.admit_hello(msg, self.n, self.admitted)
            if kind is None:
                self.admitted.add(msg.sender)
            else:
                self.codec.reject(kind)
        return read >= HELLO_BATCH

    def _drop_hellos(self) -> None:
        """Admission is over: later (repeated or foreign) Hellos are not read."""
        if self.hello_sub is not None:
            self.hello_sub.undeclare()
            self.hello_sub = None

    def _wait_for_agents(self) -> None:
        """Until every agent is admitted by its ``Hello`` (bounded; tokens alone never
        start the run); ``status`` hears the count."""
        deadline = time.monotonic() + self.startup_timeout
        told = -1
        while True:
            more = self._admit_hellos()
            if (joined := len(self.admitted)) >= self.n:
                break
            if self.status is not None and joined != told:
                told = joined
                self.status(f"waiting for agents {joined}/{self.n}")
            self.wd.check()
            left = deadline - time.monotonic()
            if left <= 0:
                missing = [f"agent {i}" for i in range(self.n) if i not in self.admitted]
                hinted = sorted(set(missing) & {f"agent {i}" for i in self._present | self._ready})
                raise StartupTimeout(missing, self.startup_timeout, hinted)
            if not more:            # (a full pass: read on at once, a flood must not pile up)
                with self._cond:
                    self._cond.wait(min(left, 0.05))
        with self._cond:
            self.running = True
        self._drop_hellos()
        if self.status is not None:
            self.status("tick 0")
