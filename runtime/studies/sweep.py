"""Parameter sweeps: a grid of ``--set`` overrides times seeds, run in parallel processes.

Each point runs the reference engine in memory, or with ``distributed=True`` the real
runtime. A diverging point becomes a row with its error, never a crash of the sweep. The
sweep writes ``sweep.csv``, ``sweep.md``, ``sweep.json`` and ``sweep.png``, and with
``keep_runs`` one run directory per point under ``runs/``. Each row's ``status`` is
``converged``, ``did not converge`` or ``failed``. docs/studies.md, "What a sweep writes".
"""

from __future__ import annotations

import csv
import itertools
import json
import multiprocessing as mp
import os
import re
import shutil
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zenform.agents.errors import DivergenceError, Problem, ScenarioError
from zenform.agents.scenario import load_scenario, parse_override
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.errors import TransportError
from zenform.runtime.launch.launcher import LOCAL_CLOCK, run_distributed
from zenform.runtime.launch.options import Output
from zenform.runtime.lockstep.options import ClockOptions
from zenform.runtime.network import faults
from zenform.runtime.results.metrics import compute_metrics
from zenform.runtime.results.rundir import RunDir, RunDirError
from zenform.runtime.results.traffic_model import clock_plane, default_sync, periodic_baseline
from zenform.runtime.studies import jobs
from zenform.runtime.studies.paper_table import follower_mean
from zenform.runtime.wire.protocol import DEFAULT_SYNC

METRIC_COLUMNS = ("convergence_time", "mean_abs_error_post", "max_abs_error_post",
                  "control_variance_post", "mean_trigger_interval", "min_trigger_interval",
                  "triggers_total", "triggers_per_follower", "broadcasts_per_second", "broadcasts_per_tick_post",
                  "mean_abs_error_late", "state_messages_dropped", "state_messages_delayed",
                  "clock_messages_per_second")
#: what a sweep writes into its folder (``prepare_folder`` clears exactly these)
OUTPUTS = ("sweep.csv", "sweep.md", "sweep.json", "sweep.png", "report.html")
RUNS = "runs"
CONVERGED, NOT_CONVERGED, FAILED = "converged", "did not converge", "failed"

