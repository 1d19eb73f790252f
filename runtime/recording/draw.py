"""What a recording draws, decided from the run's history, and the array shapes rerun takes.

A history is a dict of per-follower records ``(K, ...)``, or stacked ``(K, N, ...)``. An
``"x"`` entry of width 1 to 3 gives the 3-D points, padded with zeros. The paper's law plots
``error`` and ``u``, and any other law plots every series, one line per follower and
component. The leader and the formation are drawn only when the scenario has them.
docs/runtime.md, "What a recording holds".
"""

from __future__ import annotations

import colorsys
import re

import numpy as np

from zenform.agents.contract import names_paper_law as paper_law  # without importing a law: replays anywhere
from zenform.agents.graphs import listeners
from zenform.runtime.recording.stream import PAPER_SWARM_VIEWS, PAPER_VIEWS, TIMELINE, swarm_mode

# isort: split
import rerun as rr  # noqa: E402  (after rerun_stream: analytics are off)

#: the paper's plotted series (3 components each)
PAPER_PLOTS = ("error", "u")
#: norms are drawn instead of components beyond this width
MAX_COMPONENTS = 16
AXES = "xyz"


# ----------------------------------------------------------------------------- what to draw

def has_formation(scenario) -> bool:
    """The scenario has a leader and a formation: desired points and the polygon are drawn."""
    return scenario.leader is not None and scenario.formation is not None


def positions_of(x) -> np.ndarray | None:
    """``x`` (..., d), d in 1..3, as 3-D points (..., 3) padded with zeros; None otherwise."""
    if x is None:
        return None
    x = np.asarray(x)
    if x.ndim < 2 or x.shape[-1] not in (1, 2, 3) or not np.issubdtype(x.dtype, np.number):
        return None
    pad = [(0, 0)] * (x.ndim - 1) + [(0, 3 - x.shape[-1])]
    return np.pad(x.astype(float), pad)


def plotted(scenario, record: dict, k_total: int) -> dict[str, int]:
    """Per-follower records ``(K, ...)`` -> {series name: number of components} to plot
    (``MAX_COMPONENTS + 1`` for a wider one: its norm is drawn)."""
    if paper_law(scenario):
        return {name: 3 for name in PAPER_PLOTS if name in record}
    out = {}
    for name, arr in record.items():
        arr = np.asarray(arr)
        if arr.ndim < 1 or arr.shape[0] != k_total or not np.issubdtype(arr.dtype, np.number):
            continue
        if name == "x" and arr.ndim == 2 and arr.shape[1] in (2, 3):
            continue                                   # drawn as 3-D points instead
        out[name] = min(int(np.prod(arr.shape[1:], dtype=np.int64)), MAX_COMPONENTS + 1)
    return out


def columns_of(arr, width: int) -> np.ndarray:
    """A per-follower record (K, ...) as (K, width) floats (the norm when width exceeds
    ``MAX_COMPONENTS``)."""
    y = np.asarray(arr, dtype=float).reshape(len(arr), -1)
    return np.linalg.norm(y, axis=1, keepdims=True) if width > MAX_COMPONENTS else y


def entity_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def series_path(name: str, swarm: bool, width: int) -> str:
    """``plots/{name}`` (then ``/{i}`` per follower), or in a swarm one entity
    ``plots/{name}_norm`` (``plots/{name}`` for a scalar)."""
    base = f"plots/{entity_name(name)}"
    return base + "_norm" if swarm and width > 1 else base


def component_names(i: int, width: int) -> list[str]:
    if width == 1 or width > MAX_COMPONENTS:
        return [f"{i}"]
    if width <= 3:
        return [f"{i} {AXES[c]}" for c in range(width)]
    return [f"{i}[{c}]" for c in range(width)]


def component_colors(rgb: np.ndarray, width: int) -> list[np.ndarray]:
    """The follower's colour, darker for each further component (1, 0.7, 0.4 for three)."""
    m = 1 if width > MAX_COMPONENTS else width
    return [(rgb * (1.0 - 0.6 * c / (m - 1) if m > 1 else 1.0)).astype(np.uint8) for c in range(m)]


def plot_views(scenario, n: int, plots: dict[str, int]) -> list[tuple[str, str]]:
    """The blueprint's time-series views (origin, title) for ``plots``."""
    if paper_law(scenario):
        return PAPER_SWARM_VIEWS if swarm_mode(n) else PAPER_VIEWS
    swarm = swarm_mode(n)
    views = [(series_path(name, swarm, w), name if not (swarm and w > 1) else f"||{name}||")
             for name, w in plots.items()]
    last = ("plots/broadcasts_per_tick", "broadcasts per tick") if swarm else \
        ("plots/trigger_interval", "trigger interval (s)")
    return views + [last]


