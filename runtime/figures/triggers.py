"""Figure 6: when each follower broadcast, as a raster, a rate and a distribution of intervals.

Thousands of broadcasts a few milliseconds apart merge into solid blocks at the scale of the
whole run, so the run is shown three ways: a raster (one row per follower, one tick mark per
broadcast) over two windows of RASTER_TICKS ticks, the transient's and one in the settled
part, where single broadcasts are pixels apart; the broadcast rate over the whole run
beside the periodic one; and how often each interval between broadcasts occurs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import NullLocator

from zenform.runtime.figures import frames as figure_frames
from zenform.runtime.figures.layout import broadcast_rate, nice_ceil, raster_windows
from zenform.runtime.figures.style import (
    HATCHES,
    TIME_LABEL,
    Margins,
    figure,
    follower_handles,
    follower_styles,
    grid,
    legend_below,
    legend_height,
    panel_title,
    place,
    save,
    title,
)

#: intervals of this many ticks or more share the last bar
MAX_INTERVAL_BARS = 12
#: the rate panel has about this many bins
RATE_BINS = 150
#: legend columns (each follower's entry is long: its count and mean interval)
LEGEND_NCOL = 2
#: inches: the figure's width, its top margin, the gap between the rows, the lower row's height
WIDTH, TOP, ROW_GAP, RATE_HEIGHT = 10.0, 0.75, 0.85, 2.6


def _raster(ax, times: list[np.ndarray], window: tuple[float, float], styles, what: str) -> None:
    lo, hi = window
    shown = [tt[(tt > lo) & (tt <= hi)] for tt in times]
    ax.eventplot(shown, lineoffsets=np.arange(len(times)), linelengths=0.75, linewidths=0.9,
                 colors=[s["color"] for s in styles])
    ax.set_xlim(lo, hi)
    ax.set_ylim(len(times) - 0.5, -0.5)
    step = max(1, len(times) // 8)
    ax.set_yticks(np.arange(0, len(times), step), [f"follower {i}" for i in range(0, len(times), step)], fontsize=8)
    ax.set_xlabel(TIME_LABEL)
    panel_title(ax, f"{what}: {sum(map(len, shown)):,} broadcasts in [{lo:g}, {hi:g}] s, one mark each")
    ax.tick_params(axis="x", labelsize=8)
    ax.grid(axis="x", alpha=0.3)


def _rate(ax, trigger_ticks, duration: float, tick: float, styles, convergence: float | None) -> None:
    per_bin = max(10, int(round(nice_ceil(duration / RATE_BINS) / tick)))
    width = per_bin * tick
    for k, st in zip(trigger_ticks, styles):
        edges, rate = broadcast_rate(k, int(round(duration / tick)), tick, per_bin)
        ax.stairs(rate, edges, baseline=None, lw=1.0, **st)
    ax.axhline(1 / tick, color="0.4", ls="--", lw=1.0)
    if convergence is not None:
        ax.axvline(convergence, color="k", ls=":", lw=1.1)
    ax.set_xlim(0, duration)
    ax.set_ylim(0, 1.08 / tick)
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel("broadcast rate (1/s)", fontsize=9)
    panel_title(ax, f"broadcasts per second in {width:g} s bins, whole run")
    ax.tick_params(labelsize=8)
    ax.grid(alpha=0.3)


def _intervals(ax, trigger_ticks: list[np.ndarray], tick: float, styles) -> None:
    n = len(trigger_ticks)
    width = 0.8 / max(1, n)
    top = 1
    for i, (k, st) in enumerate(zip(trigger_ticks, styles)):
        gaps = np.minimum(np.diff(np.concatenate([[-1], np.asarray(k)])), MAX_INTERVAL_BARS)
        counts = np.bincount(gaps.astype(np.int64), minlength=MAX_INTERVAL_BARS + 1)[1:]
        top = max(top, int(np.flatnonzero(counts)[-1]) + 1 if counts.any() else 1)
        ax.bar(np.arange(1, MAX_INTERVAL_BARS + 1) + (i - (n - 1) / 2) * width, counts, width=width,
               color=st["color"], hatch=HATCHES[i % len(HATCHES)], edgecolor="white", lw=0.3)
    ax.set_yscale("log")
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_xlim(0.4, top + 0.6)
    ticks = np.arange(1, top + 1)
    labels = [f"{k * tick * 1e3:g}" for k in ticks]
    if top == MAX_INTERVAL_BARS:
        labels[-1] = "≥" + labels[-1]
    ax.set_xticks(ticks, labels, fontsize=8)
    ax.set_xlabel("interval (ms)", fontsize=9)
    ax.set_ylabel("broadcasts", fontsize=9)
    panel_title(ax, "intervals between broadcasts, whole run")
    ax.tick_params(axis="y", labelsize=8)
    ax.grid(axis="y", alpha=0.3)


def _raster_height(n: int) -> float:
    return 0.3 + 0.2 * min(n, 16)


def _height(n: int, bottom: float) -> float:
    return TOP + _raster_height(n) + ROW_GAP + RATE_HEIGHT + bottom


def _margins(bottom: float) -> Margins:
    return Margins(top=TOP, bottom=bottom, left=0.95, hgap=ROW_GAP, wgap=0.7)


def triggers_frame(n: int, windows: int = 2, bottom: float = 0.75) -> tuple:
    """(figure, grid, axes) of Figure 6 for ``n`` followers: a raster per window (one or
    two), then the rate and the intervals; the default ``bottom``: two legend rows."""
    fig = figure(WIDTH, _height(n, bottom))
    gs = grid(fig, 2, 6, _margins(bottom), height_ratios=[_raster_height(n), RATE_HEIGHT])
    spans = [slice(0, 6)] if windows == 1 else [slice(0, 3), slice(3, 6)]
    axes = [fig.add_subplot(gs[0, span]) for span in spans]
    return fig, gs, axes + [fig.add_subplot(gs[1, 0:4]), fig.add_subplot(gs[1, 4:6])]


def fig_triggers(trigger_ticks: list[np.ndarray], tick: float, duration: float, path: Path,
                 settle: float, convergence: float | None = None) -> Path:
    """Figure 6 from each follower's trigger ticks (its broadcasts at (k + 1) * tick)."""
    n = len(trigger_ticks)
    styles = follower_styles(n)
    times = [(np.asarray(k) + 1) * tick for k in trigger_ticks]
    counts = [len(k) for k in trigger_ticks]
    means = [1e3 * (k[-1] + 1) * tick / len(k) if len(k) else float("nan") for k in trigger_ticks]
    labels = [f"follower {i}: {c:,}, mean interval {m:.2f} ms" for i, (c, m) in enumerate(zip(counts, means))]
    markers = [Line2D([], [], color="0.4", ls="--", label="periodic, every tick")]
    if convergence is not None:
        markers.append(Line2D([], [], color="k", ls=":", lw=1.1, label=f"convergence, t = {convergence:.3f} s"))
    groups = [follower_handles(n, labels), markers]
    bottom = 0.55 + legend_height(groups, LEGEND_NCOL)
    windows = raster_windows(duration, tick, settle)
    frame = figure_frames.take(("triggers", n, len(windows)))
    if frame is None:
        frame = triggers_frame(n, len(windows), bottom)
    else:
        place(frame[0], frame[1], WIDTH, _height(n, bottom), _margins(bottom))
    fig, _, axes = frame
    later = "settled" if convergence is not None and windows[-1][0] >= convergence else "later"
    for j, (ax, window, what) in enumerate(zip(axes, windows, ("first ticks", later))):
        _raster(ax, times, window, styles, what)
        ax.tick_params(axis="y", labelleft=j == 0)
    _rate(axes[-2], trigger_ticks, duration, tick, styles, convergence)
    _intervals(axes[-1], trigger_ticks, tick, styles)
    title(fig, f"Event-triggered broadcasts: {sum(counts):,} in {duration:g} s "
               f"(control plane: {sum(counts) / max(1, n * round(duration / tick)):.1%} of periodic)")
    legend_below(fig, groups, LEGEND_NCOL)
    return save(fig, path)
