"""Who one agent node sees: the coordinator's and the agents' liveliness tokens (``Roster``).

At start-up the node waits until it has seen the tokens of every listener, so nothing it
sends goes unheard. Tokens are only hints. The coordinator's loss counts only after its
first valid ``Grant``, and a token that goes before the first tick is forgotten. A
neighbour's loss mid-run fails the node's wait at once (``NeighbourLost``), unless a crash
fault is scheduled for that neighbour. docs/wire-format.md, "Reliability and security".
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

from zenform.runtime.errors import CoordinatorLost, LockstepTimeout, NeighbourLost
from zenform.runtime.transport.bus import Planes, Presence, Watchdog
from zenform.runtime.wire import protocol
from zenform.runtime.wire.keys import Keys


class Roster:
    """Follower ``me``'s view of the tokens (``keys``: the run's ``Keys``).

    ``nbrs``: the neighbours it receives from (their loss mid-run fails the run);
    ``crash``: follower -> scheduled crash tick (their loss is not a failure); ``tick()``: the
    node's current tick (-1 before the first; read on the watchdog thread); ``client``:
    whether the node reaches the coordinator through a router (then a lost coordinator may
    be an unreachable router); ``clock``: watch the agents' clock-plane tokens too
    (neighbour sync).
    """

    def __init__(self, keys: Keys, me: str, nbrs: Iterable[int], crash: dict[int, int], *,
                 n_ticks: int, tick: Callable[[], int], client: bool, clock: bool):
        self.keys, self.me, self.nbrs, self.crash = keys, me, frozenset(nbrs), crash
        self.n_ticks, self.tick, self.client, self.clock = int(n_ticks), tick, client, clock
        self.coordinator_seen = self.coordinator_gone = False
        self.coordinator_present = False     # its token, as the presence events last said
        self.seen: set[int] = set()          # agents whose alive token was seen (control plane)
        self.seen_clock: set[int] = set()    # ... and on the clock plane
        self.live: Presence | None = None
        self.nbr_live: Presence | None = None
        self.clock_live: Presence | None = None

    def watch(self, planes: Planes, wd: Watchdog) -> None:
        """Declare the presence channels on ``planes`` and have ``wd`` watch them."""
        keys = self.keys
        self.bus, self.wd = planes, wd
        self.live = live = planes.clock.presence(keys.alive_coordinator)
        wd.watch(live, self.on_coordinator)
        self.nbr_live = nbr_live = planes.control.presence(keys.all_alive_control)
        wd.watch(nbr_live, self.on_agent)
        if self.clock:              # the listeners' tick-note subscribers, on the clock plane
            self.clock_live = clock_live = planes.clock.presence(keys.all_alive_agents)
            wd.watch(clock_live, self.on_agent_clock)

    def channels(self) -> tuple:
        """The declared presence channels (None where not declared), to undeclare."""
        return self.live, self.nbr_live, self.clock_live

    def on_coordinator(self, key: str, alive: bool) -> None:
        """The coordinator's token is a hint (anyone may declare one): its loss counts only
        once a valid ``Grant`` came (``coordinator_seen``, set by ``trust_coordinator``)."""
        self.coordinator_present = alive
        if not alive and self.coordinator_seen:
            self.coordinator_gone = True
            lost = "" if self.bus.connected() or not self.client else " (the router is unreachable)"
            self.wd.fail(CoordinatorLost(f"{self.me}: the coordinator's liveliness token disappeared{lost}"))

    def _agent(self, key: str) -> int | None:
        """The agent a token key names; None for a key that names none."""
        try:
            return self.keys.agent_of(key)
        except ValueError:
            return None

    def on_agent(self, key: str, alive: bool) -> None:
        """A neighbour's token gone mid-run: stop waiting for its state (the wait would last
        wait_timeout and miss the coordinator's partial-record window). Scheduled crashes
        are the fault schedule's business, not a failure."""
        j = self._agent(key)
        if j is None:
            return
        k = self.tick()
        if alive:
            self.seen.add(j)
        elif k < 0:
            self.seen.discard(j)        # (a forged token gone before the start: not seen)
        elif j in self.nbrs and j in self.seen and j not in self.crash and 0 <= k < self.n_ticks:
            self.wd.fail(NeighbourLost(f"{self.me}: neighbour agent {j} disappeared at tick {k}"))

    def on_agent_clock(self, key: str, alive: bool) -> None:
        """An agent's clock-plane token (neighbour sync: its tick-note subscribers)."""
        j = self._agent(key)
        if j is None:
            return
        if alive:
            self.seen_clock.add(j)
        elif self.tick() < 0:
            self.seen_clock.discard(j)

    def await_listeners(self, want: Iterable[int], timeout: float) -> None:
        """Block until the tokens of every listener in ``want`` are seen (on the clock plane
        too when ``clock``); ``LockstepTimeout`` after ``timeout`` s."""
        want = set(want)
        deadline = time.monotonic() + timeout
        seen_clock = self.seen_clock if self.clock else want
        while not (want <= self.seen and want <= seen_clock):
            self.wd.check()
            if time.monotonic() >= deadline:
                missing = ", ".join(f"agent {j}" for j in sorted(want - (self.seen & seen_clock)))
                raise LockstepTimeout(sender=missing, receiver=self.me, tick=0, waited=timeout,
                                      what="start-up: the liveliness token of listener(s)")
            time.sleep(0.005)

    def trust_coordinator(self) -> None:
        """The first valid grant: from now on the coordinator's token counts. A token already
        gone (a coordinator that granted and died) is a loss now; its presence event may lag
        the grant a moment (the watchdog polls), so absent means absent for ROUTER_LOSS_GRACE."""
        grace = time.monotonic() + protocol.ROUTER_LOSS_GRACE
        while not self.coordinator_present and time.monotonic() < grace:
            time.sleep(0.005)
        self.coordinator_seen = True
        if not self.coordinator_present:
            self.coordinator_gone = True
            raise CoordinatorLost(f"{self.me}: the coordinator's liveliness token went before its first grant was read")