# ----------------------------------------------------------------------------- shapes

def _palette(n: int) -> np.ndarray:
    """(n, 3) uint8 colours, matplotlib's tab10 for up to 10 followers, then a hue wheel."""
    tab10 = np.array([[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
                      [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]],
                     dtype=np.uint8)
    if n <= 10:
        return tab10[:n]
    return np.array([[int(255 * c) for c in colorsys.hsv_to_rgb(i / n, 0.75, 0.95)] for i in range(n)],
                    dtype=np.uint8)


def _rgba(rgb: np.ndarray, alpha: float) -> np.ndarray:
    out = np.empty(rgb.shape[:-1] + (4,), dtype=np.uint8)
    out[..., :3] = rgb
    out[..., 3] = int(round(255 * alpha))
    return out


def _time(ticks: np.ndarray, tick: float) -> rr.TimeColumn:
    """``sim_time`` from integer sample indices: an integer number of nanoseconds each."""
    tick_ns = int(round(tick * 1e9))
    return rr.TimeColumn(TIMELINE, duration=np.asarray(ticks, dtype=np.int64) * tick_ns * np.timedelta64(1, "ns"))


def _geometry_samples(k_total: int, stride: int) -> np.ndarray:
    idx = np.arange(0, k_total, max(1, int(stride)))
    if idx[-1] != k_total - 1:
        idx = np.append(idx, k_total - 1)
    return idx


def _trails(positions: np.ndarray, window: int, segments: int) -> np.ndarray:
    """(S, 3) positions -> (S, segments, L + 1, 3): for each sample the last ``window``
    steps as ``segments`` consecutive strips, oldest first (the start is held at sample 0)."""
    seg = max(1, window // segments)
    window = seg * segments
    padded = np.concatenate([np.repeat(positions[:1], window, axis=0), positions], axis=0)
    win = np.lib.stride_tricks.sliding_window_view(padded, window + 1, axis=0)   # (S, 3, W+1)
    win = np.moveaxis(win, -1, 1)                                                  # (S, W+1, 3)
    strips = [win[:, q * seg: q * seg + seg + 1] for q in range(segments)]
    return np.ascontiguousarray(np.stack(strips, axis=1), dtype=np.float32)


def _fade(rgb: np.ndarray, segments: int) -> np.ndarray:
    """(segments, 4) colours from faint (oldest) to full (newest)."""
    out = []
    for q in range(segments):
        w = (q + 1) / segments
        mixed = (w * rgb.astype(float) + (1 - w) * 90.0).astype(np.uint8)
        out.append(_rgba(mixed, 0.25 + 0.75 * w))
    return np.stack(out)


def _arrow_rows(send_ticks: np.ndarray, senders: np.ndarray, scenario,
                x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Arrows for the broadcasts (``send_ticks`` are sample indices k + 1, sorted, with
    their ``senders``): one row per distinct sample, each arrow from the sender to a
    listener, and an empty row at the next sample when nothing is sent then, so an arrow
    shows at the tick it was sent only. Returns (row samples, row lengths, origins,
    vectors, sender of each arrow)."""
    fan = [np.asarray(listeners(scenario.adjacency, j), dtype=np.int64) for j in range(scenario.n_followers)]
    n_arrows = np.array([len(fan[j]) for j in senders], dtype=np.int64)
    src = np.repeat(senders, n_arrows)
    at = np.repeat(send_ticks, n_arrows)
    dst = np.concatenate([fan[j] for j in senders]) if len(senders) else np.zeros(0, np.int64)
    origins = x[at, src]
    vectors = x[at, dst] - origins
    rows, start = np.unique(send_ticks, return_index=True)
    per_row = np.add.reduceat(n_arrows, start) if len(start) else np.zeros(0, np.int64)
    clear = np.setdiff1d(rows + 1, rows)
    clear = clear[clear < x.shape[0]]
    all_rows = np.concatenate([rows, clear])
    lengths = np.concatenate([per_row, np.zeros(len(clear), np.int64)])
    order = np.argsort(all_rows, kind="stable")
    # arrows are grouped by row already (sorted by send tick); empty rows add none
    return all_rows[order], lengths[order], origins.astype(np.float32), vectors.astype(np.float32), src
