"""One series of every follower against time: a transient panel beside a settled panel.

Figures 3-5 of the paper and every series of a plug-in law are drawn here. Each component
(x, y, z) is a row. The left panel shows the transient sample by sample, unless the lines
would fill it (a chattering input, ``is_dense``): then, like the settled panel on the right,
it shows the min-max band of all followers per pixel column in grey (every sample lies in
it) and each follower's mean per column as its own line, so 30,001 samples become about
600 points and four followers stay distinguishable. A narrow strip beside the settled
panel gives each follower's own spread (min-max and the 5-95 % range), in its colour.
Nothing is drawn over the data: the legend sits below the panels, the notes in the titles.
A large group (``crowd.is_many``) is the grey band of all followers with the named ones
on it (the largest and smallest settled |value| and follower 0), and its strip gives the
spread of all samples pooled, then the named followers'.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import NullLocator

from zenform.runtime.figures import crowd
from zenform.runtime.figures import frames as figure_frames
from zenform.runtime.figures.layout import (
    SYMLOG_LINSCALE,
    Ranges,
    SeriesSpec,
    Timing,
    axis_choice,
    envelope,
    follower_ranges,
    is_dense,
)
from zenform.runtime.figures.style import (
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

#: pixel columns of the settled panel's envelope (about its width at the figure's DPI)
SETTLED_COLUMNS = 600
#: the fields of a follower_ranges answer
RANGE_FIELDS = ("lo", "hi", "inner_lo", "inner_hi")
#: pixel columns of the transient panel (about its width at the figure's DPI)
TRANSIENT_COLUMNS = 300
#: a dense transient's mean line is taken over this many columns (a chattering input
#: averages out over a few of its periods)
DENSE_MEAN_COLUMNS = 60
#: the range strip beside the settled panel, in the panel's axes fractions (x0, width)
STRIP = (1.02, 0.09)
#: the mean line is taken over this many columns (a quarter of the band's: a readable trend)
MEAN_COLUMNS = 150
#: inches: the figure's width
WIDTH = 10.0
#: inches: each axes' height, and the gap between rows (tick labels and a two-line title)
AXES_HEIGHT = 1.55
ROW_GAP = 0.42
#: lines of a symlog note (axis_choice)
NOTE_LINES = 2
#: inches: the right margin, room for the range strip
RIGHT = 0.75


def _label(spec: SeriesSpec, comp: str) -> str:
    sub = f"i,{comp}" if comp else "i"
    return f"${spec.symbol}_{{{sub}}}$" + unit_suffix(spec.unit)


def magnitude(symbol: str) -> str:
    """|symbol| in mathtext, or the symbol itself when it is already a norm."""
    return symbol if symbol.startswith(r"\Vert") else f"|{symbol}|"


def unit_suffix(unit: str) -> str:
    """`` (UNIT)`` after a label, nothing for a series without a unit."""
    return f" ({unit})" if unit else ""


def _transient(ax, t, y, styles, choice, dense: bool, picked: tuple[int, ...] | None = None) -> None:
    """Every sample as a line; a ``dense`` series as ``_banded``. With ``picked`` only those
    followers' lines, over the band of all."""
    if dense:
        _banded(ax, t, y, styles, (TRANSIENT_COLUMNS, DENSE_MEAN_COLUMNS), steps=True, picked=picked)
    else:
        if picked is not None:
            env = envelope(t, y, TRANSIENT_COLUMNS)
            crowd.fill_band(ax, env.t, *crowd.across(env.lo, env.hi), steps=env.decimated)
            y = y[:, list(picked)]
        for i, st in enumerate(styles):
            ax.plot(t, y[:, i], lw=0.9, alpha=0.75, **st)
    if choice.scale == "symlog":
        ax.set_yscale("symlog", linthresh=choice.linthresh, linscale=SYMLOG_LINSCALE)
        ax.set_yticks(choice.ticks, [_tick_label(v) for v in choice.ticks])
        ax.yaxis.set_minor_locator(NullLocator())   # minor ticks cost a third of a log axis' drawing


def _banded(ax, t, y, styles, columns: tuple[int, int], *, steps: bool = False,
            picked: tuple[int, ...] | None = None) -> bool:
    """The min-max band of all followers per pixel column in grey (``columns[0]`` of them;
    ``steps``: each column's band flat across its width, so a spike of a few samples at the
    start shows), each follower's mean over ``columns[1]`` columns in the follower's style
    over it; with ``picked`` only those followers' means, and the band even undecimated.
    True if the series was decimated."""
    env = envelope(t, y, columns[0])
    shown = y if picked is None else y[:, list(picked)]
    trend = envelope(t, shown, columns[1] if env.decimated else columns[0])
    tt, mean = trend.t, trend.mean
    if env.decimated or picked is not None:
        crowd.fill_band(ax, env.t, *crowd.across(env.lo, env.hi), steps=steps and env.decimated)
    if env.decimated and steps:          # a transient's lines start at its first sample
        tt, mean = np.append(t[:1], tt), np.concatenate([shown[:1], mean])
    for i, st in enumerate(styles):
        ax.plot(tt, mean[:, i], lw=1.1, **st)
    return env.decimated


