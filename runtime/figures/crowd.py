"""A large group in a figure: the band of all followers and a few named ones.

Above MANY_FOLLOWERS (``is_many``) a line and a legend entry per follower would cost a
figure's drawing time per follower and hide each other anyway, so the figures show every
follower's samples as one grey band (min to max over the followers) and draw only a few
named followers on it: the largest, the smallest and follower 0 (``named_followers``).
At most MANY_FOLLOWERS followers every figure keeps a line and an entry per follower.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

#: more followers than this: the band of all and the named followers (``is_many``)
MANY_FOLLOWERS = 12
#: the grey of the band of all followers, and its alpha
BAND_GREY, BAND_ALPHA = "0.72", 0.6
#: the named followers' styles: the largest, the smallest, follower 0
NAMED_STYLES = (dict(color="tab:red", linestyle="-"), dict(color="tab:blue", linestyle=(0, (5, 2))),
                dict(color="k", linestyle=(0, (1.2, 1.2))))


def is_many(n: int) -> bool:
    """Whether ``n`` followers are drawn as a band and a few named ones."""
    return n > MANY_FOLLOWERS


@dataclass(frozen=True)
class Named:
    """The followers drawn by name: their indices, legend labels and line styles."""

    index: tuple[int, ...]
    labels: tuple[str, ...]
    styles: tuple[dict, ...]


def named_followers(score: np.ndarray, what: str) -> Named:
    """The follower with the largest ``score`` (N,), the one with the smallest and follower
    0, each once (a follower named twice gets both reasons); NaN scores (a crashed
    follower) are passed over."""
    score = np.asarray(score, dtype=float)
    finite = np.flatnonzero(np.isfinite(score))
    picks: list[tuple[int, str]] = []
    if finite.size:
        picks += [(int(finite[np.argmax(score[finite])]), f"largest {what}"),
                  (int(finite[np.argmin(score[finite])]), f"smallest {what}")]
    picks.append((0, "follower 0"))
    reasons: dict[int, list[str]] = {}
    for i, why in picks:
        reasons.setdefault(i, []).append(why)
    index = tuple(reasons)
    labels = tuple(f"follower {i}" + "".join(f", {w}" for w in reasons[i] if w != "follower 0") for i in index)
    return Named(index, labels, NAMED_STYLES[:len(index)])


def settled_peaks(y: np.ndarray) -> np.ndarray:
    """Each follower's largest |sample| over ``y`` (K, N, ...), NaN samples left out."""
    flat = np.abs(np.asarray(y, dtype=float)).reshape(len(y), y.shape[1], -1)
    return np.fmax.reduce(np.fmax.reduce(flat, axis=2), axis=0)


def band_handle(n: int, what: str = "min to max") -> Patch:
    """The legend entry of the band of all ``n`` followers."""
    return Patch(facecolor=BAND_GREY, alpha=BAND_ALPHA, label=f"all {n:,} followers, {what}")


def named_handles(named: Named, labels: tuple[str, ...] | None = None, lw: float = 1.4) -> list[Line2D]:
    return [Line2D([], [], lw=lw, label=label, **st) for label, st in zip(labels or named.labels, named.styles)]


def fill_band(ax, t: np.ndarray, lo: np.ndarray, hi: np.ndarray, steps: bool = False) -> None:
    """The grey band from ``lo`` to ``hi`` (each (C,)), flat across each column with ``steps``."""
    ax.fill_between(t, lo, hi, color=BAND_GREY, alpha=BAND_ALPHA, lw=0, step="mid" if steps else None)


def across(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least ``lo`` and the largest ``hi`` over the followers (axis 1), NaN left out."""
    with np.errstate(invalid="ignore"):
        return np.fmin.reduce(lo, axis=1), np.fmax.reduce(hi, axis=1)
