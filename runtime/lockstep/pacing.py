"""Real-time pacing (``--pace R``): each tick's wall-clock deadline, the wait, the late ticks.

Tick k may start no earlier than ``t0 + k * tick / R`` and should end by
``t0 + (k + 1) * tick / R``. A tick that ends later than that plus the tolerance is late.
``LateTicks`` counts the late ticks, how late each was and which agent finished it last.
Pacing only ever waits, so a paced run equals the unpaced one bit for bit. ``t0`` is a
wall-clock instant, and each process turns it into its own monotonic clock once
(``Pace.local``). docs/pacing.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from zenform.runtime.results.show import describe_pacing

#: a tick that ends within this of its deadline is on time: the sleep's and the scheduler's
#: wake-up jitter on a shared machine (Linux wakes a sleeper some 0.05-1 ms late under load)
TOLERANCE_S = 0.001
#: t0 is this far after the coordinator's clock at the start: Grant(0) travels within it
LEAD_S = 0.05
#: the pacing block lists this many of the latest ticks
WORST_LISTED = 10
#: each agent reports at most this many of its late ticks (the counts stay exact)
MAX_LATE_LISTED = 4096


class PaceError(ValueError):
    """A pace that is not a positive finite rate, or a bad tolerance."""


def check_rate(rate) -> float | None:
    """``rate`` as a float (None: unpaced); ``PaceError`` unless 0 < rate < inf."""
    if rate is None:
        return None
    r = float(rate)
    if not math.isfinite(r) or r <= 0.0:
        raise PaceError(f"--pace {rate!r}: the pace is simulated seconds per wall-clock second, "
                        "a finite number > 0 (1 = real time)")
    return r


def check_tolerance(tol) -> float:
    t = float(TOLERANCE_S if tol is None else tol)
    if not math.isfinite(t) or t < 0.0:
        raise PaceError(f"pace tolerance {tol!r} s must be a finite number >= 0")
    return t


def period_ns(tick_s: float, rate: float) -> int:
    """The wall-clock length of one tick at pace ``rate``, in integer ns."""
    return max(1, round(float(tick_s) / float(rate) * 1e9))


@dataclass(frozen=True)
class Pace:
    """The run's pacing: ``t0_ns`` (wall clock, ns since the epoch), ``period_ns`` per tick,
    ``tolerance_ns``; ``origin_ns``: t0 on this process's monotonic clock (``local``)."""

    t0_ns: int
    period_ns: int
    tolerance_ns: int = round(TOLERANCE_S * 1e9)
    origin_ns: int | None = None

    def local(self, wall_ns: int | None = None, mono_ns: int | None = None) -> Pace:
        """This pace with ``origin_ns``: t0 on the local monotonic clock (read once, now)."""
        wall = time.time_ns() if wall_ns is None else wall_ns
        mono = time.monotonic_ns() if mono_ns is None else mono_ns
        return Pace(self.t0_ns, self.period_ns, self.tolerance_ns, mono + (self.t0_ns - wall))

    def _origin(self) -> int:
        """``origin_ns`` (ValueError before ``local``: no origin yet)."""
        if self.origin_ns is None:
            raise ValueError("a Pace has no origin on this process's clock before local()")
        return self.origin_ns

    def start(self, k: int) -> int:
        """Tick k's earliest start, monotonic ns."""
        return self._origin() + k * self.period_ns

    def deadline(self, k: int) -> int:
        """Tick k's deadline (the start of tick k+1), monotonic ns."""
        return self._origin() + (k + 1) * self.period_ns

    def lateness(self, k: int, end_ns: int) -> int:
        """How far past its deadline tick k ended (ns; <= 0: on time, tolerance aside)."""
        return end_ns - self.deadline(k)


def new_pace(tick_s: float, rate: float, tolerance: float | None = None, *,
             lead_s: float = LEAD_S) -> Pace:
    """The coordinator's pace for a run starting now (t0 = wall clock now + ``lead_s``)."""
    tol, r = check_tolerance(tolerance), check_rate(rate)
    if r is None:
        raise PaceError("a pace needs a rate")
    p = Pace(time.time_ns() + round(lead_s * 1e9), period_ns(tick_s, r), round(tol * 1e9))
    return p.local()


