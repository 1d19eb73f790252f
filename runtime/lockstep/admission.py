"""The coordinator's start-up wait and membership: who is admitted, and when a loss counts.

An agent is admitted by its sealed ``Hello``. Its liveliness tokens are only hints, since
anyone on the router may declare one. The start-up wait lasts until every agent is admitted,
or raises ``StartupTimeout`` naming the missing agents. Once the run is going, the loss of an
admitted agent's ``alive`` token fails the run (``AgentLost``), unless a crash fault is
scheduled for it. The Hello key is read in batches (``HELLO_BATCH``), so a flood cannot
stall the wait. docs/runtime.md, "Admission, aborts and partial records".
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from zenform.runtime.errors import AgentLost, StartupTimeout
from zenform.runtime.transport.bus import Presence, Subscriber, Transport, Watchdog, read_batch
from zenform.runtime.wire import codec, protocol
from zenform.runtime.wire.keys import Keys

#: start-up: the most Hellos (or foreign payloads on their key) read between deadline checks
HELLO_BATCH = 1024
#: the most payloads a drain of a coordinator's subscriber reads at once: a subscriber
#: channel's capacity (``transport.CHANNEL_CAPACITY``), so all that waited when it began
DRAIN_BATCH = 1 << 16


class Membership:
    """Who is in the run of ``keys`` (``n`` agents) on ``bus``: the agents ``admitted`` by a
    valid Hello (opened by ``cod``), those whose ``alive`` (``present``) and ``ready`` tokens
    are up, those crashed on schedule (``dead``), and whether the run is going (``running``:
    from the end of the start-up wait until ``stop``). ``tick()`` names the run's tick in an
    ``AgentLost``. Token events arrive on the watchdog thread; ``cond`` guards the sets."""

    def __init__(self, bus: Transport, keys: Keys, cod: codec.Codec, n: int, *,
                 tick: Callable[[], int | None]):
        self.bus, self.keys, self.codec, self.n, self.tick = bus, keys, cod, int(n), tick
        self.admitted: set[int] = set()
        self.present: set[int] = set()
        self.ready: set[int] = set()
        self.dead: set[int] = set()
        self.running = False
        self.cond = threading.Condition()
        self.wd: Watchdog | None = None

    # --- tokens ---------------------------------------------------------------------------

    def watch(self, wd: Watchdog) -> tuple[Presence, Presence]:
        """Have ``wd`` watch every agent's ``alive`` and ``ready`` token (a loss mid-run fails
        it); returns the two presence channels (to undeclare)."""
        self.wd = wd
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
            failure = AgentLost(i, self.tick(), detail)
        with self.cond:
            if alive:
                members.add(i)
            else:
                members.discard(i)
                if failure is not None and self.wd is not None:
                    self.wd.fail(failure)
            self.cond.notify_all()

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
        self._on_token(key, alive, self.present, lost=True)

    def _on_ready(self, key: str, alive: bool) -> None:
        self._on_token(key, alive, self.ready, lost=False)

    # --- admission --------------------------------------------------------------------------

    def admit(self, hellos: Subscriber) -> bool:
        """Admit the agents whose valid ``Hello`` waits in ``hellos`` (foreign traffic
        counted; at most ``HELLO_BATCH`` payloads a pass, rejected ones included, so that a
        flood on the key cannot hide the start-up deadline). True if the pass was full (more
        may wait)."""
        valid, read = read_batch(hellos, self.codec, HELLO_BATCH)
        for msg in valid:
            kind = protocol.admit_hello(msg, self.n, self.admitted)
            if kind is None:
                self.admitted.add(msg.sender)
            else:
                self.codec.reject(kind)
        return read >= HELLO_BATCH

    def wait_for_agents(self, hellos: Subscriber, wd: Watchdog, timeout: float,
                        say: Callable[[str], None]) -> None:
        """Until every agent is admitted by its ``Hello`` in ``hellos`` (tokens alone never
        start the run), then ``running``; ``StartupTimeout`` after ``timeout`` s naming the
        missing agents and those only a token hinted at; ``say`` hears the count."""
        deadline = time.monotonic() + timeout
        told = -1
        while True:
            more = self.admit(hellos)
            if (joined := len(self.admitted)) >= self.n:
                break
            if joined != told:
                told = joined
                say(f"waiting for agents {joined}/{self.n}")
            wd.check()
            left = deadline - time.monotonic()
            if left <= 0:
                missing = [f"agent {i}" for i in range(self.n) if i not in self.admitted]
                hinted = sorted(set(missing) & {f"agent {i}" for i in self.present | self.ready})
                raise StartupTimeout(missing, timeout, hinted)
            if not more:            # (a full pass: read on at once, a flood must not pile up)
                with self.cond:
                    self.cond.wait(min(left, 0.05))
        with self.cond:
            self.running = True

    # --- the run --------------------------------------------------------------------------

    def stop(self) -> None:
        """The run is over: a lost token no longer fails it."""
        self.running = False

    def mark_dead(self, agent: int) -> None:
        """``agent`` crashed on schedule: the loss of its token is no failure."""
        with self.cond:
            self.dead.add(agent)

    def wake(self) -> None:
        """Wake a wait of ``wait_for_agents`` or ``linger`` (a failure was reported)."""
        with self.cond:
            self.cond.notify_all()

    def linger(self, seconds: float) -> None:
        """Until no agent's ``alive`` token is up, or ``seconds`` have passed."""
        until = time.monotonic() + seconds
        with self.cond:
            while self.present and time.monotonic() < until:
                self.cond.wait(0.05)
