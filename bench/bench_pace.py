"""The largest pace R (``--pace``) the paper scenario holds with no late tick, N = 4 and 16.

    python bench/bench_pace.py                          # N = 4 and 16, both clocks, 5 s simulated
    python bench/bench_pace.py --sizes 4 --sync neighbours --duration 1 --steps 3
    python bench/bench_pace.py --smoke                  # seconds: N = 4, 0.2 s, one step

For each N and clock: one unpaced run gives the rate the machine reaches (R_free = ticks/s x
tick, simulated seconds per wall second); then R is bisected on a log scale in
[R_free / 16, R_free] (``--steps`` runs, each at the geometric middle): a run with no late tick
(``runtime/lockstep/pacing.py``: a tick ending more than the tolerance past ``t0 + (k+1) tick / R``)
raises the floor, one with a late tick lowers the ceiling. Prints each run (R, late ticks, largest
and mean lateness, critical agent), the largest R held, the load average before and after (the
machine is shared: the figures are this machine's at that load), then one JSON document.
N = 16 is the paper's law widened to a ring (``bench_runtime.real_scenario``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests" / "programs"))

from zenform.runtime.launch.launcher import run_distributed  # noqa: E402
from zenform.runtime.launch.options import Output  # noqa: E402
from zenform.runtime.lockstep.options import ClockOptions, Pacing  # noqa: E402


def scenario(n: int, duration: float):
    from zenform.agents.scenario import load_scenario
    if n == 4:
        return load_scenario(ROOT / "scenarios" / "paper.toml", [f"time.duration={duration}"])
    from bench_runtime import real_scenario
    tick = load_scenario(ROOT / "scenarios" / "paper.toml").time.tick
    return real_scenario(n, round(duration / tick))[0]


def one_run(sc, sync: str, pace: float | None, tolerance: float | None) -> dict:
    run = run_distributed(sc, clock=ClockOptions(sync, pacing=Pacing(rate=pace, tolerance=tolerance)),
                          output=Output(figures=False))
    p = run.traffic.get("pacing") or {}
    return {"pace": pace, "ticks_s": run.timing["ticks_s"], "ticks_per_s": run.timing["ticks_per_s"],
            "late_ticks": p.get("late_ticks"), "max_late_ms": 1e3 * p.get("max_late_s", 0.0),
            "mean_late_ms": 1e3 * p.get("mean_late_s", 0.0), "critical_agent": p.get("critical_agent")}


def show(n: int, sync: str, r: dict) -> None:
    if r["pace"] is None:
        print(f"  N={n:<3} {sync:<11} unpaced   {r['ticks_per_s']:8.0f} ticks/s", flush=True)
    else:
        print(f"  N={n:<3} {sync:<11} R={r['pace']:<7.3g} {r['ticks_per_s']:8.0f} ticks/s  "
              f"late {r['late_ticks']:>5}  max {r['max_late_ms']:7.2f} ms  mean {r['mean_late_ms']:6.2f} ms  "
              f"critical {r['critical_agent']}", flush=True)


def largest_pace(n: int, sync: str, duration: float, steps: int, tolerance: float | None) -> dict:
    """Bisect R (log scale) below the unpaced rate; the largest R with no late tick."""
    sc = scenario(n, duration)
    free = one_run(sc, sync, None, tolerance)
    show(n, sync, free)
    r_free = free["ticks_per_s"] * float(sc.time.tick)
    lo, hi, held, runs = r_free / 16, r_free, None, [free]
    for _ in range(steps):
        r = math.sqrt(lo * hi)
        res = one_run(sc, sync, r, tolerance)
        show(n, sync, res)
        runs.append(res)
        if res["late_ticks"] == 0:
            held = lo = r
        else:
            hi = r
    return {"n": n, "sync": sync, "duration_s": duration, "r_free": r_free, "largest_r_no_late": held,
            "first_late_r": hi if hi < r_free else None, "runs": runs}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[4, 16])
    ap.add_argument("--sync", nargs="+", default=["coordinator", "neighbours"])
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    ap.add_argument("--steps", type=int, default=4, help="paced runs per N and clock")
    ap.add_argument("--tolerance", type=float, default=None, help="s (default pacing.TOLERANCE_S)")
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--json", default="-", help="write the JSON document here too (- : stdout only)")
    a = ap.parse_args(argv)
    if a.smoke:
        a.sizes, a.sync, a.duration, a.steps = [4], ["neighbours"], 0.2, 1
    load_before = os.getloadavg()
    print(f"load average before: {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f} "
          f"on {os.cpu_count()} CPUs", flush=True)
    t = time.monotonic()
    out = [largest_pace(n, s, a.duration, a.steps, a.tolerance) for n in a.sizes for s in a.sync]
    load_after = os.getloadavg()
    print(f"load average after: {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}; "
          f"{time.monotonic() - t:.0f} s")
    for o in out:
        held = "none of the paced runs" if o["largest_r_no_late"] is None else f"R = {o['largest_r_no_late']:.3g}"
        print(f"N={o['n']:<3} {o['sync']:<11} unpaced R_free = {o['r_free']:.3g}; largest R with no late tick: "
              f"{held} ({o['duration_s']:g} s simulated)")
    doc = {"bench": "pace", "load_before": load_before, "load_after": load_after, "results": out}
    text = json.dumps(doc, indent=1)
    print(text)
    if a.json != "-":
        Path(a.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
