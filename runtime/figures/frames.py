"""Figures built before their data: the figure, its axes and their ticks, kept for a job.

A third of drawing one of the paper's figures is making its eight axes and their ticks,
which depends on how many rows and columns of panels it has, never on the data. A figure
worker (``figure_worker --warm``) builds those frames while the engine runs; the figure
function then takes one (``take``) and only sizes it (``figure_style.place``), plots and
saves. Without a frame (drawing in the command's own process, or a figure nobody
foresaw) the function builds its own, the same way: the PNG is the same, byte for byte
(``tests/runtime/figures/test_figures.py``).

A key names a frame's shape: ``("series", rows)``, ``("triggers", followers, windows)``,
``("paths",)``; ``take`` hands each frame out once.
"""

from __future__ import annotations

from collections.abc import Callable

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


def steps(followers: int, duration: float, tick: float, tol: float) -> list[Callable]:
    """One call per frame the paper's figures of such a run need (Figures 2, 3-5 and 6)."""
    from zenform.runtime.figures.layout import paper_specs, raster_windows, transient_end
    from zenform.runtime.figures.paths import paths_frame
    from zenform.runtime.figures.series import series_frame
    from zenform.runtime.figures.triggers import triggers_frame

    windows = len(raster_windows(duration, tick, transient_end(duration, tick, None)))
    calls = []
    for _, spec in paper_specs(tol):
        rows = len(spec.components) + (spec.tol is not None)
        calls.append(lambda rows=rows: put(("series", rows), _ticked(series_frame(rows))))
    calls.append(lambda: put(("triggers", followers, windows), _ticked(triggers_frame(followers, windows))))
    calls.append(lambda: put(("paths",), _ticked(paths_frame())))
    return calls


def _ticked(frame):
    make_ticks(frame[-1])
    return frame
