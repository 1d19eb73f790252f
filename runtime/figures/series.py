"""One series of every follower against time: a transient panel beside a settled panel.

Figures 3-5 of the paper and every series of a plug-in law are drawn here. Each component
(x, y, z) is a row; the left panel shows the transient at full resolution, the right panel
the rest of the run as each follower's min-max band per pixel column (every sample lies in
it) with a coarser mean as a line, so four followers stay distinguishable and 30,001
samples become about 600 points. Nothing is drawn over the data: the legend sits below the
panels and the notes in the panel titles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import NullLocator

from zenform.runtime.figures import frames as figure_frames
from zenform.runtime.figures.layout import SYMLOG_LINSCALE, SeriesSpec, Timing, axis_choice, envelope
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
#: the mean line is taken over this many columns (a quarter of the band's: a readable trend)
MEAN_COLUMNS = 150
#: inches: the figure's width
WIDTH = 10.0
#: inches: each axes' height, and the gap between rows (tick labels and a two-line title)
AXES_HEIGHT = 1.55
ROW_GAP = 0.42
#: lines of a symlog note (axis_choice)
NOTE_LINES = 2


def _label(spec: SeriesSpec, comp: str) -> str:
    sub = f"i,{comp}" if comp else "i"
    return f"${spec.symbol}_{{{sub}}}$ ({spec.unit})"


def _transient(ax, t, y, styles, choice) -> None:
    for i, st in enumerate(styles):
        ax.plot(t, y[:, i], lw=0.9, alpha=0.75, **st)
    if choice.scale == "symlog":
        ax.set_yscale("symlog", linthresh=choice.linthresh, linscale=SYMLOG_LINSCALE)
        ax.set_yticks(choice.ticks, [_tick_label(v) for v in choice.ticks])
        ax.yaxis.set_minor_locator(NullLocator())   # minor ticks cost a third of a log axis' drawing


def _settled(ax, t, y, styles) -> bool:
    env = envelope(t, y, SETTLED_COLUMNS)
    trend = envelope(t, y, MEAN_COLUMNS) if env.decimated else env
    for i, st in enumerate(styles):
        if env.decimated:
            ax.fill_between(env.t, env.lo[:, i], env.hi[:, i], color=st["color"], alpha=0.14, lw=0)
        ax.plot(trend.t, trend.mean[:, i], lw=1.1, **st)
    return env.decimated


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
    left.set_ylabel(f"max |${spec.symbol}$| ({spec.unit})")
    panel_title(right, "largest |component| over the followers" + (" (max per pixel column)" if env.decimated else ""))


def fig_series(t: np.ndarray, y: np.ndarray, spec: SeriesSpec, timing: Timing, path: Path) -> Path:
    """``y`` (K, N, C): one row per component, the transient left and the settled run right;
    with ``spec.tol`` a last row of the largest |component| against the tolerance band."""
    n, n_comp = y.shape[1], y.shape[2]
    styles = follower_styles(n)
    rows = n_comp + (spec.tol is not None)
    early, late = t <= timing.split, t >= timing.split
    symbols = [f"{spec.symbol}_{{{comp}}}" if comp else spec.symbol for comp in spec.components]
    choices = [axis_choice(t[early], y[early, :, c], y[late, :, c], symbol=f"${symbols[c]}$", unit=spec.unit)
               for c in range(n_comp)]
    noted = [ch.note is not None for ch in choices]
    handles = [follower_handles(n), _markers(spec, timing)]
    top = 0.62 + NOTE_LINES * 0.13 * noted[0]
    gap = ROW_GAP + NOTE_LINES * 0.13 * any(noted[1:])
    bottom = 0.55 + legend_height(handles)
    height = top + bottom + AXES_HEIGHT * rows + gap * (rows - 1)
    frame = figure_frames.take(("series", rows))
    if frame is None:
        frame = series_frame(rows, height, top=top, bottom=bottom, gap=gap)
    else:
        place(frame[0], frame[1], WIDTH, height, Margins(top, bottom, hgap=gap))
    fig, _, flat = frame
    axes = np.array(flat).reshape(rows, 2)
    decimated = False
    for c, choice in enumerate(choices):
        left, right = axes[c]
        _transient(left, t[early], y[early, :, c], styles, choice)
        decimated |= _settled(right, t[late], y[late, :, c], styles)
        left.set_ylabel(_label(spec, spec.components[c]))
        if choice.note:
            panel_title(left, choice.note, 7.5)
    if spec.tol is not None:
        last_left, last_right = axes[-1]
        _worst_row(last_left, last_right, t, y, timing, spec.tol, spec)
    for left, right in axes:
        for ax, lo, hi in ((left, 0.0, timing.split), (right, timing.split, float(t[-1]))):
            ax.set_xlim(lo, hi)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=8)
            if timing.convergence is not None and lo <= timing.convergence <= hi:
                ax.axvline(timing.convergence, color="k", ls=":", lw=1.1)
    for ax in axes[-1]:
        ax.set_xlabel(TIME_LABEL)
    _column_titles(axes, timing, decimated)
    title(fig, spec.title)
    legend_below(fig, handles)
    return save(fig, path)


def series_frame(rows: int, height: float | None = None, *, top: float = 0.62, bottom: float = 1.0,
                 gap: float = ROW_GAP) -> tuple:
    """(figure, grid, axes row by row) of a ``fig_series`` figure with ``rows`` rows of a
    transient and a settled panel; the default height: no symlog note and two legend rows."""
    if height is None:
        height = top + bottom + AXES_HEIGHT * rows + gap * (rows - 1)
    fig = figure(WIDTH, height)
    gs = grid(fig, rows, 2, Margins(top, bottom, hgap=gap), width_ratios=[1, 2])
    return fig, gs, [fig.add_subplot(gs[r, c]) for r in range(rows) for c in range(2)]


def _column_titles(axes, timing: Timing, decimated: bool) -> None:
    end = f"{timing.split:g} s"
    left, right = axes[0]
    note = left.get_title(loc="left")
    panel_title(left, f"transient, t ≤ {end}, every sample" + (f"\n{note}" if note else ""))
    span = (right.get_xlim()[1] - timing.split) / MEAN_COLUMNS
    panel_title(right, f"t ≥ {end}" + (f"; shaded: min to max per pixel column, line: mean per {span:.2g} s"
                                        if decimated else ""))


def _markers(spec: SeriesSpec, timing: Timing) -> list:
    handles: list = []
    if timing.convergence is not None:
        handles.append(Line2D([], [], color="k", ls=":", lw=1.1,
                              label=f"convergence, t = {timing.convergence:.3f} s (all {timing.criterion} after)"))
    elif timing.criterion:
        handles.append(Line2D([], [], color="none",
                              label=f"not converged ({timing.criterion} does not hold to the end)"))
    if spec.tol is not None:
        handles.append(Patch(facecolor="0.55", alpha=0.25, edgecolor="0.3", ls="--",
                             label=f"tolerance band, |${spec.symbol}$| < {spec.tol:g} {spec.unit}"))
    return handles
