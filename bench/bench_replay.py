"""Speed of ``zenform replay``: a finished run directory into a rerun .rrd, in columns.

    python bench/bench_replay.py RUN_DIR           # e.g. a 30 s run: zenform sim scenarios/paper.toml --out /tmp/run30
    python bench/bench_replay.py                   # makes a 30 s paper run first (about 15 s)

Prints the wall time of loading the run and writing the recording (median of ``--repeat``),
the recording's size, and what it holds.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", nargs="?", type=Path)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--stride", type=int, default=10)
    args = ap.parse_args(argv)

    tmp = Path(tempfile.mkdtemp(prefix="zenform-bench-replay-"))
    run_dir = args.run_dir
    if run_dir is None:
        from zenform.agents.scenario import load_scenario
        from zenform.runtime.studies.jobs import simulate_to_dir

        run_dir, _ = simulate_to_dir(scenario=load_scenario(PAPER), out=tmp / "run", figures=False)

    t0 = time.perf_counter()
    from zenform.runtime.recording import replay_run
    import_s = time.perf_counter() - t0

    walls, out = [], {}
    for r in range(args.repeat):
        rrd = tmp / f"replay{r}.rrd"
        t0 = time.perf_counter()
        out = replay_run(run_dir, rrd=rrd, stride=args.stride)
        walls.append(time.perf_counter() - t0)
    size = Path(out["rrd"]).stat().st_size
    print(f"run directory      {run_dir}")
    print(f"samples            {out['samples']:,} x {len(out['entities'])} entities "
          f"({out['geometry_samples']:,} geometry samples, stride {args.stride})")
    print(f"broadcasts         {out['triggers']:,} (every one an event)")
    print(f"import rerun       {import_s:.2f} s")
    print(f"replay             {statistics.median(walls):.2f} s median of {args.repeat} "
          f"(min {min(walls):.2f}, max {max(walls):.2f})")
    print(f"recording          {size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
