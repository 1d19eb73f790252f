"""Accuracy against messages: the trigger thresholds' Pareto front beside periodic broadcast.

Reads two sweep folders made by ``zenform sweep`` (one over ``trigger.eps_x`` x
``trigger.eps_v``, one over ``trigger.period_ticks``) and plots the late formation error
against broadcasts per simulated second, marking the event-triggered points that no other
point beats on both axes (the Pareto front). Prints the front and the periodic baseline.

    python bench/pareto.py runs/faults/pareto-eps runs/faults/pareto-periodic -o docs/figures/pareto.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def load(folder: Path, keys: list[str]) -> list[tuple[str, float, float]]:
    rows = json.loads((Path(folder) / "sweep.json").read_text())["rows"]
    groups: dict = {}
    for r in rows:
        if r["error"] or r.get("mean_abs_error_late") is None:
            continue
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    out = []
    for combo, rs in groups.items():
        out.append((", ".join(f"{k.split('.')[-1]}={v}" for k, v in zip(keys, combo)),
                    float(np.mean([r["broadcasts_per_second"] for r in rs])),
                    float(np.mean([r["mean_abs_error_late"] for r in rs]))))
    return out


def front(points):
    pts = sorted(points, key=lambda p: (p[1], p[2]))
    best, keep = np.inf, []
    for p in pts:
        if p[2] < best:
            keep.append(p)
            best = p[2]
    return keep


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("eps_sweep")
    ap.add_argument("periodic_sweep")
    ap.add_argument("-o", "--out", default="pareto.png")
    a = ap.parse_args(argv)
    event = load(Path(a.eps_sweep), ["trigger.eps_x", "trigger.eps_v"])
    periodic = load(Path(a.periodic_sweep), ["trigger.period_ticks"])
    pf = front(event)
    print("| event-triggered (Pareto front) | broadcasts/s | late mean abs error (m) |\n|---|---|---|")
    for name, m, e in pf:
        print(f"| {name} | {m:.0f} | {e:.2e} |")
    print("\n| periodic | broadcasts/s | late mean abs error (m) |\n|---|---|---|")
    for name, m, e in sorted(periodic, key=lambda p: p[1]):
        print(f"| {name} | {m:.0f} | {e:.2e} |")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.scatter([p[1] for p in event], [p[2] for p in event], c="tab:blue", alpha=0.4, label="event-triggered (eps_x, eps_v)")
    ax.plot([p[1] for p in pf], [p[2] for p in pf], "o-", c="tab:blue", label="Pareto front")
    pp = sorted(periodic, key=lambda p: p[1])
    ax.plot([p[1] for p in pp], [p[2] for p in pp], "s--", c="tab:red", label="periodic every P ticks")
    for name, m, e in pp:
        ax.annotate(name.split("=")[1], (m, e), fontsize=7, color="tab:red")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("broadcasts per simulated second (all followers)")
    ax.set_ylabel("mean |error|, second half of the run (m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)


if __name__ == "__main__":
    main()
