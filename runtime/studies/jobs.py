"""Jobs the CLI runs: each takes keyword arguments and returns plain data."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from zenform.agents.contract import checked_agent_class
from zenform.agents.errors import DivergenceError
from zenform.agents.scenario import Scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.errors import LawError
from zenform.runtime.figures.draw import prewarm, start_figures
from zenform.runtime.network import faults
from zenform.runtime.results.metrics import DEFAULT_TOL, compute_metrics
from zenform.runtime.results.rundir import PartialRecord, RunDir, default_run_dir
from zenform.runtime.results.traffic_model import periodic_baseline


def simulate_to_dir(*, scenario: Scenario, out: str | Path | None = None, tol: float = DEFAULT_TOL,
                    figures: bool = True, overwrite: bool = False,
                    progress: Callable[[int, int, int], None] | None = None,
                    status: Callable[[str], None] | None = None) -> tuple[Path, dict]:
    """Run the in-process reference engine into the run directory ``out`` (None:
    ``runs/<name>-sim-<time>``); return (path, metrics). A faulted run also gets
    ``faults.npz`` and the fault totals in ``traffic.json``. ``status`` gets the engine's
    start-up line ("compiling the kernel (once)"). A law that raises (``LawError``) leaves
    the error in the manifest, its traceback in ``error.txt`` and the record so far in
    ``partial.npz``, as a distributed run does."""
    checked_agent_class(scenario)         # a bad law (AgentContractError) writes no directory
    path = Path(out) if out is not None else default_run_dir(scenario, "sim")
    run = RunDir(path, scenario, "sim", overwrite=overwrite)
    if figures:                       # figure workers import matplotlib while the engine runs
        prewarm(scenario.n_ticks + 1, scenario=scenario, tol=tol)
    try:
        result = run_reference(scenario, progress=progress, status=status)
    except LawError as exc:           # the error, error.txt and the record so far, as a distributed run keeps them
        run.fail(exc)
        if isinstance(exc.partial, PartialRecord):
            run.write_partial(exc.partial)
        raise
    except (DivergenceError, KeyboardInterrupt) as exc:
        run.fail(exc)
        raise
    drawing = start_figures(run.figures_dir, scenario, result, tol=tol) if figures else None  # while the rest is saved
    traffic = periodic_baseline(scenario, result.trigger_ticks)
    events = getattr(result, "fault_events", None)
    if events is not None:               # faults.npz and the fault totals in traffic.json
        traffic |= faults.summary(events, scenario)
    metrics = run.finish(result, traffic=traffic, fault_events=events, tol=tol, drawing=drawing, info=result.info)
    return path, metrics


def simulate_in_memory(scenario: Scenario, tol: float = DEFAULT_TOL):
    """Reference run without a directory: (result, metrics)."""
    result = run_reference(scenario)
    return result, compute_metrics(result, scenario.time.tick, tol)
