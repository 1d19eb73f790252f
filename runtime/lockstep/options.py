"""The options every participant of a lock-step run is built with, as frozen values.

What travels together is one value, validated once where it is built: the launcher, the host
launcher, the multi-host coordinator and the in-process runner build these and hand them down
unchanged (docs/architecture.md, "Options").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from zenform.runtime.lockstep import pacing
from zenform.runtime.wire import protocol


@dataclass(frozen=True)
class Timeouts:
    """How long a participant waits: for every agent before tick 0 (``startup``, s) and for
    any one message once the run has started (``wait``, s)."""

    startup: float = protocol.STARTUP_TIMEOUT
    wait: float = protocol.WAIT_TIMEOUT


@dataclass(frozen=True)
class Pacing:
    """Real-time pacing (``--pace R``, docs/pacing.md): ``rate`` simulated seconds per
    wall-clock second (None: as fast as it goes); ``tolerance`` seconds past a tick's deadline
    still count as on time (None when built: ``pacing.TOLERANCE_S``). ``PaceError`` on a bad
    value."""

    rate: float | None = None
    tolerance: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "rate", pacing.check_rate(self.rate))
        object.__setattr__(self, "tolerance", pacing.check_tolerance(self.tolerance))


@dataclass(frozen=True)
class Progress:
    """Who hears how a run goes: ``report(d)`` about every ``interval`` s once ticking (tick,
    n_ticks, sim_time, ticks_per_s, state_messages, state_bytes, sync_messages), ``status(text)``
    at each start-up phase ("compiling the kernel (once)", "waiting for agents k/N", "tick 0")."""

    report: Callable[[dict], None] | None = None
    interval: float = 0.5
    status: Callable[[str], None] | None = None

    def say(self, text: str) -> None:
        """``status(text)`` when there is a listener."""
        if self.status is not None:
            self.status(text)


@dataclass(frozen=True)
class ClockOptions:
    """The clock every participant of one run must agree on: ``sync`` (``protocol.COORDINATOR``,
    a grant every tick, or ``protocol.NEIGHBOURS``), the timeouts and the pacing."""

    sync: str = protocol.COORDINATOR
    timeouts: Timeouts = field(default_factory=Timeouts)
    pacing: Pacing = field(default_factory=Pacing)

    def __post_init__(self) -> None:
        protocol.check_sync(None, self.sync)


@dataclass(frozen=True)
class CoordinatorHooks:
    """What the process that hosts the coordinator does at its points of the run:
    ``after_ticks()`` once the last tick is acknowledged, ``before_stop()`` just before the
    final grant (its dict goes into the report, e.g. the router's kernel byte counts),
    ``on_crash(agent, tick)`` when a crash fault's tick comes (returns what it did)."""

    after_ticks: Callable[[], None] | None = None
    before_stop: Callable[[], dict | None] | None = None
    on_crash: Callable[[int, int], dict | None] | None = None


@dataclass(frozen=True)
class NodeOptions:
    """How one agent node runs: the run's ``sync`` and ``timeouts`` (as in ``ClockOptions``;
    a paced run's pace comes in ``Grant(0)``) and ``client``: whether the node reaches the
    coordinator through a router (then a lost coordinator may be an unreachable router)."""

    sync: str = protocol.COORDINATOR
    timeouts: Timeouts = field(default_factory=Timeouts)
    client: bool = True

    def __post_init__(self) -> None:
        protocol.check_sync(None, self.sync)
