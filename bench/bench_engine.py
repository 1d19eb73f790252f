"""Speed of the reference engine: agent-substeps per second of the compiled kernel and of
the numpy reference, and the wall time of the full paper scenario, through the lane kernel
(agents/lanes.py, the engine's choice for the paper's law) and, alternated with it run by
run, through ``kernel.group_ticks`` (one follower at a time, the lanes switched off).

    python bench/bench_engine.py            # 0.05 s runs for the rates, full 30 s x 3
    python bench/bench_engine.py --smoke    # tiny sizes, a few seconds (used by a test)

Prints a table and writes one JSON document to bench/results/engine.json (``--out``).
The first full run includes loading the kernels from numba's on-disk cache; the cold run
(``--cold``, a fresh process with an empty cache directory) includes compiling them, which
a new install pays once.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"


def _run(sets: list[str], compiled: bool, lanes: bool = True) -> tuple[float, int]:
    from zenform.agents import lanes as lane_kernel
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.engine.reference import run_reference
    sc = load_scenario(PAPER, sets)
    applies = lane_kernel.applies
    if not lanes:
        lane_kernel.applies = lambda fp, ip: False
    try:
        t0 = time.perf_counter()
        run_reference(sc, compiled=compiled)
        wall = time.perf_counter() - t0
    finally:
        lane_kernel.applies = applies
    return wall, sc.n_ticks * sc.n_followers * sc.time.substeps


_COLD = """
import sys, time
t0 = time.perf_counter()
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
run_reference(load_scenario(sys.argv[1], sys.argv[2:]))
print(time.perf_counter() - t0)
"""


def cold_run(sets: list[str]) -> float:
    """Wall time of import + compile + run in a fresh process with an empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        out = subprocess.run([sys.executable, "-c", _COLD, str(PAPER), *sets], check=True,
                             capture_output=True, text=True,
                             env={**os.environ, "NUMBA_CACHE_DIR": cache}).stdout
    return float(out.split()[-1])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="tiny sizes, seconds")
    ap.add_argument("--short", type=float, default=0.05, help="duration of the rate runs (s)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cold", action="store_true", help="also time a run that compiles (fresh cache)")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "engine.json")
    args = ap.parse_args(argv)
    short, full, repeats = args.short, None, args.repeats
    if args.smoke:
        short, full, repeats = 0.005, 0.02, 2
    t_import = time.perf_counter()
    import zenform.runtime.engine.reference  # noqa: F401  (numba, the kernels' module)
    t_import = time.perf_counter() - t_import

    full_sets = [f"time.duration={full}"] if full else []
    first_wall, _ = _run(full_sets, True)   # loads the cache
    _run(["time.duration=0.01"], True, lanes=False)
    walls, group_walls = [first_wall], [_run(full_sets, True, lanes=False)[0]]
    for _ in range(repeats - 1):
        walls.append(_run(full_sets, True)[0])
        group_walls.append(_run(full_sets, True, lanes=False)[0])
    rate_sets = [f"time.duration={short}"]
    c_wall, c_sub = min(_run(rate_sets, True) for _ in range(3))
    n_wall, n_sub = _run(rate_sets, False)
    from zenform.agents.scenario import load_scenario
    sc = load_scenario(PAPER, [f"time.duration={full}"] if full else [])
    res = {
        "scenario": str(PAPER.relative_to(ROOT)),
        "full_duration_s": sc.time.duration,
        "full_agent_substeps": sc.n_ticks * sc.n_followers * sc.time.substeps,
        "import_s": t_import,
        "full_wall_first_s": first_wall,
        "full_wall_median_s": statistics.median(walls),
        "full_walls_s": walls,
        "full_substeps_per_s": sc.n_ticks * sc.n_followers * sc.time.substeps / statistics.median(walls),
        "full_group_walls_s": group_walls,
        "full_group_wall_median_s": statistics.median(group_walls),
        "lanes_speedup": statistics.median(group_walls) / statistics.median(walls),
        "short_duration_s": short,
        "compiled_substeps_per_s": c_sub / c_wall,
        "numpy_substeps_per_s": n_sub / n_wall,
        "speedup": (c_sub / c_wall) / (n_sub / n_wall),
        "smoke": bool(args.smoke),
        "cold_wall_s": cold_run([f"time.duration={full}"] if full else []) if args.cold else None,
    }
    rows = [("compiled kernel (agent-substeps/s)", f"{res['compiled_substeps_per_s']:.3e}"),
            ("numpy reference (agent-substeps/s)", f"{res['numpy_substeps_per_s']:.3e}"),
            ("ratio compiled / numpy", f"{res['speedup']:.0f}"),
            (f"full {sc.time.duration:g} s run, first (cache load) (s)", f"{first_wall:.2f}"),
            (f"full {sc.time.duration:g} s run, median of {len(walls)} (s)", f"{res['full_wall_median_s']:.2f}")]
    rows.append(("full run (agent-substeps/s)", f"{res['full_substeps_per_s']:.3e}"))
    rows.append((f"full run, group_ticks (no lanes), median of {len(group_walls)} (s)",
                 f"{res['full_group_wall_median_s']:.2f}"))
    rows.append(("ratio group_ticks / lanes", f"{res['lanes_speedup']:.2f}"))
    rows.append(("ratio full run / numpy", f"{res['full_substeps_per_s'] / res['numpy_substeps_per_s']:.0f}"))
    if args.cold:
        rows.append((f"full {sc.time.duration:g} s run, cold: import + compile (s)", f"{res['cold_wall_s']:.2f}"))
    width = max(len(r[0]) for r in rows)
    for name, val in rows:
        print(f"{name:<{width}}  {val:>10}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    print(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
