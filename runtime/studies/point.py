"""One sweep point: the scenario with the point's values set, run by the reference engine
(or with ``distributed`` the real runtime), as one row of the results table."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from zenform.agents.contract import agent_spec_for
from zenform.agents.errors import DivergenceError, ScenarioError
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.errors import TransportError
from zenform.runtime.launch.launcher import LOCAL_CLOCK, run_distributed
from zenform.runtime.launch.options import Output
from zenform.runtime.lockstep.options import ClockOptions
from zenform.runtime.network import faults
from zenform.runtime.results.code_hash import CodeHashes, code_hashes_for, mismatch
from zenform.runtime.results.metrics import compute_metrics
from zenform.runtime.results.rundir import RunDir
from zenform.runtime.results.traffic_model import clock_plane, default_sync, periodic_baseline
from zenform.runtime.studies import jobs
from zenform.runtime.studies.paper_table import follower_mean
from zenform.runtime.studies.tables import METRIC_COLUMNS, status
from zenform.runtime.wire.protocol import DEFAULT_SYNC

RUNS = "runs"
CHILD_GRACE_S = 5.0     # an isolated point's child: SIGTERM, then this long, then SIGKILL


def late_error(result) -> float:
    """Mean |error| over the late window, the last half of the run (NaN rows of crashed
    followers skipped): the fallback for metrics without ``mean_abs_error_late``."""
    late = np.abs(result.error[len(result.t) // 2:])
    return float(np.nanmean(late)) if np.isfinite(late).any() else float("nan")


def late_window(result) -> list[float]:
    """[t_start, t_end] of ``late_error``'s window."""
    return [float(result.t[len(result.t) // 2]), float(result.t[-1])]


def _reference_point(scenario, tol: float, run_dir: Path | None):
    """(result, metrics) of the reference engine; with ``run_dir`` also a run directory
    (manifest, timeseries, metrics, traffic, faults.npz for a faulted scenario; no figures,
    which would cost a sweep more than its runs: ``zenform sim`` of the point draws them)."""
    if run_dir is None:
        return jobs.simulate_in_memory(scenario, tol)
    rundir = RunDir(run_dir, scenario, "sim")
    try:
        result = run_reference(scenario)
    except DivergenceError as exc:
        rundir.fail(exc)
        raise
    traffic = periodic_baseline(scenario, result.trigger_ticks)
    events = None if scenario.plain else result.fault_events
    if events is not None:               # faults.npz and the fault totals in traffic.json
        traffic |= faults.summary(events, scenario)
    metrics = rundir.finish(result, traffic=traffic, fault_events=events, tol=tol, info=result.info)
    return result, metrics


def _clock_rate(scenario, traffic: dict | None, trigger_ticks=None) -> float:
    """The clock plane's messages per simulated second: measured (a distributed point) or
    what the default clock would send (``traffic_model.clock_plane``, a sim point)."""
    if traffic is not None and isinstance(traffic.get("planes"), dict):
        messages = traffic["planes"]["clock"]["messages"]
    else:
        messages = clock_plane(scenario, default_sync(), trigger_ticks)["messages"]
    return messages / (scenario.n_ticks * float(scenario.time.tick))



def run_point(scenario_path: str, overrides: list[str], point: dict, tol: float,
              distributed: bool = False, run_dir: str | None = None) -> dict:
    """One sweep point, in a worker process (``run_dir``: keep its run directory there)."""
    sets = list(overrides) + [f"{k}={v}" for k, v in point["values"].items()] + [f"seed={point['seed']}"]
    row = {**point["values"], "seed": point["seed"]}
    t0 = time.perf_counter()
    try:
        scenario = load_scenario(scenario_path, sets)
        if distributed:                 # under the clock `zenform run` uses
            run = run_distributed(scenario, clock=ClockOptions(DEFAULT_SYNC, LOCAL_CLOCK.timeouts),
                                  output=Output(None if run_dir is None else Path(run_dir), figures=False, tol=tol))
            result = run.sim_result(scenario)
            metrics = run.metrics if run_dir and run.metrics is not None else compute_metrics(
                result, scenario.time.tick, tol)
            fault_totals = run.traffic
        else:
            result, metrics = _reference_point(scenario, tol, None if run_dir is None else Path(run_dir))
            fault_totals = result.info.get("faults", {})
        if "mean_abs_error_late" not in metrics:          # a metrics.json of before late_window
            metrics = dict(metrics, mean_abs_error_late=late_error(result), late_window=late_window(result))
        metrics = dict(metrics, triggers_per_follower=follower_mean(metrics),
                       state_messages_dropped=fault_totals.get("state_messages_dropped", 0),
                       state_messages_delayed=fault_totals.get("state_messages_delayed", 0),
                       clock_messages_per_second=_clock_rate(scenario, run.traffic if distributed else None,
                                                                             result.trigger_ticks))
        row.update({m: metrics.get(m) for m in METRIC_COLUMNS})
        row["late_window"] = list(metrics["late_window"])
        row["max_refine"] = result.info.get("max_refine")
        row["error"] = ""
    except (DivergenceError, ScenarioError, TransportError) as exc:
        row.update({m: None for m in METRIC_COLUMNS})
        row["late_window"] = None
        row["error"] = str(exc).replace("\n", " ")
    row["status"] = status(row)
    row["run_dir"] = "" if run_dir is None else str(Path(RUNS) / Path(run_dir).name)
    row["wall_s"] = round(time.perf_counter() - t0, 3)
    return row


@dataclass(frozen=True)
class PointTask:
    """Everything a worker needs for one point: ``key`` (the point's key in the table),
    ``code`` (the submitter's ``CodeHashes.as_dict()``: a worker whose code differs refuses
    the point) and ``isolated`` (run the point in a child Python, for workers that may not
    fork processes)."""

    key: str
    scenario_path: str
    overrides: tuple[str, ...]
    point: dict
    tol: float
    distributed: bool = False
    run_dir: str | None = None
    code: dict | None = None
    isolated: bool = False


def failed_row(task: PointTask, error: str, code: dict | None = None) -> dict:
    """The row of a point that never produced one (a refused or lost point, a crash of the
    code around the run): its values, status ``failed`` and the error."""
    row = {**task.point["values"], "seed": task.point["seed"], **{m: None for m in METRIC_COLUMNS},
           "late_window": None, "max_refine": None, "error": error.replace("\n", " ")}
    row.update(status=status(row), run_dir="", wall_s=0.0)
    return keyed(row, task, code if code is not None else task.code)


def keyed(row: dict, task: PointTask, code: dict | None) -> dict:
    """The row with its table key and the hashes of the code that ran it."""
    return {"key": task.key, **row, "code_hash": (code or {}).get("zenform"), "law_hash": (code or {}).get("law")}


@lru_cache(maxsize=8)
def process_code(spec: str) -> CodeHashes:
    """The hashes of the code this process runs for the law ``spec``: taken at its first
    point, as the modules it imported then are the ones it runs (a long-lived worker whose
    files change later still runs the code it loaded)."""
    return code_hashes_for(spec)


def run_task(task: PointTask) -> dict:
    """Run one point (in a child Python when ``isolated``) and return its keyed row; a worker
    whose code differs from the submitter's returns a failed row and runs nothing."""
    if task.isolated:
        return run_in_child(task)
    try:
        mine = process_code(agent_spec_for(load_scenario(task.scenario_path, list(task.overrides))))
    except ScenarioError as exc:
        return failed_row(task, str(exc))
    theirs = CodeHashes.from_dict(task.code)
    why = None if theirs is None else mismatch(theirs, mine, me="the submitter", them=f"worker {socket.gethostname()}")
    if why is not None:
        return failed_row(task, why, mine.as_dict())
    row = run_point(task.scenario_path, list(task.overrides), task.point, task.tol, task.distributed, task.run_dir)
    return keyed(row, task, mine.as_dict())

#: the module a child Python runs for an isolated point
CHILD_MODULE = "zenform.runtime.studies.point_main"


def task_from_json(text: str) -> PointTask:
    """The task ``run_in_child`` hands its child on stdin."""
    data: dict[str, Any] = json.loads(text)
    data["overrides"] = tuple(data["overrides"])
    return PointTask(**data)


def run_in_child(task: PointTask) -> dict:
    """``run_task`` in a child Python (``python -m zenform.runtime.studies.point_main``): a
    Dask worker is a daemonic process, which multiprocessing refuses children, and a child
    of its own gives the point's router, coordinator and followers nothing shared with
    another point on the same machine. The child dies with this process; a child that
    fails gives a failed row with its last line of stderr."""
    child = subprocess.Popen([sys.executable, "-m", CHILD_MODULE], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = child.communicate(json.dumps(asdict(replace(task, isolated=False))))
    except BaseException:
        child.terminate()
        try:
            child.wait(CHILD_GRACE_S)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        raise
    lines = out.strip().splitlines()
    if child.returncode != 0 or not lines:
        said = (err.strip().splitlines() or ["no output"])[-1]
        return failed_row(task, f"the point's process exited with status {child.returncode}: {said}")
    return json.loads(lines[-1])
