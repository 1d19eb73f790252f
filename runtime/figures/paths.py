"""Figure 2: the paths of the leader and the followers in 3-D, formations at three instants.

Drawn from arrays only (no scenario object), so it runs in a figure worker process too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zenform.runtime.figures import frames as figure_frames
from zenform.runtime.figures.layout import thinned_indices
from zenform.runtime.figures.style import colours, plt, save

#: each path keeps every sample of the transient and about this many after it
PATH_SAMPLES = 3000
#: the margins ``tight_layout`` chose for this figure (the 3-D box has a fixed aspect, so
#: they do not depend on the data); fixed here, which skips its text-measuring pass
MARGINS = dict(left=0.02, right=0.98, bottom=0.023, top=0.944)


def fig_trajectories(t: np.ndarray, x: np.ndarray, x0: np.ndarray, order: np.ndarray, name: str, path: Path,
                     split: float) -> Path:
    """``x`` (K, N, 3) followers, ``x0`` (K, 3) the leader; ``order`` closes the polygon."""
    fig, _, (ax,) = figure_frames.take(("paths",)) or paths_frame()
    keep = thinned_indices(len(t), int(np.searchsorted(t, split)), PATH_SAMPLES)
    ax.plot(*x0[keep].T, "k--", lw=1.2, label="leader")
    cols = colours(x.shape[1])
    for i in range(x.shape[1]):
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
    ax.legend(fontsize=7, loc="upper left")
    return save(fig, path)


def paths_frame() -> tuple:
    """(figure, None, [its 3-D axes]) of Figure 2 (its size does not depend on the run)."""
    fig = plt.figure(figsize=(7.5, 6.5))
    fig.subplots_adjust(**MARGINS)
    return fig, None, [fig.add_subplot(projection="3d")]
