"""Two run directories compared: which arrays and metrics differ, by how much, from which tick.

The arrays are those of ``timeseries.npz`` (``SimResult.arrays()``), time along the first axis:
row k is the state at t = k * tick. The triggers (``trigger_agent``, ``trigger_tick``) are
compared as each follower's list of trigger ticks, so a run whose follower 2 broadcast once more
at tick 57 reports "follower 2, trigger #3: tick 57 in A, none in B" rather than every later entry.
Identical means every array equal (``np.array_equal`` with NaN equal to NaN) and every metric
equal; ``tol`` > 0 allows that much absolute difference on floats.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TypeGuard

import numpy as np

from zenform.runtime.results.code_hash import CodeHashes, short
from zenform.runtime.results.rundir import RunDirError, is_partial, load_manifest_and_result, partial_summary
from zenform.runtime.results.show import read_json, read_manifest

TRIGGER_ARRAYS = ("trigger_agent", "trigger_tick")


@dataclass(frozen=True)
class ArrayDiff:
    """One array of both runs. ``first_tick``: the first row (time index) where they differ."""

    name: str
    shape_a: tuple | None
    shape_b: tuple | None
    n_differ: int = 0
    max_abs: float | None = None
    first_tick: int | None = None
    note: str = ""

    @property
    def equal(self) -> bool:
        return self.shape_a == self.shape_b and self.n_differ == 0 and not self.note


@dataclass(frozen=True)
class TriggerDiff:
    """A follower's first differing trigger: its index in the list and its tick in each run."""

    follower: int
    index: int
    tick_a: int | None
    tick_b: int | None
    count_a: int
    count_b: int

    @property
    def first_tick(self) -> int:
        return min(k for k in (self.tick_a, self.tick_b) if k is not None)


@dataclass(frozen=True)
class MetricDiff:
    key: str
    a: object
    b: object
    abs_diff: float | None


@dataclass(frozen=True)
class RunDiff:
    a: Path
    b: Path
    engines: tuple
    arrays: tuple[ArrayDiff, ...]
    triggers: tuple[TriggerDiff, ...]
    metrics: tuple[MetricDiff, ...]
    n_metrics: int
    tol: float
    tick: float | None = None          # run A's tick (s): row k is t = k * tick
    code: tuple[str, ...] = ()         # how the code the two runs ran differs (``code_notes``)

    @property
    def identical(self) -> bool:
        return all(d.equal for d in self.arrays) and not self.triggers and not self.metrics


# ----------------------------------------------------------------------------- arrays

