"""Figures 2-7 of the paper, redrawn from a run (matplotlib Agg, PNG); any law's series too.

``write_figures`` draws the paper's figures when the result holds the paper law's series
(``PAPER_SERIES``), and otherwise each series against time per follower and the broadcasts.
``prewarm()`` starts a figure worker while the engine runs, when a core is idle. Each figure
is then a job for the worker's drawing loops, the longest first (``job_cost``).
``start_figures`` hands the jobs over and returns; ``wait()`` collects the paths. Without a
worker the figures are drawn in this process. Units and figures: docs/studies.md.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from zenform.agents.formation import polygon_order
from zenform.agents.leader import leader_trajectory
from zenform.runtime.figures import pool as figure_pool
from zenform.runtime.figures.layout import SeriesSpec, Timing, paper_specs, transient_end
from zenform.runtime.results.metrics import DEFAULT_TOL, convergence_index, presentation

__all__ = ["write_figures", "start_figures", "prewarm", "fig_comparison", "series_of", "PAPER_SERIES"]

#: the paper law's series; with all of them present the paper's figures are drawn
PAPER_SERIES = ("x", "v", "u", "error", "w_hat", "w")
#: runs shorter than this many samples draw faster here than a worker can start
PREWARM_SAMPLES = 5000
#: the figure functions, by name (a job names its function: see figure_pool)
FIG_PATHS = "zenform.runtime.figures.paths:fig_trajectories"
FIG_SERIES = "zenform.runtime.figures.series:fig_series"
FIG_TRIGGERS = "zenform.runtime.figures.triggers:fig_triggers"


def prewarm(n_samples: int | None = None, *, busy: bool = False, scenario=None, tol: float = DEFAULT_TOL) -> bool:
    """Start the figure workers now (their imports overlap the engine), unless the run is
    short (``n_samples`` below PREWARM_SAMPLES) or no core is idle (the workers' own
    imports would then cost more than they save); True if they were started. ``busy``:
    start them even so (``zenform run``, once its agents are forked: the worker imports
    while they open their sessions and tick, on the CPU the lock-step leaves idle).
    With ``scenario`` (and not ``busy``) the worker also draws each kind of figure once on
    made-up data of the run's shape while the engine runs (``figure_warm``)."""
    if n_samples is not None and n_samples < PREWARM_SAMPLES:
        return False
    if not busy and not spare_core(_load_average(), os.cpu_count() or 1):
        return False
    plan = None
    if scenario is not None and not busy:
        plan = (scenario.n_followers, scenario.time.duration, scenario.time.tick, tol)
    figure_pool.prewarm(plan=plan)
    return True


def spare_core(load: float | None, cpus: int) -> bool:
    """Whether at least one core is idle: ``load`` (the machine's, see ``_load_average``)
    at most ``cpus - 1`` (unknown load: assume so). On a busy machine the workers' own
    imports cost more than they hide (docs/performance.md, "Figures")."""
    return load is None or load <= cpus - 1


#: samples of the run queue (``/proc/loadavg``'s running count), this far apart (s)
RUN_QUEUE_SAMPLES, RUN_QUEUE_GAP = 5, 0.002


def _load_average() -> float | None:
    """The lesser of the 1-minute load average and the processes running right now besides
    this one (median of RUN_QUEUE_SAMPLES): the average lags by a minute, so a command run
    just after another (a benchmark, a script) would see the other's load on a now idle
    machine; the run queue alone is a noisy snapshot, so a machine busy now and for the
    last minute counts as busy."""
    try:
        average = os.getloadavg()[0]
    except (AttributeError, OSError):
        return None
    now = _running_now()
    return average if now is None else min(average, now)


