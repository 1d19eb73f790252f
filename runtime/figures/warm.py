"""Drawing each kind of figure once on made-up data, in a figure worker before its run ends.

The first figure a process draws pays for what matplotlib does once: lazy imports, the
3-D axes' set-up, font loading, and (with ``cache.share``) measuring the strings
every figure has ("follower 0", "t (s)", the labels and titles, common tick labels). The
worker does it while the engine runs, on the core the engine leaves idle, so the run's
own figures start warm. ``steps`` are separate calls, so the worker can stop between two
when the real figures arrive. Nothing is written (the PNGs go to ``os.devnull``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from zenform.runtime.figures import frames
from zenform.runtime.figures.layout import Timing, paper_specs, raster_windows, transient_end
from zenform.runtime.figures.paths import fig_trajectories, paths_frame
from zenform.runtime.figures.series import fig_series, series_frame
from zenform.runtime.figures.triggers import fig_triggers, triggers_frame

#: samples of the made-up series (the real ones are decimated to about this many)
SAMPLES = 3001
#: the made-up run converges at this fraction of its duration
CONVERGES_AT = 0.04


def steps(followers: int = 4, duration: float = 30.0, tick: float = 1e-3, tol: float = 0.01) -> list[Callable]:
    """One call per figure of the paper's set, drawn from arrays shaped like a run's."""
    n = max(1, int(followers))
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, duration, SAMPLES)
    conv = CONVERGES_AT * duration
    timing = Timing(split=transient_end(duration, tick, conv), convergence=conv, tol=tol, criterion=f"|e| < {tol:g} m")
    decay = np.exp(-t / (conv / 5))[:, None, None]
    noise = rng.normal(size=(SAMPLES, n, 3))
    error = decay * noise + 0.2 * tol * noise
    u = 5.0 * noise
    u[0] = 2.6e6
    x0 = np.stack([np.cos(t), np.sin(t), 0.1 * t], axis=1)
    x = x0[:, None, :] + error
    n_ticks = int(round(duration / tick))
    ticks = [np.sort(rng.choice(n_ticks, size=n_ticks // 2, replace=False)) for _ in range(n)]
    order = np.arange(n)
    series = dict(zip((name for name, _ in paper_specs(tol)), (error, 0.5 * error, u)))
    nowhere = Path(os.devnull)
    calls: list[Callable] = [lambda name=name, spec=spec: fig_series(t, series[name], spec, timing, nowhere)
                             for name, spec in paper_specs(tol)]
    calls.append(lambda: fig_triggers(ticks, tick, duration, nowhere, timing.split, conv))
    calls.append(lambda: fig_trajectories(t, x, x0, order, "warm-up", nowhere, timing.split))
    return calls


def frame_steps(followers: int, duration: float, tick: float, tol: float) -> list[Callable]:
    """One call per frame the paper's figures of such a run need (Figures 2, 3-5 and 6),
    each built ahead and kept in ``frames`` for the figure to take."""
    windows = len(raster_windows(duration, tick, transient_end(duration, tick, None)))
    calls: list[Callable] = []
    for _, spec in paper_specs(tol):
        rows = len(spec.components) + (spec.tol is not None)
        calls.append(lambda rows=rows: frames.put(("series", rows), _ticked(series_frame(rows))))
    calls.append(lambda: frames.put(("triggers", followers, windows), _ticked(triggers_frame(followers, windows))))
    calls.append(lambda: frames.put(("paths",), _ticked(paths_frame())))
    return calls


def _ticked(frame):
    frames.make_ticks(frame[-1])
    return frame
