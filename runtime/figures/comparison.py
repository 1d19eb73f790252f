"""Figure 7: each follower's formation-error norm under two (or more) laws, side by side.

One row per follower: the transient, where the laws differ, on the left at a third of the
width; the settled run on the right. Each law is a line of its own colour and style (the
first law drawn last, on top): per pixel column the largest ||e_i|| (what a tolerance
bounds) and, shaded down to it, the mean. A dotted line in the law's colour marks when
it converged (``convergence_index`` on the run's error, the metrics' tolerance).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import LogLocator, NullLocator

from zenform.runtime.figures.layout import envelope, transient_end
from zenform.runtime.figures.style import (
    TIME_LABEL,
    Margins,
    figure,
    grid,
    legend_below,
    legend_height,
    panel_title,
    save,
    title,
)
from zenform.runtime.results.metrics import convergence_index

#: colour and line style of each law, in the order given (the paper's law first)
LAW_STYLES: tuple[dict[str, Any], ...] = (
    dict(color="tab:blue", linestyle="-"), dict(color="tab:red", linestyle=(0, (4, 1.6))),
    dict(color="tab:green", linestyle=(0, (1.2, 1.2))), dict(color="tab:purple", linestyle="-."))
#: pixel columns of the transient and the settled panel
COLUMNS = (300, 600)
#: inches: width (a journal's two-column figure), each row's height, the gap between rows,
#: the top margin; and the resolution (print, at that width)
WIDTH, ROW_HEIGHT, ROW_GAP, TOP = 7.16, 1.2, 0.28, 0.5
PRINT_DPI = 300


def law_timing(runs: dict, tol: float) -> tuple[dict, float]:
    """Each law's convergence time (None: not converged) and where the transient panel
    ends: the slowest law's ``transient_end``."""
    conv = {}
    for label, r in runs.items():
        idx = convergence_index(np.asarray(r.error), tol)
        conv[label] = None if idx is None else float(r.t[idx])
    first = next(iter(runs.values()))
    duration = float(first.t[-1])
    tick = float(first.t[1] - first.t[0]) if len(first.t) > 1 else duration
    known = [c for c in conv.values() if c is not None]
    return conv, transient_end(duration, tick, max(known) if len(known) == len(conv) else None)


def _law(ax, t, norm, style, columns: int, z: int) -> None:
    env = envelope(t, norm, columns)
    ax.fill_between(env.t, env.mean, env.hi, color=style["color"], alpha=0.18, lw=0, zorder=z)
    ax.plot(env.t, env.hi, lw=1.0, zorder=z + 0.5, **style)


def fig_comparison_panels(runs: dict, path: str | Path, tol: float) -> Path:
    """Figure 7 from ``runs`` {law label: result with ``t`` and ``error`` (K, N, 3)}."""
    conv, split = law_timing(runs, tol)
    labels = list(runs)
    styles = [LAW_STYLES[j % len(LAW_STYLES)] for j in range(len(labels))]
    n = next(iter(runs.values())).error.shape[1]
    handles = [[Line2D([], [], lw=1.4, label=f"{label}: largest per pixel column, shaded down to the mean",
                       **style) for label, style in zip(labels, styles)],
               [Line2D([], [], color=style["color"], ls=":", lw=1.2,
                       label=_converged(label, conv[label], tol)) for label, style in zip(labels, styles)]]
    bottom = 0.55 + legend_height(handles, 2, WIDTH)
    fig = figure(WIDTH, TOP + bottom + ROW_HEIGHT * n + ROW_GAP * (n - 1))
    gs = grid(fig, n, 2, Margins(TOP, bottom, left=0.75, right=0.12, hgap=ROW_GAP, wgap=0.2), width_ratios=[1, 2])
    duration = float(next(iter(runs.values())).t[-1])
    for i in range(n):
        left, right = fig.add_subplot(gs[i, 0]), fig.add_subplot(gs[i, 1], sharey=None)
        for j in reversed(range(len(labels))):          # the first law on top
            r = runs[labels[j]]
            t = np.asarray(r.t)
            norm = np.linalg.norm(np.asarray(r.error)[:, i], axis=1)
            early, late = t <= split, t >= split
            _law(left, t[early], norm[early], styles[j], COLUMNS[0], 2 * (len(labels) - j))
            _law(right, t[late], norm[late], styles[j], COLUMNS[1], 2 * (len(labels) - j))
        right.sharey(left)
        for ax, lo, hi in ((left, 0.0, split), (right, split, duration)):
            _axis(ax, lo, hi, [(conv[label], style) for label, style in zip(labels, styles)])
        left.set_ylabel(rf"$\Vert e_{{{i}}} \Vert$ (m)")
        right.tick_params(labelleft=False)
    for ax in fig.axes[-2:]:
        ax.set_xlabel(TIME_LABEL)
    panel_title(fig.axes[0], f"transient, t ≤ {split:g} s")
    panel_title(fig.axes[1], f"t ≥ {split:g} s")
    title(fig, r"Formation error $\Vert e_i \Vert$ per follower: " + " against ".join(labels), 10)
    legend_below(fig, handles, 2)
    return save(fig, Path(path), PRINT_DPI)


def _axis(ax, lo: float, hi: float, marks: list) -> None:
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(numticks=4))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_xlim(lo, hi)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=8)
    for when, style in marks:
        if when is not None and lo <= when <= hi:
            ax.axvline(when, color=style["color"], ls=":", lw=1.2, zorder=10)


def _converged(label: str, when: float | None, tol: float) -> str:
    if when is None:
        return f"{label}: not converged (|e| < {tol:g} m does not hold to the end)"
    return f"{label}: converged, t = {when:.3f} s (all |e| < {tol:g} m after)"
