"""Figure 2: the paths of the leader and the followers in 3-D, formations at three instants.

Drawn from arrays only (no scenario object), so it runs in a figure worker process too.
A large group (``crowd.is_many``) is one collection of thinned paths, coloured by index,
with one legend entry for all of them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from zenform.runtime.figures import crowd
from zenform.runtime.figures import frames as figure_frames
from zenform.runtime.figures.layout import thinned_indices
from zenform.runtime.figures.style import colours, plt, save

#: each path keeps every sample of the transient and about this many after it
PATH_SAMPLES = 3000
#: a large group's paths keep about this many samples in all (half in the transient),
#: at least MIN_PATH_SAMPLES each
GROUP_SAMPLES, MIN_PATH_SAMPLES = 300_000, 100
#: the margins ``tight_layout`` chose for this figure (the 3-D box has a fixed aspect, so
#: they do not depend on the data); fixed here, which skips its text-measuring pass
MARGINS = dict(left=0.02, right=0.98, bottom=0.023, top=0.944)


def fig_trajectories(t: np.ndarray, x: np.ndarray, x0: np.ndarray, order: np.ndarray, name: str, path: Path,
                     split: float) -> Path:
    """``x`` (K, N, 3) followers, ``x0`` (K, 3) the leader; ``order`` closes the polygon."""
    fig, _, (ax,) = figure_frames.take(("paths",)) or paths_frame()
    n = x.shape[1]
    many = crowd.is_many(n)
    if many:
        keep = group_indices(len(t), int(np.searchsorted(t, split)), max(MIN_PATH_SAMPLES, GROUP_SAMPLES // n))
    else:
        keep = thinned_indices(len(t), int(np.searchsorted(t, split)), PATH_SAMPLES)
    ax.plot(*x0[keep].T, "k--", lw=1.2, label="leader")
    cols = colours(n)
    group = None
    if many:
        ax.add_collection3d(Line3DCollection(np.swapaxes(x[keep], 0, 1), colors=cols, lw=0.6, alpha=0.8))
        group = Line2D([], [], color=cols[n // 2], lw=1.0, label=f"followers 0-{n - 1} (colour: index)")
        ax.auto_scale_xyz(*np.concatenate([x[keep].reshape(-1, 3), x0[keep]]).T, had_data=True)
    else:
        for i in range(n):
            ax.plot(*x[keep, i].T, color=cols[i], lw=1.0, label=f"follower {i}")
    for idx, style, label in ((0, "r--", "initial"), (len(t) // 2, "g-", "middle"), (len(t) - 1, "b-", "final")):
        pts = x[idx, order]
        loop = np.vstack([pts, pts[:1]])
        ax.plot(*loop.T, style, lw=1.6, label=f"formation, {label} (t = {t[idx]:.1f} s)")
        ax.scatter(*x0[idx], color="k", s=12)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"Trajectories ({name})")
    if group is None:
        ax.legend(fontsize=7, loc="upper left")
    else:
        handles = ax.get_legend_handles_labels()[0]
        ax.legend(handles=handles[:1] + [group] + handles[1:], fontsize=7, loc="upper left")
    return save(fig, path)


def group_indices(n: int, split: int, budget: int) -> np.ndarray:
    """About ``budget`` sample indices out of ``n``: half evenly before ``split``, half after,
    the first, the last and the split's samples kept."""
    split = max(1, min(n, split))
    head = thinned_indices(split, 0, max(1, budget // 2))
    tail = split + thinned_indices(n - split, 0, max(1, budget - budget // 2))
    return np.unique(np.concatenate([head, tail]))


def paths_frame() -> tuple:
    """(figure, None, [its 3-D axes]) of Figure 2 (its size does not depend on the run)."""
    fig = plt.figure(figsize=(7.5, 6.5))
    fig.subplots_adjust(**MARGINS)
    return fig, None, [fig.add_subplot(projection="3d")]