def wait_until(t_ns: int, clock=time.monotonic_ns, sleep=time.sleep) -> float:
    """Sleep until ``clock() >= t_ns`` (monotonic ns); the seconds waited."""
    t = clock()
    waited = 0.0
    while t < t_ns:
        dt = (t_ns - t) / 1e9
        sleep(dt)
        waited += dt
        t = clock()
    return waited


class LateTicks:
    """The late ticks one process saw: ``note(k, end_ns, who)`` after each tick's end."""

    def __init__(self, pace: Pace):
        self.pace = pace
        self.count = 0
        self.max_ns = 0
        self.sum_ns = 0
        self.listed: list[list[int]] = []       # [k, late_ns, who], the first MAX_LATE_LISTED

    def note(self, k: int, end_ns: int, who: int) -> int:
        """Tick k ended at ``end_ns`` (monotonic), last finished by ``who``; its lateness."""
        late = self.pace.lateness(k, end_ns)
        if late > self.pace.tolerance_ns:
            self.count += 1
            self.sum_ns += late
            self.max_ns = max(self.max_ns, late)
            if len(self.listed) < MAX_LATE_LISTED:
                self.listed.append([int(k), int(late), int(who)])
        return late

    def counters(self) -> dict:
        """What travels in an agent's Result counters (``pace_late``)."""
        return {"count": self.count, "max_ns": self.max_ns, "sum_ns": self.sum_ns, "listed": self.listed}


def summarise(pace_info: dict, reports: list[dict], n_ticks: int) -> dict:
    """The run's ``pacing`` block from the ``LateTicks.counters()`` of every process that
    measured (the coordinator under the grant clock; each agent under neighbour sync).

    A tick is late if any process saw it late; its lateness is the largest seen, and the
    agent with that lateness finished it last. ``critical_agent``: the last agent of the
    latest tick (a late tick makes the next ones late too, whoever finishes them, until the
    clock has caught up: the worst tick names the cause); ``last_by_agent``: how many late
    ticks each agent finished last; ``worst``: the ``WORST_LISTED`` latest ticks as
    ``[tick, late_s, agent]``. ``truncated``: some process listed only its first
    ``MAX_LATE_LISTED`` late ticks (then the counts are lower bounds).
    """
    worst: dict[int, tuple[int, int]] = {}      # tick -> (late_ns, who)
    truncated = False
    for rep in reports:
        truncated |= rep["count"] > len(rep["listed"])
        for k, late, who in rep["listed"]:
            if k not in worst or late > worst[k][0]:
                worst[k] = (late, who)
    last_by: dict[int, int] = {}
    for _late, who in worst.values():
        last_by[who] = last_by.get(who, 0) + 1
    max_ns = max((r["max_ns"] for r in reports), default=0)
    lates = [late for late, _ in worst.values()]
    ranked = sorted(worst, key=lambda k: (-worst[k][0], k))
    wk = ranked[0] if ranked else None
    return {
        **pace_info,
        "ticks": int(n_ticks),
        "late_ticks": len(worst),
        "late_fraction": len(worst) / n_ticks if n_ticks else 0.0,
        "max_late_s": max_ns / 1e9,
        "mean_late_s": (sum(lates) / len(lates) / 1e9) if lates else 0.0,
        "worst_tick": wk,
        "critical_agent": worst[wk][1] if wk is not None else None,
        "last_by_agent": {str(a): last_by[a] for a in sorted(last_by)},
        "worst": [[k, worst[k][0] / 1e9, worst[k][1]] for k in ranked[:WORST_LISTED]],
        "truncated": truncated,
    }


def describe(p: dict) -> str:
    """One line for the CLI summary and ``zenform show`` (``results.show.describe_pacing``)."""
    return describe_pacing(p)