def differing(a: np.ndarray, b: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Boolean mask of the entries that differ (same shapes); NaN equals NaN, floats within ``tol``."""
    if a.dtype.kind not in "fc" and b.dtype.kind not in "fc":
        return a != b
    a, b = a.astype(np.float64, copy=False), b.astype(np.float64, copy=False)
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    if tol > 0:
        with np.errstate(invalid="ignore"):
            same |= np.abs(a - b) <= tol
    return ~same


def _max_abs(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float | None:
    if not mask.any():
        return None
    with np.errstate(invalid="ignore", over="ignore"):
        d = np.abs(a[mask].astype(np.float64) - b[mask].astype(np.float64))
    return float(np.nanmax(d)) if not np.all(np.isnan(d)) else float("nan")


def compare_array(name: str, a: np.ndarray | None, b: np.ndarray | None, tol: float = 0.0) -> ArrayDiff:
    """Shapes, differing entries, the largest |a - b| and the first differing row."""
    if a is None or b is None:
        return ArrayDiff(name, None if a is None else a.shape, None if b is None else b.shape,
                         note=f"only in {'B' if a is None else 'A'}")
    if a.ndim == 0 or b.ndim == 0 or a.shape[1:] != b.shape[1:]:
        return ArrayDiff(name, a.shape, b.shape, note="shapes differ")
    k = min(len(a), len(b))                 # a longer run: compare the common stretch of time
    mask = differing(a[:k], b[:k], tol)
    rows = mask.reshape(k, -1).any(axis=1) if k else np.zeros(0, dtype=bool)
    first = int(np.argmax(rows)) if rows.any() else (k if len(a) != len(b) else None)
    note = f"lengths differ ({len(a)} and {len(b)} rows)" if len(a) != len(b) else ""
    return ArrayDiff(name, a.shape, b.shape, n_differ=int(mask.sum()), max_abs=_max_abs(a[:k], b[:k], mask),
                     first_tick=first, note=note)


def first_trigger_difference(follower: int, a: np.ndarray, b: np.ndarray) -> TriggerDiff | None:
    """Where two trigger-tick lists part: the first index at which they differ (or one ends)."""
    k = min(len(a), len(b))
    diff = np.nonzero(a[:k] != b[:k])[0]
    if len(diff):
        j = int(diff[0])
    elif len(a) != len(b):
        j = k
    else:
        return None
    tick = lambda ticks: int(ticks[j]) if j < len(ticks) else None   # noqa: E731
    return TriggerDiff(follower, j, tick(a), tick(b), len(a), len(b))


def compare_triggers(a: list[np.ndarray], b: list[np.ndarray]) -> tuple[ArrayDiff, tuple[TriggerDiff, ...]]:
    """Per-follower trigger lists; the summary row counts the (follower, tick) events in one run only."""
    n = max(len(a), len(b))
    empty = np.zeros(0, dtype=np.int64)
    found = [first_trigger_difference(i, a[i] if i < len(a) else empty, b[i] if i < len(b) else empty)
             for i in range(n)]
    per = tuple(d for d in found if d is not None)
    events = lambda lists: {(i, int(k)) for i, ks in enumerate(lists) for k in ks}   # noqa: E731
    only = events(a) ^ events(b)
    count = lambda lists: (sum(len(k) for k in lists),)                               # noqa: E731
    summary = ArrayDiff("triggers", count(a), count(b), n_differ=len(only),
                        first_tick=min((d.first_tick for d in per), default=None),
                        note="" if len(a) == len(b) else f"{len(a)} and {len(b)} followers")
    return summary, per


# ----------------------------------------------------------------------------- metrics

def _metric_equal(a, b, tol: float) -> bool:
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_metric_equal(x, y, tol) for x, y in zip(a, b))
    if _number(a) and _number(b):
        return a == b or (a != a and b != b) or abs(a - b) <= tol
    return a == b


def _number(v) -> TypeGuard[int | float]:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def compare_metrics(a: dict, b: dict, tol: float = 0.0) -> tuple[MetricDiff, ...]:
    """The metrics whose values differ (a key missing on one side differs)."""
    out = []
    for key in dict.fromkeys([*a, *b]):
        va, vb = a.get(key), b.get(key)
        if key in a and key in b and _metric_equal(va, vb, tol):
            continue
        out.append(MetricDiff(key, va, vb, abs(va - vb) if _number(va) and _number(vb) else None))
    return tuple(out)


# ----------------------------------------------------------------------------- code

def code_notes(manifest_a: dict, manifest_b: dict) -> tuple[str, ...]:
    """How the code two runs ran differs (their manifests' ``code``), one line each; () when
    the same. A run without hashes (written before they were recorded) is named."""
    a, b = CodeHashes.from_dict(manifest_a.get("code")), CodeHashes.from_dict(manifest_b.get("code"))
    if a is None or b is None:
        missing = " and ".join(side for side, c in (("A", a), ("B", b)) if c is None)
        return (f"run {missing} recorded no code hashes: whether the code differs is unknown",)
    out = []
    if a.zenform != b.zenform:
        out.append(f"different zenform code: sha256 {short(a.zenform)} in A, {short(b.zenform)} in B")
    if a.law_module != b.law_module:
        out.append(f"different laws: module {a.law_module} in A, {b.law_module} in B")
    elif a.law != b.law and a.law_source != "zenform":
        out.append(f"different code of the law {a.law_module}: sha256 {short(a.law)} in A, {short(b.law)} in B")
    return tuple(out)


# ----------------------------------------------------------------------------- two directories

def _load(run_dir: Path):
    manifest = read_manifest(run_dir)
    if not (run_dir / "timeseries.npz").exists() and not is_partial(run_dir, manifest):
        state = "the run is incomplete" if not manifest.get("complete") else "the directory has none"
        raise RunDirError(f"{run_dir}: no timeseries.npz ({state})")
    try:
        _, result = load_manifest_and_result(run_dir)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise RunDirError(f"{run_dir}: unreadable timeseries.npz ({type(exc).__name__}: {exc})") from None
    metrics = read_json(run_dir / "metrics.json")
    return manifest, result, metrics if isinstance(metrics, dict) else {}


def diff_runs(a: str | Path, b: str | Path, *, tol: float = 0.0) -> RunDiff:
    """Compare two run directories; RunDirError if either is not one with a timeseries.npz."""
    if tol < 0 or tol != tol:
        raise RunDirError(f"--tol = {tol} must be >= 0")
    a, b = Path(a), Path(b)
    (ma, ra, xa), (mb, rb, xb) = _load(a), _load(b)
    arrays_a = {k: v for k, v in ra.arrays().items() if k not in TRIGGER_ARRAYS}
    arrays_b = {k: v for k, v in rb.arrays().items() if k not in TRIGGER_ARRAYS}
    arrays = [compare_array(k, arrays_a.get(k), arrays_b.get(k), tol) for k in dict.fromkeys([*arrays_a, *arrays_b])]
    summary, per = compare_triggers(ra.trigger_ticks, rb.trigger_ticks)
    engines = tuple(f"{m.get('engine')}, partial record {partial_summary(m)}" if partial_summary(m) else m.get("engine")
                    for m in (ma, mb))
    return RunDiff(a=a, b=b, engines=engines, arrays=tuple(arrays) + (summary,),
                   triggers=per, metrics=compare_metrics(xa, xb, tol), n_metrics=len({*xa, *xb}), tol=tol,
                   tick=((ma.get("scenario") or {}).get("time") or {}).get("tick"), code=code_notes(ma, mb))
