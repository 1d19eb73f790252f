"""Parameter sweeps: a grid of ``--set`` overrides times seeds, run in parallel processes.

Each point runs the reference engine in memory (or, with ``distributed=True``, the real
runtime: router, coordinator and one process per follower, one point at a time by default);
a diverging point is a row with its error, never a crash of the sweep. Output:
``sweep.csv``, ``sweep.md``, ``sweep.json`` and ``sweep.png`` (convergence time, late
formation error and broadcasts per second against the first varied key, one line per
combination of the others, mean and spread over seeds).

``mean_abs_error_late`` is the mean |error| over the second half of the run (every
follower still running, axes, samples): unlike the post-convergence error it exists when
a faulted run never settles within the tolerance. Fault totals come from the engines
(``state_messages_dropped``, ``state_messages_delayed``).
"""

from __future__ import annotations

import csv
import itertools
import json
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from zenform.agents.errors import DivergenceError, ScenarioError
from zenform.agents.scenario import load_scenario, parse_override

METRIC_COLUMNS = ("convergence_time", "mean_abs_error_post", "max_abs_error_post",
                  "control_variance_post", "mean_trigger_interval", "min_trigger_interval",
                  "triggers_total", "broadcasts_per_second", "broadcasts_per_tick_post",
                  "mean_abs_error_late", "state_messages_dropped", "state_messages_delayed")


