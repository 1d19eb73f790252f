"""Figure 6: when each follower broadcast, as a raster, a rate and a distribution of intervals.

Thousands of broadcasts a few milliseconds apart merge into solid blocks at the scale of the
whole run, so the run is shown three ways: a raster (one row per follower, one tick mark per
broadcast) over two windows of RASTER_TICKS ticks, the transient's and one in the settled
part, where single broadcasts are pixels apart; the broadcast rate over the whole run
beside the periodic one; and how often each interval between broadcasts occurs.
A large group (``crowd.is_many``) is a raster image (a row per follower, dark where it
broadcast), the band of all followers' rates and their intervals pooled (mean per
follower), with the named followers (most and fewest broadcasts, follower 0) drawn on them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import NullLocator

from zenform.runtime.figures import crowd
from zenform.runtime.figures import frames as figure_frames
from zenform.runtime.figures.layout import (
    MAX_INTERVAL_BARS,
    broadcast_rate,
    interval_bins,
    raster_windows,
    rate_bin_ticks,
)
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

#: the periodic rate this many times above every follower's: the rate axis turns log
RATE_LOG_FACTOR = 4.0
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


def _raster_image(ax, trigger_ticks: list[np.ndarray], window: tuple[float, float], tick: float, what: str) -> None:
    """A large group's raster: one row of pixels per follower, one column per tick, dark
    where the follower broadcast (a broadcast at (k + 1) * tick in tick k's column)."""
    lo, hi = window
    first, width = int(round(lo / tick)), max(1, int(round((hi - lo) / tick)))
    image = np.zeros((len(trigger_ticks), width), dtype=np.uint8)
    for i, k in enumerate(trigger_ticks):
        cols = np.asarray(k, dtype=np.int64) - first
        image[i, cols[(cols >= 0) & (cols < width)]] = 1
    n = len(trigger_ticks)
    ax.imshow(image, aspect="auto", cmap="Greys", vmin=0, vmax=1, extent=(lo, hi, n - 0.5, -0.5))
    ax.set_xlim(lo, hi)
    ax.set_ylim(n - 0.5, -0.5)
    step = max(1, n // 8)
    ax.set_yticks(np.arange(0, n, step), [f"follower {i}" for i in range(0, n, step)], fontsize=8)
    ax.set_xlabel(TIME_LABEL)
    panel_title(ax, f"{what}: {int(image.sum()):,} broadcasts in [{lo:g}, {hi:g}] s, dark where one was")
    ax.tick_params(axis="x", labelsize=8)


def _rate(ax, trigger_ticks, duration: float, tick: float, styles, convergence: float | None,
          named: crowd.Named | None = None) -> None:
    """Each follower's rate as stairs; with ``named`` the band of all and the named ones'."""
    counts = [len(k) for k in trigger_ticks]
    mean_interval = duration * len(counts) / sum(counts) if sum(counts) else None
    per_bin = rate_bin_ticks(duration, tick, mean_interval, RATE_BINS)
    width = per_bin * tick
    rates = [broadcast_rate(k, int(round(duration / tick)), tick, per_bin) for k in trigger_ticks]
    top = max((float(rate.max(initial=0.0)) for _, rate in rates), default=0.0)
    if named is None:
        for (edges, rate), st in zip(rates, styles):
            ax.stairs(rate, edges, baseline=None, lw=1.0, **st)
    else:
        edges, every = rates[0][0], np.array([rate for _, rate in rates])
        ax.stairs(every.max(axis=0), edges, baseline=every.min(axis=0), fill=True,
                  color=crowd.BAND_GREY, alpha=crowd.BAND_ALPHA, lw=0)
        for i, st in zip(named.index, named.styles):
            ax.stairs(every[i], edges, baseline=None, lw=1.0, **st)
    ax.axhline(1 / tick, color="0.4", ls="--", lw=1.0)
    if convergence is not None:
        ax.axvline(convergence, color="k", ls=":", lw=1.1)
    ax.set_xlim(0, duration)
    if top > 0 and 1 / tick > RATE_LOG_FACTOR * top:      # periodic far above: both readable on a log axis
        ax.set_yscale("log")
        ax.set_ylim(0.5 / width, 2.0 / tick)
    else:
        ax.set_ylim(0, 1.08 / tick)
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel("broadcast rate (1/s)", fontsize=9)
    panel_title(ax, f"broadcasts per second in {width:g} s bins, whole run")
    ax.tick_params(labelsize=8)
    ax.grid(alpha=0.3)


def _intervals(ax, trigger_ticks: list[np.ndarray], tick: float, styles, named: crowd.Named | None = None) -> None:
    """Each follower's intervals; with ``named`` all pooled (mean per follower, grey) under
    the named ones' outlines."""
    gaps = [np.diff(np.concatenate([[-1], np.asarray(k)])) for k in trigger_ticks]
    edges = interval_bins(gaps)
    if named is not None:
        _interval_group(ax, gaps, edges, tick, named)
    elif edges is None:
        _interval_bars(ax, gaps, tick, styles)
    else:
        _interval_steps(ax, gaps, edges, tick, styles)
    ax.set_yscale("log")
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_xlabel("interval (ms)", fontsize=9)
    ax.set_ylabel("broadcasts", fontsize=9)
    panel_title(ax, "intervals between broadcasts, whole run")
    ax.tick_params(labelsize=8)
    ax.grid(axis="y", alpha=0.3)


def _interval_bars(ax, gaps: list[np.ndarray], tick: float, styles) -> None:
    """One group of bars per interval of 1 ... MAX_INTERVAL_BARS ticks (the last: or more)."""
    n = len(gaps)
    width = 0.8 / max(1, n)
    top = 1
    for i, (g, st) in enumerate(zip(gaps, styles)):
        counts = np.bincount(np.minimum(g, MAX_INTERVAL_BARS).astype(np.int64), minlength=MAX_INTERVAL_BARS + 1)[1:]
        top = max(top, int(np.flatnonzero(counts)[-1]) + 1 if counts.any() else 1)
        ax.bar(np.arange(1, MAX_INTERVAL_BARS + 1) + (i - (n - 1) / 2) * width, counts, width=width,
               color=st["color"], hatch=HATCHES[i % len(HATCHES)], edgecolor="white", lw=0.3)
    _interval_ticks(ax, top, tick)


def _interval_ticks(ax, top: int, tick: float) -> None:
    """The per-tick bars' axis: 1 ... ``top`` ticks, labelled in ms (the last: or more)."""
    ax.set_xlim(0.4, top + 0.6)
    ticks = np.arange(1, top + 1)
    labels = [f"{k * tick * 1e3:g}" for k in ticks]
    if top == MAX_INTERVAL_BARS:
        labels[-1] = "≥" + labels[-1]
    step = max(1, -(-max(map(len, labels)) * top // 40))   # about 40 characters fit under the panel
    ax.set_xticks(ticks[::step], labels[::step])


def _interval_steps(ax, gaps: list[np.ndarray], edges: np.ndarray, tick: float, styles) -> None:
    """Each follower's histogram over logarithmic bins (``edges`` in ticks) as its own outline."""
    edges_ms = edges * tick * 1e3
    for g, st in zip(gaps, styles):
        counts, _ = np.histogram(g, bins=edges)
        ax.stairs(np.where(counts > 0, counts, np.nan), edges_ms, baseline=None, lw=1.1, **st)
    ax.set_xscale("log")
    ax.set_xlim(edges_ms[0], edges_ms[-1])


def _interval_group(ax, gaps: list[np.ndarray], edges: np.ndarray | None, tick: float, named: crowd.Named) -> None:
    """All followers' intervals pooled, per follower on average, as grey bars (one per tick
    up to MAX_INTERVAL_BARS) or a grey histogram over ``edges``; the named ones' outlines."""
    def counts_of(g):
        if edges is None:
            return np.bincount(np.minimum(g, MAX_INTERVAL_BARS).astype(np.int64), minlength=MAX_INTERVAL_BARS + 1)[1:]
        return np.histogram(g, bins=edges)[0]

    pooled = counts_of(np.concatenate(gaps)) / max(1, len(gaps))
    bins = np.arange(0.5, MAX_INTERVAL_BARS + 1) if edges is None else edges * tick * 1e3
    ax.stairs(np.where(pooled > 0, pooled, np.nan), bins, baseline=0, fill=True,
              color=crowd.BAND_GREY, alpha=crowd.BAND_ALPHA, lw=0)
    for i, st in zip(named.index, named.styles):
        c = counts_of(gaps[i])
        ax.stairs(np.where(c > 0, c, np.nan), bins, baseline=None, lw=1.1, **st)
    if edges is None:
        _interval_ticks(ax, int(np.flatnonzero(pooled)[-1]) + 1 if pooled.any() else 1, tick)
    else:
        ax.set_xscale("log")
        ax.set_xlim(bins[0], bins[-1])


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
    counts = [len(k) for k in trigger_ticks]
    styles, named, followers = _followers(trigger_ticks, tick)
    markers = [Line2D([], [], color="0.4", ls="--", label="periodic, every tick")]
    if convergence is not None:
        markers.append(Line2D([], [], color="k", ls=":", lw=1.1, label=f"convergence, t = {convergence:.3f} s"))
    groups = [followers, markers]
    bottom = 0.55 + legend_height(groups, LEGEND_NCOL)
    windows = raster_windows(duration, tick, settle)
    frame = figure_frames.take(("triggers", n, len(windows)))
    if frame is None:
        frame = triggers_frame(n, len(windows), bottom)
    else:
        place(frame[0], frame[1], WIDTH, _height(n, bottom), _margins(bottom))
    fig, _, axes = frame
    later = "settled" if convergence is not None and windows[-1][0] >= convergence else "later"
    times = [(np.asarray(k) + 1) * tick for k in trigger_ticks]
    for j, (ax, window, what) in enumerate(zip(axes, windows, ("first ticks", later))):
        if named is None:
            _raster(ax, times, window, styles, what)
        else:
            _raster_image(ax, trigger_ticks, window, tick, what)
        ax.tick_params(axis="y", labelleft=j == 0)
    _rate(axes[-2], trigger_ticks, duration, tick, styles, convergence, named)
    _intervals(axes[-1], trigger_ticks, tick, styles, named)
    title(fig, f"Event-triggered broadcasts: {sum(counts):,} in {duration:g} s "
               f"(control plane: {sum(counts) / max(1, n * round(duration / tick)):.1%} of periodic)")
    legend_below(fig, groups, LEGEND_NCOL)
    return save(fig, path)


def _followers(trigger_ticks: list[np.ndarray], tick: float) -> tuple[list, crowd.Named | None, list]:
    """(styles, the named followers or None, their legend entries): every follower with its
    count and mean interval; a large group (``crowd.is_many``) as a band and the named."""
    n = len(trigger_ticks)
    counts = [len(k) for k in trigger_ticks]
    means = [1e3 * (k[-1] + 1) * tick / len(k) if len(k) else float("nan") for k in trigger_ticks]
    if not crowd.is_many(n):
        labels = [f"follower {i}: {c:,}, mean interval {m:.2f} ms" for i, (c, m) in enumerate(zip(counts, means))]
        return follower_styles(n), None, follower_handles(n, labels)
    named = crowd.named_followers(np.asarray(counts, dtype=float), "count")
    entries = tuple(f"{label}: {counts[i]:,} broadcasts, mean interval {means[i]:.2f} ms"
                    for i, label in zip(named.index, named.labels))
    band = crowd.band_handle(n, "rate min to max, intervals per follower on average")
    return list(named.styles), named, [band, *crowd.named_handles(named, entries)]
