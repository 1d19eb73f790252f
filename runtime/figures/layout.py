"""What the figures show, decided without matplotlib: time windows, decimation, axis scales.

Pure functions of arrays, so each choice the figures make (where the transient panel ends,
how a 30,001-sample series is reduced to a few hundred pixel columns, when an axis turns
symlog and what the figure then says about the peak) is testable on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: a series with more samples than this many per pixel column is drawn as an envelope
SAMPLES_PER_COLUMN = 2
#: the transient panel spans this many convergence times (rounded up to a nice number)
TRANSIENT_SPAN = 2.0
#: a spike this many times above the panel's 99th percentile turns the axis symlog
SPIKE_FACTOR = 20.0
#: the symlog axis' linear part spans this many decades' height
SYMLOG_LINSCALE = 2.0
#: broadcasts shown tick by tick in each raster window of Figure 6
RASTER_TICKS = 200
#: a line that sweeps the panel's full height more often than once per this many pixel
#: columns paints a solid block: the panel then shows its envelope instead (``is_dense``)
DENSE_COLUMNS_PER_SWEEP = 8
#: the per-follower range strip: the inner bar spans these percentiles of the samples
RANGE_PERCENTILES = (5.0, 95.0)


@dataclass(frozen=True)
class SeriesSpec:
    """How one series is labelled: ``symbol`` in mathtext without $ (``e``, ``u``), its
    ``unit``, the names of its components (rows) and, if set, the tolerance band."""

    title: str
    symbol: str
    unit: str
    components: tuple[str, ...]
    tol: float | None = None


@dataclass(frozen=True)
class Timing:
    """Where the panels split and where the run converged (None: it did not)."""

    split: float
    convergence: float | None
    tol: float
    #: what converging means, for the legend ("|e| < 0.01 m"); empty: no error series
    criterion: str = ""


def paper_specs(tol: float) -> tuple[tuple[str, SeriesSpec], ...]:
    """Figures 3-5: (file name, how the series is labelled) for e, W - W_hat and u."""
    xyz = ("x", "y", "z")
    return (
        ("fig3_errors.png", SeriesSpec(r"Formation errors $e_i = x_i - x_0 - \sigma_i$", "e", "m", xyz, tol=tol)),
        ("fig4_disturbance_errors.png",
         SeriesSpec(r"Lumped-disturbance estimation errors $\tilde{W}_i = W_i - \hat{W}_i$", r"\tilde{W}",
                    "m/s²", xyz)),
        ("fig5_control.png", SeriesSpec("Control inputs $u_i$", "u", "N", xyz)),
    )


def nice_ceil(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 times a power of ten that is >= x (x > 0)."""
    if not x > 0 or not math.isfinite(x):
        raise ValueError(f"nice_ceil needs a positive finite number, got {x!r}")
    exp = math.floor(math.log10(x))
    for step in (1.0, 2.0, 2.5, 5.0, 10.0):
        value = step * 10.0 ** exp
        if value >= x * (1 - 1e-12):
            return value
    return 10.0 ** (exp + 1)  # pragma: no cover - the loop reaches 10


def transient_end(duration: float, tick: float, convergence_time: float | None) -> float:
    """Where the transient panel ends and the settled one starts.

    TRANSIENT_SPAN convergence times, rounded up to a nice number, so the settled panel
    shows only samples inside the tolerance (convergence_index: they stay below it);
    without convergence a tenth of the run. At least 20 ticks, at most half the run.
    """
    if convergence_time is not None:
        span = TRANSIENT_SPAN * max(convergence_time, tick)
    else:
        span = duration / 10
    end = nice_ceil(max(span, 20 * tick))
    return float(min(end, duration / 2))


@dataclass(frozen=True)
class Envelope:
    """A series reduced to columns: ``t`` (C,), per column ``lo``, ``hi``, ``mean`` (C, ...)."""

    t: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    mean: np.ndarray
    decimated: bool