def late_error(result) -> float:
    """Mean |error| over the second half of the run (NaN rows of crashed followers skipped)."""
    late = np.abs(result.error[len(result.t) // 2:])
    return float(np.nanmean(late)) if np.isfinite(late).any() else float("nan")


def parse_vary(items: list[str]) -> list[tuple[str, list[str]]]:
    """``KEY=V1,V2,...`` (commas inside [...] stay with their value)."""
    out = []
    for item in items:
        if "=" not in item:
            raise ScenarioError([], f"--vary {item!r}: expected KEY=V1,V2,...")
        key, values = item.split("=", 1)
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
        out.append((key.strip(), [p.strip() for p in parts if p.strip()]))
    return out


def grid(vary: list[tuple[str, list[str]]], seeds: int, base_seed: int) -> list[dict]:
    keys = [k for k, _ in vary]
    points = []
    for combo in itertools.product(*[v for _, v in vary]):
        for s in range(seeds):
            points.append({"values": dict(zip(keys, combo)), "seed": base_seed + s})
    return points


def run_point(scenario_path: str, overrides: list[str], point: dict, tol: float,
              distributed: bool = False) -> dict:
    """One sweep point, in a worker process."""
    from zenform.runtime.errors import TransportError
    from zenform.runtime.jobs import simulate_in_memory
    from zenform.runtime.metrics import compute_metrics

    sets = list(overrides) + [f"{k}={v}" for k, v in point["values"].items()] + [f"seed={point['seed']}"]
    row = {**point["values"], "seed": point["seed"]}
    t0 = time.perf_counter()
    try:
        scenario = load_scenario(scenario_path, sets)
        if distributed:
            from zenform.runtime.launcher import run_distributed
            run = run_distributed(scenario, figures=False)
            result = run.sim_result(scenario)
            metrics = compute_metrics(result, scenario.time.tick, tol)
            fault_totals = run.traffic
        else:
            result, metrics = simulate_in_memory(scenario, tol)
            fault_totals = result.info.get("faults", {})
        metrics = dict(metrics, mean_abs_error_late=late_error(result),
                       state_messages_dropped=fault_totals.get("state_messages_dropped", 0),
                       state_messages_delayed=fault_totals.get("state_messages_delayed", 0))
        row.update({m: metrics.get(m) for m in METRIC_COLUMNS})
        row["max_refine"] = result.info.get("max_refine")
        row["error"] = ""
    except (DivergenceError, ScenarioError, TransportError) as exc:
        row.update({m: None for m in METRIC_COLUMNS})
        row["error"] = str(exc).replace("\n", " ")
    row["wall_s"] = round(time.perf_counter() - t0, 3)
    return row


def run_sweep(*, scenario_path: str, overrides: list[str], vary: list[str], seeds: int = 1,
              out: str | Path, tol: float = 0.01, workers: int | None = None,
              progress: Callable[[int, int], None] | None = None,
              distributed: bool = False) -> list[dict]:
    """Run the grid, write the table and the plot, return the rows."""
    base = load_scenario(scenario_path, overrides)       # fail early, before any worker
    spec = parse_vary(vary)
    for key, values in spec:                              # every value must validate too
        for v in values:
            load_scenario(scenario_path, list(overrides) + [f"{key}={v}"])
    points = grid(spec, seeds, base.seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # a distributed point is already N + 1 processes: one point at a time unless asked
    workers = workers or (1 if distributed else max(1, min(len(points), os.cpu_count() or 1)))
    rows: list[dict] = [None] * len(points)  # type: ignore[list-item]
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(run_point, scenario_path, list(overrides), p, tol, distributed): i for i, p in enumerate(points)}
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


def write_table(out: Path, rows: list[dict], keys: list[str]) -> None:
    cols = keys + ["seed"] + list(METRIC_COLUMNS) + ["max_refine", "wall_s", "error"]
    with open(out / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    summary = summarise(rows, keys)
    lines = ["| " + " | ".join(keys + ["runs", "convergence time (s)", "mean abs error post (m)",
                                       "mean abs error late (m)", "broadcasts per s", "dropped", "delayed",
                                       "failed"]) + " |",
             "|" + "---|" * (len(keys) + 8)]
    for s in summary:
        lines.append("| " + " | ".join([str(s[k]) for k in keys] + [
            str(s["runs"]), _pm(s["convergence_time"]), _pm(s["mean_abs_error_post"], "{:.2e}"),
            _pm(s["mean_abs_error_late"], "{:.2e}"), _pm(s["broadcasts_per_second"], "{:.0f}"),
            _pm(s["state_messages_dropped"], "{:.0f}"), _pm(s["state_messages_delayed"], "{:.0f}"),
            str(s["failed"])]) + " |")
    (out / "sweep.md").write_text("\n".join(lines) + "\n")


def _pm(stat, fmt="{:.4f}"):
    if stat is None:
        return "-"
    mean, sd = stat
    return fmt.format(mean) + (f" ± {fmt.format(sd)}" if sd > 0 else "")


def summarise(rows: list[dict], keys: list[str]) -> list[dict]:
    """Mean and spread over seeds for each grid point."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    out = []
    for combo, rs in groups.items():
        s = dict(zip(keys, combo))
        s["runs"] = len(rs)
        s["failed"] = sum(1 for r in rs if r["error"] or r["convergence_time"] is None)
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
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    lines: dict[tuple, list[dict]] = {}
    for s in summary:
        lines.setdefault(tuple(s[k] for k in others), []).append(s)
    numeric = all(_as_number(s[xkey]) is not None for s in summary)
    for label, ss in lines.items():
        xs = [(_as_number(s[xkey]) if numeric else str(s[xkey])) for s in ss]
        name = ", ".join(f"{k}={v}" for k, v in zip(others, label)) or "all"
        for ax, metric in zip(axes, panels):
            pts = [(x, s[metric]) for x, s in zip(xs, ss) if s[metric] is not None]
            if not pts:
                continue
            px, stat = zip(*pts)
            ax.errorbar(px, [m for m, _ in stat], yerr=[sd for _, sd in stat], marker="o", capsize=3, label=name)
            failed = [x for x, s in zip(xs, ss) if s[metric] is None]
            for x in failed:
                ax.axvline(x, color="red", alpha=0.2)
    axes[0].set_ylabel("convergence time (s)")
    axes[1].set_ylabel("mean |error|, second half of the run (m)")
    axes[1].set_yscale("log")
    axes[2].set_ylabel("broadcasts per simulated second")
    for ax in axes:
        ax.set_xlabel(xkey)
        if numeric:
            vals = [_as_number(s[xkey]) for s in summary]
            if min(vals) > 0 and max(vals) / min(vals) >= 10:
                ax.set_xscale("log")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(f"Sweep over {', '.join(keys)} (mean ± sd over seeds; red: diverged or not converged)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
