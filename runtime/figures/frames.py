"""Figures built before their data: the figure, its axes and their ticks, kept for a job.

A figure's axes depend on how many rows and columns of panels it has, never on the data, so
a warmed-up figure worker builds them while the engine runs. A figure function takes a frame
(``take`` hands each frame out once), sizes it, plots and saves. Without a frame it builds
its own the same way, so the PNG is the same byte for byte. A key names a frame's shape:
``("series", rows)``, ``("triggers", followers, windows)`` or ``("paths",)``.
"""

from __future__ import annotations

#: ticks made ahead on each axis (an axis with more makes the rest when drawn)
TICKS_AHEAD = 8

_frames: dict[tuple, list] = {}


def put(key: tuple, frame) -> None:
    _frames.setdefault(key, []).append(frame)


def take(key: tuple):
    """A frame built ahead for ``key`` (removed from the store), or None."""
    kept = _frames.get(key)
    return kept.pop() if kept else None


def held() -> dict[tuple, int]:
    """How many frames are kept, by key."""
    return {key: len(v) for key, v in _frames.items() if v}


def make_ticks(axes) -> None:
    """Make TICKS_AHEAD major ticks on each axis of ``axes`` now (a draw makes them otherwise)."""
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis, getattr(ax, "zaxis", None)):
            if axis is not None:
                axis.get_major_ticks(TICKS_AHEAD)