def late_error(result) -> float:
    """Mean |error| over the late window, the last half of the run (NaN rows of crashed
    followers skipped): the fallback for metrics without ``mean_abs_error_late``."""
    late = np.abs(result.error[len(result.t) // 2:])
    return float(np.nanmean(late)) if np.isfinite(late).any() else float("nan")


def late_window(result) -> list[float]:
    """[t_start, t_end] of ``late_error``'s window."""
    return [float(result.t[len(result.t) // 2]), float(result.t[-1])]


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


def prepare_folder(out: Path, *, overwrite: bool) -> None:
    """Create the sweep folder; refuse one that holds a sweep unless ``overwrite``, which
    removes the old outputs (a stale report.html included) and the old point run directories."""
    if out.exists() and not out.is_dir():
        raise RunDirError(f"{out} exists and is not a folder")
    held = [name for name in (*OUTPUTS, RUNS) if (out / name).exists()]
    if held and not overwrite:
        raise RunDirError(f"{out} already holds a sweep ({', '.join(held)}); choose another --out "
                          "or pass --overwrite")
    for name in held:
        target = out / name
        if name == RUNS:
            for run in target.iterdir():          # only run directories: nothing else of the user's
                if (run / "manifest.json").exists():
                    shutil.rmtree(run)
            if not any(target.iterdir()):
                target.rmdir()
        else:
            target.unlink()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunDirError(f"cannot create sweep folder {out}: {exc.strerror or exc}") from None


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


def status(row: dict) -> str:
    """``failed`` (the run raised), ``did not converge`` (it ended above the tolerance) or
    ``converged``."""
    if row["error"]:
        return FAILED
    return NOT_CONVERGED if row["convergence_time"] is None else CONVERGED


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
class Grid:
    """What a sweep runs: the scenario file ``scenario_path`` with ``overrides`` (``--set``),
    at every combination of ``vary`` (``KEY=V1,V2,...``), ``seeds`` seeds each."""

    scenario_path: str
    overrides: tuple[str, ...] = ()
    vary: tuple[str, ...] = ()
    seeds: int = 1


def run_sweep(grid: Grid, *, out: str | Path, tol: float = 0.01, workers: int | None = None,
              progress: Callable[[int, int], None] | None = None,
              distributed: bool = False, keep_runs: bool = False, overwrite: bool = False) -> list[dict]:
    """Run the grid, write the table and the plot, return the rows. ``keep_runs``: every
    point's run directory under ``OUT/runs/``; ``overwrite``: replace an earlier sweep in
    ``out`` (else RunDirError)."""
    scenario_path, overrides, vary, seeds = grid.scenario_path, list(grid.overrides), list(grid.vary), grid.seeds
    base = load_scenario(scenario_path, overrides)       # fail early, before any worker
    spec = parse_vary(vary)
    for key, values in spec:                              # every value must validate too
        for v in values:
            load_scenario(scenario_path, list(overrides) + [f"{key}={v}"])
    points = grid_points(spec, seeds, base.seed)
    out = Path(out)
    prepare_folder(out, overwrite=overwrite)
    run_dirs: list[str | None] = [None] * len(points)
    if keep_runs:
        width = len(str(len(points) - 1))
        run_dirs = [str(out / RUNS / point_dir_name(i, p, width)) for i, p in enumerate(points)]
    # a distributed point is already N + 1 processes: one point at a time unless asked
    workers = workers or (1 if distributed else max(1, min(len(points), os.cpu_count() or 1)))
    rows: list[dict] = [None] * len(points)  # type: ignore[list-item]
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(run_point, scenario_path, list(overrides), p, tol, distributed, d): i
                   for i, (p, d) in enumerate(zip(points, run_dirs))}
        try:
            for n, fut in enumerate(as_completed(futures), 1):
                rows[futures[fut]] = fut.result()
                if progress:
                    progress(n, len(points))
        except KeyboardInterrupt:
            # stop at once: cancel what has not started, end the workers mid-run
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    keys = [k for k, _ in spec]
    write_table(out, rows, keys)
    (out / "sweep.json").write_text(json.dumps({"scenario": scenario_path, "overrides": list(overrides),
                                                "vary": vary, "seeds": seeds,
                                                "engine": "distributed" if distributed else "reference",
                                                "rows": rows}, indent=2))
    plot_sweep(out / "sweep.png", rows, keys)
    return rows


def _window_text(window) -> str:
    return "-" if not window else f"{window[0]:g}-{window[1]:g} s"


def late_header(summary: list[dict]) -> tuple[str, bool]:
    """The late-error column's name, with its window when every point shares one; and
    whether the windows differ (then each row gives its own)."""
    windows = {tuple(s["late_window"]) for s in summary if s["late_window"]}
    if len(windows) == 1:
        (t0, t1), = windows
        return f"mean abs error, t = {t0:g}-{t1:g} s (m)", False
    return "mean abs error late (m)", len(windows) > 1


def write_table(out: Path, rows: list[dict], keys: list[str]) -> None:
    cols = (keys + ["seed", "status"] + list(METRIC_COLUMNS)
            + ["late_window", "max_refine", "wall_s", "run_dir", "error"])
    with open(out / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(dict(r, late_window=_window_text(r.get("late_window")).removesuffix(" s")
                         if r.get("late_window") else "") for r in rows)
    summary = summarise(rows, keys)
    late, per_row = late_header(summary)
    names = keys + ["runs", "convergence time (s)", "mean abs error post (m)", late]
    names += ["late window"] if per_row else []
    names += ["control plane: broadcasts", "broadcasts per follower", "control plane: broadcasts per s",
              "clock plane: msgs per s", "dropped", "delayed", NOT_CONVERGED, FAILED]
    lines = ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]
    for s in summary:
        cells = [str(s[k]) for k in keys] + [
            str(s["runs"]), _pm(s["convergence_time"]), _pm(s["mean_abs_error_post"], "{:.2e}"),
            _pm(s["mean_abs_error_late"], "{:.2e}")]
        cells += [_window_text(s["late_window"])] if per_row else []
        cells += [_pm(s["triggers_total"], "{:.0f}"), _pm(s["triggers_per_follower"], "{:.0f}"),
                  _pm(s["broadcasts_per_second"], "{:.0f}"), _pm(s["clock_messages_per_second"], "{:.0f}"),
                  _pm(s["state_messages_dropped"], "{:.0f}"),
                  _pm(s["state_messages_delayed"], "{:.0f}"), str(s[NOT_CONVERGED]), str(s[FAILED])]
        lines.append("| " + " | ".join(cells) + " |")
    (out / "sweep.md").write_text("\n".join(lines) + "\n")


def _pm(stat, fmt="{:.4f}"):
    if stat is None:
        return "-"
    mean, sd = stat
    return fmt.format(mean) + (f" ± {fmt.format(sd)}" if sd > 0 else "")


def summarise(rows: list[dict], keys: list[str]) -> list[dict]:
    """Mean and spread over seeds for each grid point; how many runs did not converge and
    how many failed; the late window when the point's runs share one."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    out = []
    for combo, rs in groups.items():
        s = dict(zip(keys, combo))
        s["runs"] = len(rs)
        s[NOT_CONVERGED] = sum(1 for r in rs if status(r) == NOT_CONVERGED)
        s[FAILED] = sum(1 for r in rs if status(r) == FAILED)
        windows = {tuple(r["late_window"]) for r in rs if r.get("late_window")}
        s["late_window"] = list(windows.pop()) if len(windows) == 1 else None
        for m in METRIC_COLUMNS:
            vals = [r[m] for r in rs if r.get(m) is not None and r.get(m) == r.get(m)]
            s[m] = (float(np.mean(vals)), float(np.std(vals))) if vals else None
        out.append(s)
    return out


def _as_number(v):
    try:
        return float(parse_override(f"v={v}")[1])
    except (TypeError, ValueError):
        return None


def plot_sweep(path: Path, rows: list[dict], keys: list[str]) -> None:
    """Convergence time and trigger count against the first varied key, one line per
    combination of the others, with the spread over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = summarise(rows, keys)
    xkey, others = keys[0], keys[1:]
    panels = ("convergence_time", "mean_abs_error_late", "broadcasts_per_second")
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), sharex=True)
    lines: dict[tuple, list[dict]] = {}
    for s in summary:
        lines.setdefault(tuple(s[k] for k in others), []).append(s)
    numeric = all(_as_number(s[xkey]) is not None for s in summary)
    for label, ss in lines.items():
        xs = [(_as_number(s[xkey]) if numeric else str(s[xkey])) for s in ss]
        name = ", ".join(f"{k}={v}" for k, v in zip(others, label)) or "all"
        for ax, metric in zip(axes, panels):
            for x in (x for x, s in zip(xs, ss) if s[metric] is None):   # failed or did not converge
                ax.axvline(x, color="red", alpha=0.2)
            pts = [(x, s[metric]) for x, s in zip(xs, ss) if s[metric] is not None]
            if not pts:
                continue
            px, stat = zip(*pts)
            ax.errorbar(px, [m for m, _ in stat], yerr=[sd for _, sd in stat], marker="o", capsize=3, label=name)
    axes[0].set_ylabel("convergence time (s)")
    if all(s["convergence_time"] is None for s in summary):
        axes[0].text(0.5, 0.5, "no point converged\n(within the tolerance, by the end of the run)",
                     transform=axes[0].transAxes, ha="center", va="center", color="red")
    late, _ = late_header(summary)
    axes[1].set_ylabel(late.replace("mean abs error", "mean |error|").replace(" late", ", last half of the run"))
    axes[1].set_yscale("log")
    axes[2].set_ylabel("control plane: broadcasts per simulated s")
    for ax in axes:
        ax.set_xlabel(xkey)
        if numeric:
            vals = [_as_number(s[xkey]) for s in summary]
            if min(vals) > 0 and max(vals) / min(vals) >= 10:
                ax.set_xscale("log")
            if len(set(vals)) <= 8:                      # the grid's own values, not 0.0195 0.0200...
                ax.set_xticks(sorted(set(vals)), [f"{v:g}" for v in sorted(set(vals))])
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(f"Sweep over {', '.join(keys)} (mean ± sd over seeds; red: failed or did not converge)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
