"""What a running sweep reports: points done, running and failed, throughput and an ETA."""

from __future__ import annotations

import time
from dataclasses import dataclass, field


@dataclass(frozen=True)
class SweepProgress:
    """A snapshot of a sweep. ``done`` counts every point of the grid in the table (``before``
    of them from an earlier run of the same sweep), ``failed`` the done ones with status
    failed; ``running`` the points a worker holds now; ``dashboard`` the Dask dashboard's
    address when there is one."""

    total: int
    done: int = 0
    before: int = 0
    failed: int = 0
    running: int = 0
    elapsed_s: float = 0.0
    dashboard: str = ""

    @property
    def points_per_min(self) -> float:
        """Points finished by this run per minute of its wall time."""
        ran = self.done - self.before
        return 60.0 * ran / self.elapsed_s if self.elapsed_s > 0 and ran > 0 else 0.0

    @property
    def eta_s(self) -> float | None:
        """Seconds to the last point at this run's rate (None before the first point)."""
        rate = self.points_per_min
        return 60.0 * (self.total - self.done) / rate if rate > 0 else None

    def text(self) -> str:
        """``12/40 done (4 before), 2 running, 1 failed, 31.5 points/min, ETA 0:53``."""
        eta = "-" if self.eta_s is None else clock_text(self.eta_s)
        before = f" ({self.before} before)" if self.before else ""
        line = (f"{self.done}/{self.total} done{before}, {self.running} running, {self.failed} failed, "
                f"{self.points_per_min:.1f} points/min, ETA {eta}")
        return line + (f", dashboard {self.dashboard}" if self.dashboard else "")


def clock_text(seconds: float) -> str:
    """``1:02:03`` or ``2:03``."""
    s = int(round(seconds))
    h, m, s = s // 3600, s // 60 % 60, s % 60
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


@dataclass
class Tally:
    """The counts behind ``SweepProgress`` while a sweep runs."""

    total: int
    before: int
    failed: int
    dashboard: str = ""
    done: int = 0
    started: float = field(default_factory=time.monotonic)

    def __post_init__(self) -> None:
        self.done = self.before

    def add(self, row: dict) -> None:
        self.done += 1
        self.failed += row["status"] == "failed"

    def snapshot(self, running: int) -> SweepProgress:
        return SweepProgress(self.total, self.done, self.before, self.failed, running,
                             time.monotonic() - self.started, self.dashboard)
