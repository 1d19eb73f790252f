"""The metrics of a run (Table 4's rows, defined here since the paper does not)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from zenform.agents.contract import agent_class_for, law_title, law_units
from zenform.agents.errors import ScenarioError
from zenform.runtime.results.result import SimResult

DEFAULT_TOL = 0.01


@dataclass(frozen=True)
class Presentation:
    """How a run's results read, as its law declares (``contract.PRESENTATION``): the unit of
    each series (none declared: no unit) and the law's title (None: no subtitle)."""

    units: dict[str, str] = field(default_factory=dict)
    title: str | None = None

    def unit(self, series: str) -> str:
        """The unit of ``series``, "" if the law declares none."""
        return self.units.get(series, "")

    def suffix(self, series: str) -> str:
        """`` (UNIT)`` after a label of ``series``, nothing without a unit."""
        unit = self.unit(series)
        return f" ({unit})" if unit else ""


def presentation(scenario) -> Presentation:
    """What the scenario's law declares of its units and title; nothing if the law cannot be
    imported here (a report read on another machine)."""
    try:
        law = agent_class_for(scenario)
    except (ScenarioError, ImportError):
        return Presentation()
    return Presentation(law_units(law), law_title(law))


def convergence_index(error: np.ndarray, tol: float) -> int | None:
    """First sample after which the largest |error| component of every follower stays
    below ``tol``; None if the run ends above it. A follower's NaN samples (after it
    crashed) do not count: the followers still running decide."""
    flat = np.abs(error).reshape(len(error), -1)
    worst = np.where(np.isnan(flat), -np.inf, flat).max(axis=1)
    above = np.flatnonzero(worst >= tol)
    if len(above) == 0:
        return 0
    if above[-1] == len(worst) - 1:
        return None
    return int(above[-1] + 1)


def trigger_intervals(result: SimResult, tick: float) -> list[np.ndarray]:
    """Per follower, the intervals between consecutive broadcasts, the first measured
    from t = 0 (when the initial state counts as known)."""
    return [np.diff(np.concatenate([[-1], k])) * tick for k in result.trigger_ticks]


def late_window(t: np.ndarray) -> tuple[int, list[float]]:
    """The late-error window: the last half of the run, samples ``len(t) // 2`` to the end;
    returns (first sample, [t_start, t_end])."""
    i0 = len(t) // 2
    return i0, [float(t[i0]), float(t[-1])]


def error_metrics(error: np.ndarray, u: np.ndarray | None, t: np.ndarray, tol: float) -> dict:
    """The convergence figures of an ``error`` series (K, N, ...); ``u`` (the inputs) adds
    the control variance after convergence, None when the law records no ``u``."""
    idx = convergence_index(error, tol)
    out: dict = {"convergence_time": None if idx is None else float(t[idx])}
    if idx is not None:
        post_err = np.abs(error[idx:])
        # nan-aware: a crashed follower's samples after its crash are NaN
        out["mean_abs_error_post"] = float(np.nanmean(post_err))
        out["max_abs_error_post"] = float(np.nanmax(post_err))
        if u is not None:
            post_u = u[idx:]
            # variance over time of each follower's each input component, averaged
            out["control_variance_post"] = float(np.nanmean(np.nanvar(post_u, axis=0))) if len(post_u) > 1 else 0.0
        else:
            out["control_variance_post"] = None
    else:
        out.update(mean_abs_error_post=None, max_abs_error_post=None, control_variance_post=None)
    return out


def compute_metrics(result: SimResult, tick: float, tol: float = DEFAULT_TOL) -> dict:
    """``metrics.json``: see the README's metric definitions. The convergence figures come
    from the ``error`` series; a law without one gets them as None (the same keys, so
    every reader works), beside the traffic figures."""
    error = result.series.get("error")
    out: dict = {"tol": tol}
    idx = None
    if error is not None:
        out.update(error_metrics(error, result.series.get("u"), result.t, tol))
        idx = convergence_index(error, tol)
    else:
        out.update(convergence_time=None, mean_abs_error_post=None, max_abs_error_post=None,
                   control_variance_post=None)
    intervals = trigger_intervals(result, tick)
    pooled = np.concatenate(intervals) if intervals else np.zeros(0)
    counts = [int(len(k)) for k in result.trigger_ticks]
    out["triggers_total"] = int(sum(counts))
    out["triggers_per_agent"] = counts
    out["mean_trigger_interval"] = float(pooled.mean()) if len(pooled) else None
    out["min_trigger_interval"] = float(pooled.min()) if len(pooled) else None
    duration = float(result.t[-1])
    out["broadcasts_per_second"] = out["triggers_total"] / duration if duration > 0 else None
    out["periodic_broadcasts"] = int(result.n_followers * (len(result.t) - 1))
    # broadcasts per follower per tick once settled (1 = periodic broadcasting)
    if idx is not None and idx < len(result.t) - 1:
        late = sum(int(np.sum(k >= idx)) for k in result.trigger_ticks)
        out["broadcasts_per_tick_post"] = late / (result.n_followers * (len(result.t) - 1 - idx))
    else:
        out["broadcasts_per_tick_post"] = None
    final = None if error is None else error[-1]
    out["final_max_abs_error"] = (float(np.nanmax(np.abs(final)))
                                  if final is not None and not np.all(np.isnan(final)) else None)
    i0, window = late_window(result.t)
    out["late_window"] = window
    late_err = None if error is None else np.abs(error[i0:])
    out["mean_abs_error_late"] = (float(np.nanmean(late_err))
                                  if late_err is not None and np.isfinite(late_err).any() else None)
    return out
