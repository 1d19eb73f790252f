"""Parameter sweeps: a grid of ``--set`` overrides times seeds, one task per point.

Each point runs the reference engine in memory, or with ``distributed=True`` the real
runtime, in local processes or on a Dask cluster (``cluster``: ``"local"``, a scheduler
address or a ``distributed.Client``). Every finished point is a row of the Parquet table
``sweep.parquet/`` at once; the same sweep run again runs only the points the table lacks
(an interrupted sweep continues, new grid values run only the new points). A diverging
point becomes a row with its error, never a crash of the sweep. From the table the sweep
derives ``sweep.csv``, ``sweep.md``, ``sweep.json`` and ``sweep.png``, and with
``keep_runs`` one run directory per point under ``runs/``. Each row's ``status`` is
``converged``, ``did not converge`` or ``failed``. docs/sweeps.md, docs/studies.md.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
import shutil
from collections.abc import Callable
from contextlib import closing
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from zenform.agents.contract import agent_spec_for
from zenform.agents.errors import Problem, ScenarioError
from zenform.agents.scenario import load_scenario
from zenform.runtime.results.metrics import presentation
from zenform.runtime.results.rundir import RunDirError
from zenform.runtime.studies import store
from zenform.runtime.studies.cluster import dashboard, dask_rows, open_client
from zenform.runtime.studies.executors import Finished, default_workers, local_rows
from zenform.runtime.studies.point import RUNS, PointTask, late_error, late_window, process_code, run_point
from zenform.runtime.studies.progress import SweepProgress, Tally
from zenform.runtime.studies.tables import (
    CONVERGED,
    FAILED,
    METRIC_COLUMNS,
    NOT_CONVERGED,
    late_header,
    plot_sweep,
    status,
    summarise,
    write_table,
)

__all__ = ["CONVERGED", "FAILED", "METRIC_COLUMNS", "NOT_CONVERGED", "OUTPUTS", "RUNS", "Grid", "SweepOptions",
           "grid_points", "late_error", "late_header", "late_window", "parse_vary", "plot_sweep", "point_dir_name",
           "prepare_folder", "run_point", "run_sweep", "status", "summarise", "write_table"]

#: what a sweep writes into its folder (``prepare_folder`` clears exactly these)
OUTPUTS = ("sweep.csv", "sweep.md", "sweep.json", "sweep.png", "report.html")


def parse_vary(items: list[str]) -> list[tuple[str, list[str]]]:
    """``KEY=V1,V2,...`` (commas inside [...] stay with their value)."""
    out = []
    for item in items:
        key, _, values = item.partition("=")
        parts, depth, cur = [], 0, ""
        for ch in values:
            depth += ch == "["
            depth -= ch == "]"
            if ch == "," and depth == 0:
                parts.append(cur)
                cur = ""
            else:
                cur += ch
        parts.append(cur)
        parts = [p.strip() for p in parts if p.strip()]
        if not key.strip() or not parts:
            raise ScenarioError([Problem("--vary", item, "expected KEY=V1,V2,... with at least one value")],
                                source="sweep")
        out.append((key.strip(), parts))
    return out


def grid_points(vary: list[tuple[str, list[str]]], seeds: int, base_seed: int) -> list[dict]:
    keys = [k for k, _ in vary]
    points = []
    for combo in itertools.product(*[v for _, v in vary]):
        for s in range(seeds):
            points.append({"values": dict(zip(keys, combo)), "seed": base_seed + s})
    return points


def point_dir_name(index: int, point: dict, width: int = 3) -> str:
    """``003-trigger.eps_x=0.05-seed1``: the grid order first, then what was set (characters
    other than letters, digits and ``._=-`` become ``_``)."""
    parts = [f"{k}={v}" for k, v in point["values"].items()] + [f"seed{point['seed']}"]
    return f"{index:0{width}d}-" + re.sub(r"[^A-Za-z0-9._=-]", "_", "-".join(parts))



@dataclass(frozen=True)
class Grid:
    """What a sweep runs: the scenario file ``scenario_path`` with ``overrides`` (``--set``),
    at every combination of ``vary`` (``KEY=V1,V2,...``), ``seeds`` seeds each."""

    scenario_path: str
    overrides: tuple[str, ...] = ()
    vary: tuple[str, ...] = ()
    seeds: int = 1



def sweep_identity(grid: Grid, keys: list[str], tol: float, distributed: bool) -> dict:
    """What a folder's points share, so that a sweep resumes only a sweep of its own: the
    scenario (file name and content), the ``--set`` overrides, the varied keys (not their
    values: new values add points), the tolerance and the engine."""
    path = Path(grid.scenario_path)
    return {"scenario": path.name, "scenario_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "overrides": list(grid.overrides), "keys": keys, "tol": tol,
            "engine": "distributed" if distributed else "reference"}


def prepare_folder(out: Path, *, overwrite: bool, identity: dict | None = None) -> None:
    """Create the sweep folder. A folder whose table has this ``identity`` resumes; one that
    holds another sweep is refused unless ``overwrite``, which removes the old table and
    outputs (a stale report.html included) and the old point run directories."""
    if out.exists() and not out.is_dir():
        raise RunDirError(f"{out} exists and is not a folder")
    held = [name for name in (*OUTPUTS, RUNS, store.TABLE) if (out / name).exists()]
    previous = store.read_identity(out)
    if held and not overwrite and (identity is None or previous != identity):
        mine, theirs = identity or {}, previous or {}
        differ = [k for k in mine if previous is not None and theirs.get(k) != mine.get(k)]
        why = f" of another {', '.join(differ)}" if differ else ""
        raise RunDirError(f"{out} already holds a sweep{why} ({', '.join(held)}); choose another --out "
                          "or pass --overwrite")
    for name in held if overwrite else ():
        _remove(out / name, name)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunDirError(f"cannot create sweep folder {out}: {exc.strerror or exc}") from None


def _remove(target: Path, name: str) -> None:
    """An output, the table's own files, or the run directories (nothing else of the user's)."""
    if name not in (RUNS, store.TABLE):
        target.unlink()
        return
    for item in target.iterdir():
        if name == RUNS and (item / "manifest.json").exists():
            shutil.rmtree(item)
        elif name == store.TABLE and item.is_file() and (item.suffix == ".parquet" or item.name.startswith(("_", "."))):
            item.unlink()
    if not any(target.iterdir()):
        target.rmdir()


@dataclass(frozen=True)
class SweepOptions:
    """How a sweep runs: ``tol`` the convergence tolerance; ``workers`` local processes
    (None: one per core, 1 with ``distributed``); ``distributed`` every point through the
    real runtime; ``keep_runs`` a run directory per point under ``OUT/runs/`` (on a cluster:
    the same path on the worker's file system); ``overwrite`` replace another sweep in the
    folder (else RunDirError); ``retry_failed`` run again the points whose row is failed."""

    tol: float = 0.01
    workers: int | None = None
    distributed: bool = False
    keep_runs: bool = False
    overwrite: bool = False
    retry_failed: bool = False


def validated_spec(grid: Grid):
    """(base scenario, parsed vary): every value must load, before any point runs."""
    base = load_scenario(grid.scenario_path, list(grid.overrides))
    spec = parse_vary(list(grid.vary))
    for key, values in spec:
        for v in values:
            load_scenario(grid.scenario_path, list(grid.overrides) + [f"{key}={v}"])
    return base, spec


def point_tasks(grid: Grid, points: list[dict], out: Path, options: SweepOptions, code: dict) -> list[PointTask]:
    """One task per point, in grid order."""
    width = len(str(len(points) - 1))
    return [PointTask(store.point_key(p), grid.scenario_path, tuple(grid.overrides), p, options.tol,
                      options.distributed, str(out / RUNS / point_dir_name(i, p, width)) if options.keep_runs else None,
                      code) for i, p in enumerate(points)]


def run_sweep(grid: Grid, *, out: str | Path, options: SweepOptions | None = None,
              progress: Callable[[SweepProgress], None] | None = None, cluster: Any = None,
              **fields: Any) -> list[dict]:
    """Run the points of the grid the table lacks, then write the tables and the plot from
    the table; return the grid's rows in grid order. ``cluster``: None (local processes),
    ``"local"``, a scheduler address or a ``distributed.Client``; ``fields``: any of
    ``SweepOptions``' in place of ``options``. Raises RunDirError for a folder holding
    another sweep, ClusterError for a scheduler that cannot be reached or is lost."""
    options = replace(options or SweepOptions(), **fields)
    base, spec = validated_spec(grid)
    keys = [k for k, _ in spec]
    out = Path(out)
    identity = sweep_identity(grid, keys, options.tol, options.distributed)
    prepare_folder(out, overwrite=options.overwrite, identity=identity)
    store.open_table(out, identity)
    code = process_code(agent_spec_for(base)).as_dict()
    tasks = point_tasks(grid, grid_points(spec, grid.seeds, base.seed), out, options, code)
    have = store.read_rows(out)
    todo = [t for t in tasks if t.key not in have or (options.retry_failed and have[t.key]["status"] == FAILED)]
    again = {t.key for t in todo}
    kept = [have[t.key] for t in tasks if t.key in have and t.key not in again]
    tally = Tally(len(tasks), len(kept), sum(r["status"] == FAILED for r in kept))
    try:
        if todo:
            _run(todo, out, keys, options, tally, progress, cluster)
    finally:
        store.compact(out, keys)
    rows = store.read_rows(out)
    rows_in_grid = [rows[t.key] for t in tasks]
    _write_outputs(out, grid, rows_in_grid, keys, options.distributed, presentation(base).suffix("error"))
    return rows_in_grid


def _run(todo: list[PointTask], out: Path, keys: list[str], options: SweepOptions, tally: Tally,
         progress: Callable[[SweepProgress], None] | None, cluster: Any) -> None:
    """Run ``todo`` where ``cluster`` says, each row into the table as it comes."""
    if cluster is None:   # processes spawned from this install: no code to compare, only to record
        local = [replace(t, code=None) for t in todo]
        _drain(local_rows(local, options.workers or default_workers(len(todo), options.distributed)),
               out, keys, tally, progress)
        return
    with open_client(cluster) as client:
        tally.dashboard = dashboard(client)
        isolated = [replace(t, isolated=t.distributed) for t in todo]
        prefix = store.identity_hash(store.read_identity(out) or {})
        _drain(dask_rows(client, isolated, prefix), out, keys, tally, progress)


def _drain(finished: Finished, out: Path, keys: list[str], tally: Tally,
           progress: Callable[[SweepProgress], None] | None) -> None:
    with closing(finished) as rows:        # a Ctrl-C here stops the pool or cancels the tasks
        for row, running in rows:
            if row is not None:
                store.write_row(out, row, keys)
                tally.add(row)
            if progress:
                progress(tally.snapshot(running))


def _write_outputs(out: Path, grid: Grid, rows: list[dict], keys: list[str], distributed: bool,
                   unit: str) -> None:
    """The tables, ``sweep.json`` and the plot from ``rows``; ``unit``: the law's error unit
    as `` (UNIT)`` (``metrics.Presentation.suffix``)."""
    write_table(out, rows, keys, unit)
    (out / "sweep.json").write_text(json.dumps({"scenario": grid.scenario_path, "overrides": list(grid.overrides),
                                                "vary": list(grid.vary), "seeds": grid.seeds,
                                                "engine": "distributed" if distributed else "reference",
                                                "rows": rows}, indent=2))
    plot_sweep(out / "sweep.png", rows, keys, unit)