def _strip(strip, y, styles, picked: tuple[int, ...] | None = None) -> None:
    """Each follower's spread over the settled panel at x = its index: a thin bar from min to
    max, a thick one over the 5-95 % range, in its colour. With ``picked``: all samples
    pooled (grey, "all"), then only those followers."""
    if picked is None:
        r = follower_ranges(y)
        colors = [st["color"] for st in styles]
        names = [str(i) for i in range(len(styles))]
    else:
        pooled = follower_ranges(y.reshape(-1, 1))
        named = follower_ranges(y[:, list(picked)])
        r = Ranges(*(np.concatenate([getattr(pooled, f), getattr(named, f)]) for f in RANGE_FIELDS))
        colors = ["0.45"] + [st["color"] for st in styles]
        names = ["all"] + [str(i) for i in picked]
    x = np.arange(len(colors))
    strip.vlines(x, r.lo, r.hi, colors=colors, lw=1.0)
    strip.vlines(x, r.inner_lo, r.inner_hi, colors=colors, lw=3.5)
    strip.set_xlim(-0.7, len(colors) - 0.3)
    step = max(1, -(-len(colors) // 4))               # at most four labels fit under the strip
    strip.set_xticks(x[::step], names[::step], **({} if picked is None else dict(rotation=90)))
    strip.tick_params(labelleft=False, labelsize=7, length=2)
    strip.grid(axis="y", alpha=0.3)


def _tick_label(v: float) -> str:
    if v == 0:
        return "0"
    exp = int(round(np.log10(abs(v))))
    return f"${'-' if v < 0 else ''}10^{{{exp}}}$"


def _worst_row(left, right, t, y, timing: Timing, tol: float, spec: SeriesSpec) -> None:
    """The largest |component| over all followers on a log axis, the tolerance band
    shaded under ``tol``: where the run enters it, and that it stays inside."""
    flat = np.abs(y).reshape(len(y), -1)
    worst = np.where(np.isfinite(flat), flat, -np.inf).max(axis=1)
    worst = np.where(np.isfinite(worst), worst, np.nan)
    early, late = t <= timing.split, t >= timing.split
    left.plot(t[early], worst[early], color="k", lw=0.9)
    env = envelope(t[late], worst[late], SETTLED_COLUMNS)
    right.plot(env.t, env.hi, color="k", lw=0.9)
    positive = worst[worst > 0]                 # NaN compares False: crashed samples drop out
    floor = min(positive.min(), tol) if positive.size else tol / 10
    peak = max(positive.max(), tol) if positive.size else tol
    for ax in (left, right):
        ax.set_yscale("log")
        ax.yaxis.set_minor_locator(NullLocator())
        ax.axhspan(floor / 10, tol, color="0.55", alpha=0.25, lw=0, zorder=0)
        ax.axhline(tol, color="0.3", ls="--", lw=0.9)
        ax.set_ylim(floor / 2, peak * 2)
    left.set_ylabel(f"max ${magnitude(spec.symbol)}$" + unit_suffix(spec.unit))
    panel_title(right, "largest |component| over the followers" + (" (max per pixel column)" if env.decimated else ""))


def fig_series(t: np.ndarray, y: np.ndarray, spec: SeriesSpec, timing: Timing, path: Path) -> Path:
    """``y`` (K, N, C): one row per component, the transient left and the settled run right;
    with ``spec.tol`` a last row of the largest |component| against the tolerance band."""
    n_comp = y.shape[2]
    early, late = t <= timing.split, t >= timing.split
    styles, picked, followers = _drawn(y[late], spec)
    rows = n_comp + (spec.tol is not None)
    symbols = [f"{spec.symbol}_{{{comp}}}" if comp else spec.symbol for comp in spec.components]
    choices = [axis_choice(t[early], y[early, :, c], y[late, :, c], symbol=f"${symbols[c]}$", unit=spec.unit)
               for c in range(n_comp)]
    dense = [is_dense(y[early, :, c], TRANSIENT_COLUMNS, choices[c].linthresh) for c in range(n_comp)]
    lines = [NOTE_LINES * ((ch.note is not None) + d) for ch, d in zip(choices, dense)]
    handles = [followers, _markers(spec, timing, picked is not None)]
    top = 0.62 + 0.13 * lines[0]
    gap = ROW_GAP + 0.13 * max(lines[1:], default=0)
    bottom = 0.55 + legend_height(handles)
    height = top + bottom + AXES_HEIGHT * rows + gap * (rows - 1)
    frame = figure_frames.take(("series", rows))
    if frame is None:
        frame = series_frame(rows, height, top=top, bottom=bottom, gap=gap)
    else:
        place(frame[0], frame[1], WIDTH, height, Margins(top, bottom, right=RIGHT, hgap=gap))
    fig, _, flat = frame
    axes = np.array(flat).reshape(rows, 3)
    for c, choice in enumerate(choices):
        left, right, strip = axes[c]
        _transient(left, t[early], y[early, :, c], styles, choice, dense[c], picked)
        _banded(right, t[late], y[late, :, c], styles, (SETTLED_COLUMNS, MEAN_COLUMNS), picked=picked)
        _strip(strip, y[late, :, c], styles, picked)
        left.set_ylabel(_label(spec, spec.components[c]))
        note = "\n".join(filter(None, (_dense_note(timing) if dense[c] else "", choice.note)))
        if note:
            panel_title(left, note, 7.5)
    if spec.tol is not None:
        last_left, last_right, last_strip = axes[-1]
        last_strip.set_axis_off()
        _worst_row(last_left, last_right, t, y, timing, spec.tol, spec)
    _finish_axes(axes, t, timing)
    _column_titles(axes, timing, late.sum() > 2 * SETTLED_COLUMNS, dense[0])
    title(fig, spec.title)
    legend_below(fig, handles)
    return save(fig, path)


def _drawn(settled: np.ndarray, spec: SeriesSpec) -> tuple[list, tuple[int, ...] | None, list]:
    """(line styles, the followers drawn as lines or None for all, their legend entries):
    every follower, or for a large group (``crowd.is_many``) the band and the named ones,
    by their largest |value| after the transient (``settled``, (K, N, C))."""
    n = settled.shape[1]
    if not crowd.is_many(n):
        return follower_styles(n), None, follower_handles(n)
    named = crowd.named_followers(crowd.settled_peaks(settled), f"settled ${magnitude(spec.symbol)}$")
    return list(named.styles), named.index, [crowd.band_handle(n), *crowd.named_handles(named)]


def _finish_axes(axes, t, timing: Timing) -> None:
    """Time limits, grids, tick sizes and the convergence marker of every row's panels."""
    for left, right, _ in axes:
        for ax, lo, hi in ((left, 0.0, timing.split), (right, timing.split, float(t[-1]))):
            ax.set_xlim(lo, hi)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=8)
            if timing.convergence is not None and lo <= timing.convergence <= hi:
                ax.axvline(timing.convergence, color="k", ls=":", lw=1.1)
    for ax in axes[-1][:2]:
        ax.set_xlabel(TIME_LABEL)
    shown = [strip for strip in axes[:, 2] if strip.axison]
    if shown:
        shown[-1].set_xlabel("follower", fontsize=8)


def series_frame(rows: int, height: float | None = None, *, top: float = 0.62, bottom: float = 1.0,
                 gap: float = ROW_GAP) -> tuple:
    """(figure, grid, axes row by row) of a ``fig_series`` figure with ``rows`` rows of a
    transient panel, a settled panel and its range strip (sharing the settled panel's y);
    the default height: no symlog note and two legend rows."""
    if height is None:
        height = top + bottom + AXES_HEIGHT * rows + gap * (rows - 1)
    fig = figure(WIDTH, height)
    gs = grid(fig, rows, 2, Margins(top, bottom, right=RIGHT, hgap=gap), width_ratios=[1, 2])
    axes = []
    for r in range(rows):
        left, right = fig.add_subplot(gs[r, 0]), fig.add_subplot(gs[r, 1])
        axes += [left, right, right.inset_axes([STRIP[0], 0.0, STRIP[1], 1.0], sharey=right)]
    return fig, gs, axes


def _column_titles(axes, timing: Timing, decimated: bool, dense: bool) -> None:
    end = f"{timing.split:g} s"
    left, right, strip = axes[0]
    note = left.get_title(loc="left")
    every = "" if dense else ", every sample"
    panel_title(left, f"transient, t ≤ {end}{every}" + (f"\n{note}" if note else ""))
    span = (right.get_xlim()[1] - timing.split) / MEAN_COLUMNS
    panel_title(right, f"t ≥ {end}" + (f"; grey: all followers' min to max per pixel column; "
                                        f"lines: means per {span:.2g} s" if decimated else ""))
    panel_title(strip, "spread")


def _dense_note(timing: Timing) -> str:
    """The note over a dense transient panel (two lines, as a symlog note)."""
    return (f"too dense for every sample: grey, min to max\nper pixel column; "
            f"lines, means per {timing.split / DENSE_MEAN_COLUMNS:.2g} s")


def _markers(spec: SeriesSpec, timing: Timing, pooled: bool = False) -> list:
    handles: list = []
    if timing.convergence is not None:
        handles.append(Line2D([], [], color="k", ls=":", lw=1.1,
                              label=f"convergence, t = {timing.convergence:.3f} s (all {timing.criterion} after)"))
    elif timing.criterion:
        handles.append(Line2D([], [], color="none",
                              label=f"not converged ({timing.criterion} does not hold to the end)"))
    who = "all samples pooled, then the named followers" if pooled else "per follower"
    handles.append(Line2D([], [], color="0.35", lw=3.5,
                          label=f"spread, {who} after the transient: thick 5-95 %, thin min-max"))
    if spec.tol is not None:
        unit = f" {spec.unit}" if spec.unit else ""
        handles.append(Patch(facecolor="0.55", alpha=0.25, edgecolor="0.3", ls="--",
                             label=f"tolerance band, ${magnitude(spec.symbol)}$ < {spec.tol:g}{unit}"))
    return handles