def _running_now() -> float | None:
    import time

    counts = []
    for k in range(RUN_QUEUE_SAMPLES):
        try:
            with open("/proc/loadavg") as f:
                counts.append(int(f.read().split()[3].split("/")[0]) - 1)   # minus this process
        except (OSError, ValueError, IndexError):
            return None
        if k + 1 < RUN_QUEUE_SAMPLES:
            time.sleep(RUN_QUEUE_GAP)
    counts.sort()
    return float(counts[len(counts) // 2])


def series_of(result) -> dict[str, np.ndarray]:
    """The result's named series: ``result.series`` if it has one, else the paper's
    attributes (a SimResult without ``series``)."""
    series = getattr(result, "series", None)
    if isinstance(series, dict):
        return dict(series)
    return {name: getattr(result, name) for name in PAPER_SERIES if getattr(result, name, None) is not None}


def _timing(t: np.ndarray, series: dict, tick: float, tol: float, criterion: str) -> Timing:
    error = series.get("error")
    idx = convergence_index(error, tol) if error is not None and len(error) == len(t) else None
    conv = None if idx is None else float(t[idx])
    return Timing(split=transient_end(float(t[-1]), tick, conv), convergence=conv, tol=tol, criterion=criterion)


class PendingFigures:
    """Figures being drawn; ``wait()`` returns their paths (in ``write_figures`` order)."""

    def __init__(self, jobs: list):
        self._jobs = jobs
        self._batch = figure_pool.submit(jobs, sorted(range(len(jobs)), key=lambda i: -job_cost(jobs[i])))

    def wait(self) -> list[Path]:
        return figure_pool.collect(self._jobs, self._batch)


def job_cost(job) -> float:
    """A figure's drawing time, roughly, in rows of panels of two (Figure 6 counts as three
    rows, Figure 2 as two)."""
    name, args = job
    if name == FIG_SERIES:
        y, spec = args[1], args[2]
        return float(np.shape(y)[2] + (spec.tol is not None))
    return 3.0 if name == FIG_TRIGGERS else 2.0


def start_figures(folder: str | Path, scenario, r, *, tol: float = DEFAULT_TOL) -> PendingFigures:
    """Hand the figures to the workers (``prewarm``) and return at once; without workers
    they are drawn in ``wait()``."""
    return PendingFigures(figure_jobs(folder, scenario, r, tol=tol))


def write_figures(folder: str | Path, scenario, r, *, tol: float = DEFAULT_TOL) -> list[Path]:
    """Figures 2-6 for one run of the paper's law; the generic set for any other law.
    ``tol`` is the metrics' tolerance (the band of Figure 3 and the convergence marker)."""
    return start_figures(folder, scenario, r, tol=tol).wait()


def figure_jobs(folder: str | Path, scenario, r, *, tol: float = DEFAULT_TOL) -> list:
    """One ``("module:function", args)`` per figure, each a function of plain arrays."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    series = series_of(r)
    t = np.asarray(r.t)
    tick = scenario.time.tick
    paper = all(name in series for name in PAPER_SERIES)
    units = presentation(scenario).units
    given = (getattr(r, "info", None) or {}).get("units")
    units = {**units, **given} if isinstance(given, dict) else units
    unit = f" {units['error']}" if units.get("error") else ""
    criterion = f"|e| < {tol:g} m" if paper else f"|error| < {tol:g}{unit}" if "error" in series else ""
    timing = _timing(t, series, tick, tol, criterion)
    if paper:
        jobs = _paper_jobs(folder, scenario, t, series, timing)
    else:
        jobs = _generic_jobs(folder, t, series, timing, units)
    ticks = [np.asarray(k) for k in r.trigger_ticks]
    jobs.append((FIG_TRIGGERS, (ticks, tick, float(t[-1]), folder / "fig6_triggers.png",
                                timing.split, timing.convergence)))
    return jobs


def _paper_jobs(folder: Path, scenario, t, series: dict, timing: Timing) -> list:
    x0, _ = leader_trajectory(scenario.leader, t)
    values = (series["error"], series["w"] - series["w_hat"], series["u"])
    jobs: list = [(FIG_PATHS, (t, np.asarray(series["x"]), x0, polygon_order(scenario), scenario.name,
                                folder / "fig2_trajectories.png", timing.split))]
    jobs += [(FIG_SERIES, (t, np.asarray(y), spec, timing, folder / name))
             for (name, spec), y in zip(paper_specs(timing.tol), values)]
    return jobs


def _generic_jobs(folder: Path, t, series: dict, timing: Timing, units: dict) -> list:
    """A figure per numeric series of a plug-in law, in the units the law declares (none: no unit)."""
    jobs = []
    for name, arr in series.items():
        arr = np.asarray(arr)
        if arr.ndim < 2 or arr.shape[0] != len(t) or not np.issubdtype(arr.dtype, np.number):
            continue
        y = arr.reshape(arr.shape[0], arr.shape[1], -1).astype(float)
        symbol = r"\mathrm{" + name.replace("_", r"\_") + "}"
        if y.shape[2] > 3:
            y = np.linalg.norm(y, axis=2, keepdims=True)
            symbol = rf"\Vert {symbol} \Vert"
        comps = ("",) if y.shape[2] == 1 else tuple(str(c) for c in range(y.shape[2]))
        spec = SeriesSpec(f"Series {name!r} per follower", symbol, str(units.get(name, "")), comps,
                          tol=timing.tol if name == "error" else None)
        jobs.append((FIG_SERIES, (t, y, spec, timing, folder / f"series_{re.sub(r'[^A-Za-z0-9_.-]', '_', name)}.png")))
    return jobs


def fig_comparison(runs: dict, path: str | Path, *, tol: float = DEFAULT_TOL) -> Path:
    """Figure 7: formation-error norm per follower, one line per law, each law's convergence
    (``tol``: the metrics' tolerance) marked (``figures.comparison``)."""
    from zenform.runtime.figures.comparison import fig_comparison_panels  # lazy: matplotlib only where it draws

    return fig_comparison_panels(runs, path, tol)