def envelope(t: np.ndarray, y: np.ndarray, columns: int) -> Envelope:
    """Min, max and mean of ``y`` (K, ...) over ``columns`` consecutive runs of samples.

    Drawing ``lo``-``hi`` as a band paints the pixels the full-resolution line would
    (every sample is inside its column's band), from about ``columns`` points instead of
    K. A follower's NaN samples (after it crashed) are ignored; an all-NaN column is NaN.
    With at most SAMPLES_PER_COLUMN * columns samples the series comes back unchanged.
    """
    t = np.asarray(t)
    y = np.asarray(y, dtype=float)
    if len(t) <= SAMPLES_PER_COLUMN * columns:
        return Envelope(t, y, y, y, decimated=False)
    starts = np.unique(np.linspace(0, len(t), columns + 1).astype(np.int64)[:-1])
    lo = np.fmin.reduceat(y, starts, axis=0)
    hi = np.fmax.reduceat(y, starts, axis=0)
    finite = np.isfinite(y)
    counts = np.add.reduceat(finite, starts, axis=0)
    sums = np.add.reduceat(np.where(finite, y, 0.0), starts, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    ends = np.append(starts[1:], len(t)) - 1
    centre = 0.5 * (t[starts] + t[ends])
    return Envelope(centre, lo, hi, mean, decimated=True)


def symlog_values(y: np.ndarray, linthresh: float | None) -> np.ndarray:
    """``y`` as a symlog axis spaces it (linear within ``linthresh``, log beyond); None: unchanged."""
    y = np.asarray(y, dtype=float)
    if linthresh is None:
        return y
    return np.sign(y) * np.log10(1.0 + np.abs(y) / linthresh)


def is_dense(y: np.ndarray, columns: int, linthresh: float | None = None) -> bool:
    """Whether drawing ``y`` (K, N) sample by sample fills the panel: some follower's line
    travels the panel's full height more than ``columns / DENSE_COLUMNS_PER_SWEEP`` times
    (a chattering input). Measured on the axis' scale (symlog with ``linthresh``); NaN
    samples (a crashed follower) are left out."""
    v = symlog_values(y, linthresh).reshape(len(y), -1)
    finite = v[np.isfinite(v)]
    if len(v) < 2 or finite.size == 0:
        return False
    span = float(finite.max() - finite.min())
    if not span > 0:
        return False
    travel = np.nansum(np.abs(np.diff(v, axis=0)), axis=0)
    return bool(travel.max() / span > columns / DENSE_COLUMNS_PER_SWEEP)


@dataclass(frozen=True)
class Ranges:
    """Per follower, over a panel's samples: ``lo``, ``hi`` (min, max) and the
    RANGE_PERCENTILES ``inner_lo``, ``inner_hi`` (N,); NaN for a follower with no sample."""

    lo: np.ndarray
    hi: np.ndarray
    inner_lo: np.ndarray
    inner_hi: np.ndarray


def follower_ranges(y: np.ndarray) -> Ranges:
    """Each follower's spread over ``y`` (K, N): whose spread is whose, beside a band of all."""
    y = np.asarray(y, dtype=float).reshape(len(y), -1)
    out = np.full((4, y.shape[1]), np.nan)
    for i in range(y.shape[1]):
        col = y[:, i][np.isfinite(y[:, i])]
        if col.size:
            out[:, i] = (col.min(), col.max(), *np.percentile(col, RANGE_PERCENTILES))
    return Ranges(*out)


@dataclass(frozen=True)
class AxisChoice:
    """How one panel's y axis is drawn: ``scale`` "linear" or "symlog" (linear within
    ±``linthresh``, labelled at ``ticks``), and ``note``, the sentence the figure prints
    about the peak when the axis is not linear."""

    scale: str
    linthresh: float | None = None
    ticks: tuple[float, ...] = ()
    note: str | None = None


def axis_choice(t: np.ndarray, y: np.ndarray, settled: np.ndarray | None = None,
                symbol: str = "y", unit: str = "") -> AxisChoice:
    """Linear, unless a spike dwarfs the rest (the input's 2.6e6 N at t = 0): then symlog,
    linear up to the power of ten above the settled signal's range, and a note naming the
    peak and its time.

    A spike is a peak |y| above SPIKE_FACTOR times the panel's 99th percentile of |y|.
    """
    flat = np.abs(np.asarray(y, dtype=float)).reshape(len(y), -1)
    finite = flat[np.isfinite(flat)]
    if finite.size == 0:
        return AxisChoice("linear")
    peak = float(finite.max())
    typical = float(np.percentile(finite, 99))
    if not peak > SPIKE_FACTOR * max(typical, np.finfo(float).tiny):
        return AxisChoice("linear")
    ref = np.abs(np.asarray(settled if settled is not None and np.size(settled) else y, dtype=float))
    ref = ref[np.isfinite(ref)]
    level = float(np.percentile(ref, 99)) if ref.size else typical
    low = math.ceil(math.log10(max(level, typical / 10, 1e-300)))
    high = math.ceil(math.log10(peak))
    step = max(1, math.ceil((high - low) / 3))
    decades = [10.0 ** k for k in range(low, high + 1, step)]
    row = int(np.argmax(np.where(np.isfinite(flat), flat, -np.inf).max(axis=1)))
    unit_s = f" {unit}" if unit else ""
    note = (f"symlog axis, linear within ±{10.0 ** low:g}{unit_s}\n"
            f"peak |{symbol}| = {peak:.3g}{unit_s} at t = {float(t[row]):.3f} s")
    return AxisChoice("symlog", linthresh=10.0 ** low,
                      ticks=tuple([-d for d in reversed(decades)] + [0.0] + decades), note=note)


def raster_windows(duration: float, tick: float, settle: float) -> list[tuple[float, float]]:
    """Figure 6's raster windows: the first RASTER_TICKS ticks, and as many from the middle
    of the settled part (after ``settle``), where single broadcasts are a few pixels apart;
    in a short run, the first and the second half."""
    width = min(RASTER_TICKS * tick, duration / 2)
    start = max(settle, (settle + duration - width) / 2)
    start = min(max(round(start / tick) * tick, width), duration - width)
    return [(0.0, float(width)), (float(start), float(start + width))]


def broadcast_rate(trigger_ticks: np.ndarray, n_ticks: int, tick: float,
                   ticks_per_bin: int) -> tuple[np.ndarray, np.ndarray]:
    """Broadcasts per second over consecutive bins of ticks (a broadcast at the end of tick
    k counts in tick k's bin; the last bin may be shorter): (bin edges in s (B+1,), rate (B,))."""
    ticks_per_bin = max(1, int(ticks_per_bin))
    n_bins = max(1, -(-int(n_ticks) // ticks_per_bin))
    counts = np.bincount(np.asarray(trigger_ticks, dtype=np.int64) // ticks_per_bin, minlength=n_bins)[:n_bins]
    edges_ticks = np.minimum(np.arange(n_bins + 1) * ticks_per_bin, n_ticks)
    return edges_ticks * tick, counts / (np.diff(edges_ticks) * tick)


#: Figure 6's intervals per tick up to this many ticks (the last bar: this many or more)
MAX_INTERVAL_BARS = 12
#: the share of intervals the per-tick bars must hold, else the bins are logarithmic
INTERVAL_SHARE = 0.95
#: logarithmic interval bins, about this many
LOG_INTERVAL_BINS = 16
#: the rate panel's bins hold about this many broadcasts of one follower each, at least
RATE_COUNTS_PER_BIN = 5


def interval_bins(gaps: list[np.ndarray]) -> np.ndarray | None:
    """How Figure 6 bins the intervals between broadcasts (in ticks): None for one bar per
    tick up to MAX_INTERVAL_BARS (when they hold INTERVAL_SHARE of the intervals, as in the
    paper's run); else LOG_INTERVAL_BINS logarithmic bin edges from the shortest to the
    longest interval."""
    pooled = np.concatenate([np.asarray(g, dtype=float) for g in gaps]) if gaps else np.zeros(0)
    if pooled.size == 0 or np.mean(pooled < MAX_INTERVAL_BARS) >= INTERVAL_SHARE:
        return None
    lo, hi = float(pooled.min()), float(pooled.max())
    return np.geomspace(max(lo, 1.0) * 0.999, max(hi, lo + 1.0) * 1.001, LOG_INTERVAL_BINS + 1)


def rate_bin_ticks(duration: float, tick: float, mean_interval: float | None, bins: int) -> int:
    """Ticks per bin of the rate panel: about ``bins`` bins over the run, wider when a
    follower broadcasts so rarely that a bin would hold fewer than RATE_COUNTS_PER_BIN of
    its broadcasts (``mean_interval`` in s), and at least 10 ticks."""
    width = duration / bins
    if mean_interval is not None and mean_interval > 0:
        width = max(width, RATE_COUNTS_PER_BIN * mean_interval)
    width = min(nice_ceil(width), duration)
    return max(10, int(round(width / tick)))


def thinned_indices(n: int, full_until: int, budget: int) -> np.ndarray:
    """Sample indices: every one before ``full_until``, then evenly strided so that at most
    about ``budget`` follow, the last sample always kept (for smooth trajectories)."""
    full_until = max(0, min(n, full_until))
    stride = max(1, -(-(n - full_until) // max(1, budget)))
    idx = np.concatenate([np.arange(full_until), np.arange(full_until, n, stride)])
    if n and idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx
