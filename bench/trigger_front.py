"""Accuracy against control-plane messages: every trigger family beside periodic broadcast.

Runs each configuration of ``CONFIGS`` (a trigger family and its keys) on
``scenarios/paper.toml`` (30 s, noise on) for 3 seeds, under each network condition asked
for (``nominal``, ``loss20``: ``faults.loss = 0.2``, ``delay10``: ``faults.tau_max = 0.01``),
and prints per configuration the control-plane messages (broadcasts) per agent per simulated
second, the late error (``mean_abs_error_late``: mean |error| over the last half of the run),
the post-convergence error (``mean_abs_error_post``) and the convergence time; the Pareto
front; for every periodic period P whether an event-triggered configuration dominates it
(no more control-plane messages and a lower late error); and the configurations inside the
paper's budget (at most 2,530 broadcasts in 30 s over the four followers, 632.5 per follower,
convergence within 1.5 s, mean |error| after convergence at most 0.0012 m; judged on the
scenario's seed 0, the other seeds shown). Counts are given in total and per follower: the
paper's Table 4 count, 1,265, is read as one follower's (docs/paper-notes.md).

Each point is one ``zenform sweep`` point (``runtime.sweep.run_point``, the reference
engine in a spawned worker process) and is cached as a JSON row under
``runs/trigger_front/points/`` of the repository: a rerun computes only what is missing, and
prints progress as points land.

    python bench/trigger_front.py                                  # nominal, 2 workers
    python bench/trigger_front.py --conditions nominal,loss20,delay10 --fig-faults docs/figures/trigger_front_faults.png
    python bench/trigger_front.py --only model --seeds 1           # one family, seed 0
    python bench/trigger_front.py --report-only                    # tables and figure from the cache
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing as mp
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = str(ROOT / "scenarios" / "paper.toml")
CACHE = ROOT / "runs" / "trigger_front" / "points"
N_AGENTS = 4
CONDITIONS = {"nominal": {}, "loss20": {"faults.loss": 0.2}, "delay10": {"faults.tau_max": 0.01}}
#: the configuration shipped as scenarios/paper-economical.toml
ECONOMICAL = ("dynamic (model basis)", "eps_x=0.002, eps_rel=0.05, sigma=10.0, beta=0.2")
BUDGET = {"broadcasts": 2530, "convergence_s": 1.5, "post_error_m": 0.0012}
PAPER_PER_FOLLOWER = 1265        # Table 4's triggering count, read as one follower's in 30 s
PERIODS = (2, 4, 8, 16, 32, 48, 64)
HOLD = {"controller.predictor": "true", "controller.predictor_horizon": 1.0}   # first-order hold
MODEL = {"trigger.rule": "model", "trigger.eps_v": 1.0, **HOLD}


def event(family: str, eps_x: float, eps_rel: float = 0.05, c: int = 1, horizon: float = 1.0,
          sigma: float | None = None, beta: float | None = None) -> tuple[str, str, dict]:
    """A model-based (or, with ``sigma``, dynamic on the model basis) configuration."""
    ov = {**MODEL, "controller.predictor_horizon": horizon, "trigger.eps_x": eps_x, "trigger.eps_rel": eps_rel}
    label = f"eps_x={eps_x}, eps_rel={eps_rel}"
    if sigma is not None:
        ov.update({"trigger.rule": "dynamic", "trigger.basis": "model", "trigger.sigma": sigma})
        label += f", sigma={sigma}"
    if beta is not None:
        ov["trigger.beta"] = beta
        label += f", beta={beta}"
    if c > 1:
        ov["trigger.check_every"] = c
        label += f", c={c}"
    if horizon != 1.0:
        label += f", H={horizon}"
    return family, label, ov


def _configs() -> list[tuple[str, str, dict]]:
    """(family, label, overrides): the grid of the study (eps_v = 1.0, a first-order hold of
    horizon H = 1 s unless the label says otherwise, for every model and dynamic point)."""
    out = [("periodic", f"P={p}", {"trigger.period_ticks": p}) for p in PERIODS]
    out += [("periodic + hold", f"P={p}", {"trigger.period_ticks": p, **HOLD}) for p in (4, 8, 16, 48)]
    out += [("periodic + hold", "P=16, H=0.016", {"trigger.period_ticks": 16, **HOLD,
                                                  "controller.predictor_horizon": 0.016})]
    out += [("static", "paper eps 0.01", {})]
    out += [("static + check", f"c={c}", {"trigger.check_every": c}) for c in (16, 48)]
    out += [event("model", ex, rel) for ex, rel in ((0.0001, 0.05), (0.0002, 0.05), (0.0005, 0.05), (0.001, 0.05),
                                                    (0.002, 0.05), (0.003, 0.05), (0.003, 0.2),
                                                    (0.004, 0.2), (0.005, 0.2), (0.004, 0.5),
                                                    (0.01, 0.2), (0.02, 0.2))]
    out += [event("model + check", ex, c=c) for ex, c in ((0.002, 4), (0.003, 8), (0.002, 16), (0.002, 32),
                                                           (0.001, 48), (0.002, 48))]
    out += [event("model + check", ex, c=c, horizon=c / 1000) for ex, c in ((0.002, 16), (0.001, 32))]
    out += [event("dynamic (model basis)", ex, rel, sigma=sg) for ex, rel, sg in
            ((0.002, 0.05, 2.0), (0.002, 0.05, 5.0), (0.002, 0.05, 10.0), (0.003, 0.2, 2.0))]
    out += [event("dynamic (model basis)", 0.002, c=16, sigma=2.0)]
    # toward the budget (seed 0 first)
    out += [event("dynamic (model basis)", ex, rel, sigma=sg, beta=b) for ex, rel, sg, b in
            ((0.002, 0.05, 20.0, None), (0.002, 0.05, 10.0, 0.2), (0.0015, 0.05, 20.0, None),
             (0.003, 0.05, 10.0, None), (0.002, 0.05, 10.0, 0.05), (0.002, 0.05, 20.0, 0.2),
             (0.0015, 0.05, 20.0, 0.2), (0.0025, 0.05, 10.0, 0.2))]
    out += [event("model", 0.004, 0.2, horizon=0.05), event("model", 0.005, 0.1), event("model", 0.006, 0.2)]
    out.append(event("model", 0.003, 0.0))                           # no relative term
    for w in (0.1, 1.0):                                              # the tanh boundary layer
        family, label, ov = event("dynamic (model basis)", 0.002, sigma=10.0, beta=0.2)
        out.append((family, label + f", tanh w={w}", {**ov, "trigger.boundary": "tanh", "trigger.boundary_width": w}))
    family, label, ov = event("dynamic (model basis)", 0.002, sigma=10.0, beta=0.2)   # the economical one
    for quiet in (50, 20):
        out.append((family, label + f", silence {quiet}", {**ov, "trigger.loss_compensation": "silence",
                                                            "trigger.silence_ticks": quiet}))
    for ex, ev in ((0.004, 0.3), (0.004, 0.5), (0.006, 0.5)):      # a velocity term back in
        family, label, ov = event("model", ex, 0.2)
        out.append((family, label + f", eps_v={ev}", {**ov, "trigger.eps_v": ev}))
    return out + _beyond()


def _beyond() -> list[tuple[str, str, dict]]:
    """The ideas tried after the grid (docs/studies.md, "Smoother slopes, a late grid"):
    what the broadcast carries as its slope, and a checking grid after the transient."""
    out = []
    for slope, tau, base in (("filtered", 0.1, event("dynamic (model basis)", 0.002, sigma=10.0, beta=0.2)),
                             ("filtered", 0.1, event("model", 0.0015, 0.0)),
                             ("virtual", None, event("dynamic (model basis)", 0.002, sigma=10.0, beta=0.2)),
                             ("smoothed", 0.02, event("model", 0.001, 0.0))):
        _, label, ov = base
        ov = {**ov, "trigger.slope": slope, **({"trigger.slope_tau": tau} if tau else {})}
        out.append((f"slope {slope}", label + (f", tau={tau}" if tau else ""), ov))
    _, label, ov = event("model + check", 0.002, c=32)
    out.append(("model + late check", label + ", from 1.5 s", {**ov, "trigger.check_from": 1.5}))
    return out


CONFIGS = _configs()
#: the configurations also run under loss and delay: the periodic lines and the nominal
#: front's event-triggered points (the checked ones that diverge without faults left out)
FAULTED = {"periodic", "periodic + hold|P=4", "periodic + hold|P=8", "static|paper eps 0.01",
           "model|eps_x=0.0001, eps_rel=0.05", "model|eps_x=0.0005, eps_rel=0.05", "model|eps_x=0.003, eps_rel=0.2",
           "model|eps_x=0.005, eps_rel=0.2", "model|eps_x=0.01, eps_rel=0.2", "model|eps_x=0.02, eps_rel=0.2",
           "model + check|eps_x=0.003, eps_rel=0.05, c=8",
           "dynamic (model basis)|eps_x=0.002, eps_rel=0.05, sigma=5.0",
           "dynamic (model basis)|eps_x=0.002, eps_rel=0.05, sigma=10.0, beta=0.2",
           "dynamic (model basis)|eps_x=0.002, eps_rel=0.05, sigma=10.0, beta=0.2, silence 50",
           "dynamic (model basis)|eps_x=0.002, eps_rel=0.05, sigma=10.0, beta=0.2, silence 20"}


def runs_under(condition: str, family: str, label: str) -> bool:
    return condition == "nominal" or family in FAULTED or f"{family}|{label}" in FAULTED


def point_key(condition: str, overrides: dict, seed: int, duration: float | None) -> str:
    text = json.dumps({"c": condition, "o": overrides, "s": seed, "d": duration}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def cached(key: str) -> dict | None:
    path = CACHE / f"{key}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _sets(condition: str, overrides: dict, duration: float | None) -> list[str]:
    sets = [f"{k}={v}" for k, v in {**CONDITIONS[condition], **overrides}.items()]
    return sets + ([f"time.duration={duration}"] if duration else [])


def run_points(todo: list[tuple[str, str, dict, int]], workers: int, duration: float | None) -> None:
    """Run the missing points (condition, label, overrides, seed) in ``workers`` spawned
    processes through the sweep's own point runner; cache each row as it lands."""
    from zenform.runtime.studies.sweep import run_point

    CACHE.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(run_point, SCENARIO, _sets(cond, ov, duration), {"values": {}, "seed": seed}, 0.01):
                   (cond, label, ov, seed) for cond, label, ov, seed in todo}
        for n, fut in enumerate(as_completed(futures), 1):
            cond, label, ov, seed = futures[fut]
            row = dict(fut.result(), condition=cond, label=label, overrides=ov, seed=seed, duration=duration)
            (CACHE / f"{point_key(cond, ov, seed, duration)}.json").write_text(json.dumps(row, indent=1))
            print(f"[{n}/{len(todo)} {time.perf_counter() - t0:6.0f} s] {cond} {label} seed {seed}: "
                  f"{row['status']}, {row['triggers_total']} broadcasts, late {row['mean_abs_error_late']}",
                  file=sys.stderr, flush=True)


def _mean(rows, key):
    vals = [r[key] for r in rows if r.get(key) is not None]
    return float(np.mean(vals)) if len(vals) == len(rows) and vals else None


def summarise(family, label, rows) -> dict:
    """Means over the seeds; convergence and post error only when every seed converged."""
    s0 = next((r for r in rows if r["seed"] == 0), None)
    return {"family": family, "label": label, "seeds": len(rows),
            "msgs": _mean(rows, "broadcasts_per_second") / N_AGENTS if _mean(rows, "broadcasts_per_second") else None,
            "clock": _mean(rows, "clock_messages_per_second"),
            "broadcasts": _mean(rows, "triggers_total"), "per_follower": per_follower(_mean(rows, "triggers_total")),
            "late": _mean(rows, "mean_abs_error_late"),
            "post": _mean(rows, "mean_abs_error_post"), "conv": _mean(rows, "convergence_time"),
            "conv_max": max((r["convergence_time"] or np.inf) for r in rows),
            "seed_rows": sorted(rows, key=lambda r: r["seed"]), "seed0": s0}


def per_follower(broadcasts: float | None) -> float | None:
    """A count over the four followers as the mean count per follower."""
    return None if broadcasts is None else broadcasts / N_AGENTS


def collect(condition, seeds, duration, configs) -> list[dict]:
    out = []
    for family, label, ov in configs:
        rows = [r for s in range(seeds) if (r := cached(point_key(condition, ov, s, duration)))]
        ok = [r for r in rows if not r["error"]]
        if ok:
            out.append(dict(summarise(family, label, ok), failed=len(rows) - len(ok)))
        elif rows:
            out.append({"family": family, "label": label, "seeds": 0, "failed": len(rows), "msgs": None,
                        "late": None, "error": rows[0]["error"]})
    return out


def pareto(points: list[dict]) -> list[dict]:
    """The points no other point beats on both axes (fewer messages and lower late error)."""
    pts = sorted((p for p in points if p["msgs"] and p["late"]), key=lambda p: (p["msgs"], p["late"]))
    best, keep = np.inf, []
    for p in pts:
        if p["late"] < best:
            keep.append(p)
            best = p["late"]
    return keep


#: "lower late error" means lower by at least this fraction (a checked rule that fires at
#: every check is the periodic broadcast again, equal to within the seeds' noise)
MARGIN = 0.05


def dominators(periodic: dict, event: list[dict]) -> list[dict]:
    """Event-triggered points with no more control-plane messages and a late error lower by
    ``MARGIN``, the lowest late error first."""
    return sorted((e for e in event if e["msgs"] <= periodic["msgs"] and e["late"] < (1 - MARGIN) * periodic["late"]),
                  key=lambda e: e["late"])


def in_budget(row: dict | None) -> bool:
    return bool(row and not row["error"] and row["triggers_total"] <= BUDGET["broadcasts"]
                and row["convergence_time"] is not None and row["convergence_time"] <= BUDGET["convergence_s"]
                and row["mean_abs_error_post"] is not None
                and row["mean_abs_error_post"] <= BUDGET["post_error_m"])


def _f(v, fmt):
    return "-" if v is None or v == np.inf else fmt.format(v)


def report(condition: str, summary: list[dict]) -> str:
    failed = [s for s in summary if not s["seeds"]]
    summary = [s for s in summary if s["seeds"]]
    event = [s for s in summary if not s["family"].startswith("periodic")]
    lines = [f"## {condition}: control plane (broadcasts) against late error, 30 s, mean over seeds\n",
             "| family | configuration | seeds | control plane: msgs per agent per s | clock plane: msgs per s "
             "| broadcasts (30 s) | per follower (30 s) | convergence (s), worst seed | mean abs error post (m) "
             "| late (m) |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for s in sorted(summary, key=lambda s: (s["family"], s["msgs"] or 0)):
        div = f" (+{s['failed']} diverged)" if s.get("failed") else ""
        lines.append(f"| {s['family']} | {s['label']} | {s['seeds']}{div} | {_f(s['msgs'], '{:.1f}')} | "
                     f"{_f(s['clock'], '{:.0f}')} | {_f(s['broadcasts'], '{:.0f}')} | "
                     f"{_f(s['per_follower'], '{:.0f}')} | "
                     f"{_f(s['conv_max'], '{:.3f}')} | {_f(s['post'], '{:.2e}')} | {_f(s['late'], '{:.2e}')} |")
    lines += [f"| {s['family']} | {s['label']} | 0 (diverged: {s['failed']}) | {s['error'][:70]} ||||||"
              for s in failed]
    lines += ["", "Pareto front (all families, control-plane msgs per agent per s, late error):", ""]
    lines += [f"- {p['family']} {p['label']}: {p['msgs']:.1f} msgs/agent/s, late {p['late']:.2e} m"
              for p in pareto(summary)]
    lines += ["",
              "| periodic P (control plane msgs/agent/s, late m) | dominated by (event-triggered, fewest late error) |",
              "|---|---|"]
    for p in sorted((s for s in summary if s["family"] == "periodic"), key=lambda s: s["msgs"]):
        d = dominators(p, event)
        who = (f"yes: {d[0]['family']} {d[0]['label']} ({d[0]['msgs']:.1f}, {d[0]['late']:.2e})"
               + (f" and {len(d) - 1} more" if len(d) > 1 else "")) if d else "no"
        lines.append(f"| {p['label']} ({p['msgs']:.1f}, {p['late']:.2e}) | {who} |")
    lines += ["", f"The paper's Table 4: {PAPER_PER_FOLLOWER:,} broadcasts per follower in 30 s "
              f"({PAPER_PER_FOLLOWER / 30:.1f} msgs per agent per s).", ""]
    lines += [f"Budget (<= {BUDGET['broadcasts']:,} broadcasts in total, "
              f"{per_follower(BUDGET['broadcasts']):.1f} per follower, convergence <= 1.5 s, "
              "post error <= 0.0012 m; seed 0 decides):", ""]
    for s in sorted(summary, key=lambda s: s["broadcasts"] or 0):
        ok = [in_budget(r) for r in s["seed_rows"]]
        if s["seed0"] and (in_budget(s["seed0"]) or (s["broadcasts"] or 1e9) <= 1.2 * BUDGET["broadcasts"]):
            cells = "; ".join(f"seed {r['seed']}: {r['triggers_total']} broadcasts "
                              f"({per_follower(r['triggers_total']):.0f} per follower), conv "
                              f"{_f(r['convergence_time'], '{:.3f}')} s, "
                              f"post {_f(r['mean_abs_error_post'], '{:.2e}')} m"
                              for r in s["seed_rows"])
            lines.append(f"- {'IN' if in_budget(s['seed0']) else 'out'} ({sum(ok)}/{len(ok)} seeds) "
                         f"{s['family']} {s['label']}: {cells}")
    close = closest(event)
    if close:
        lines += ["", f"Closest to the budget (fewest broadcasts on seed 0 among the event-triggered settings "
                  f"that converge within 1.5 s with post error <= 0.0012 m on every seed): {close['family']} "
                  f"{close['label']}, {close['seed0']['triggers_total']} broadcasts on seed 0 "
                  f"({per_follower(close['seed0']['triggers_total']):.0f} per follower)"]
    return "\n".join(lines) + "\n"


def accurate(row: dict) -> bool:
    """The accuracy half of the budget: convergence and post-convergence error."""
    return bool(not row["error"] and row["convergence_time"] is not None
                and row["convergence_time"] <= BUDGET["convergence_s"]
                and row["mean_abs_error_post"] <= BUDGET["post_error_m"])


def closest(event: list[dict]) -> dict | None:
    """The setting with the fewest broadcasts on seed 0 among those accurate on every seed
    (the rule that picked scenarios/paper-economical.toml; no seed alone decides)."""
    ok = [e for e in event if e["seed0"] and not e.get("failed") and all(accurate(r) for r in e["seed_rows"])]
    return min(ok, key=lambda e: e["seed0"]["triggers_total"], default=None)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--conditions", default="nominal", help="comma list of " + ", ".join(CONDITIONS))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", default="", help="run only families whose name contains this")
    ap.add_argument("--duration", type=float, default=None, help="override time.duration (quick looks only)")
    ap.add_argument("--report-only", action="store_true", help="no new runs: tables and figures from the cache")
    ap.add_argument("--fig", default=str(ROOT / "docs" / "figures" / "trigger_front.png"))
    ap.add_argument("--fig-faults", default="", help="second figure: the front under loss and delay")
    a = ap.parse_args(argv)
    conds = [c for c in a.conditions.split(",") if c]
    configs = [c for c in CONFIGS if a.only in c[0]]
    todo = [(cond, label, ov, s) for cond in conds for s in range(a.seeds) for fam, label, ov in configs
            if runs_under(cond, fam, label) and cached(point_key(cond, ov, s, a.duration)) is None]
    if todo and not a.report_only:
        print(f"{len(todo)} points to run ({a.workers} workers)", file=sys.stderr, flush=True)
        run_points(todo, a.workers, a.duration)
    summaries = {cond: collect(cond, a.seeds, a.duration, CONFIGS) for cond in conds}
    for cond in conds:
        print(report(cond, summaries[cond]))
    from trigger_front_plot import plot_front  # bench/ is the script's folder: on sys.path

    if "nominal" in summaries and a.fig:
        plot_front({"nominal": summaries["nominal"]}, a.fig, pareto, ECONOMICAL)
    faulted = {c: s for c, s in summaries.items() if c != "nominal"}
    if faulted and a.fig_faults:
        plot_front(faulted, a.fig_faults, pareto, ECONOMICAL)


if __name__ == "__main__":
    main()
