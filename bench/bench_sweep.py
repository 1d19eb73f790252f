"""Sweep throughput (points per minute): local processes, ``--cluster local`` and a
``dask scheduler`` with two ``dask worker`` processes on loopback, one grid, alternated.

    python bench/bench_sweep.py                       # 24 points of 1 s, 2 rounds
    python bench/bench_sweep.py --points 12 --duration 0.5 --rounds 1
    python bench/bench_sweep.py --before /tmp/old_sweep.py   # also an older sweep module's run_sweep

Each configuration runs the same grid into a fresh folder, after one warm-up point per
configuration (numba's kernel cache, Dask's worker start), and the table of each round is
printed with the ratio to the local sweep of that round. ``--before FILE`` loads a sweep
module from a file (``git show HEAD:runtime/studies/sweep.py > FILE``) and times its
``run_sweep`` too, for the local throughput before and after a change. The machine is
shared and noisy: read the ratios of one round, not the absolute figures alone.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from distributed import Client  # noqa: E402

from tests.runtime.studies.dask_cluster import LoopbackCluster  # noqa: E402
from zenform.runtime.studies.point import process_code  # noqa: E402
from zenform.runtime.studies.sweep import Grid, run_sweep  # noqa: E402

PAPER = str(ROOT / "scenarios" / "paper.toml")


def grid(points: int, duration: float, offset: int = 0) -> Grid:
    """``points`` values of trigger.eps_x (distinct per ``offset``: no folder ever resumes)."""
    values = ",".join(f"{0.01 + 0.0001 * (offset * points + i):.4f}" for i in range(points))
    return Grid(PAPER, (f"time.duration={duration}",), (f"trigger.eps_x={values}",), 1)


def fresh_code(client: Client | None) -> None:
    """Take the code hashes anew here and on ``client``'s workers: a tree edited between two
    runs (several sessions at work) would else make a worker refuse the submitter's points."""
    process_code.cache_clear()
    if client is not None:
        client.run(process_code.cache_clear)


def timed(run, g: Grid, client: Client | None = None) -> float:
    """Points per minute of ``run(grid, out)``."""
    fresh_code(client)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rows = run(g, Path(tmp) / "sw")
        dt = time.perf_counter() - t0
    failed = [r for r in rows if r["status"] == "failed"]
    if failed:
        raise SystemExit(f"{len(failed)} failed points: {failed[0]['error']}")
    return 60.0 * len(rows) / dt


def load_before(path: str):
    """``run_sweep`` of the module in ``path``, imported by its file name from its folder
    (a spawned worker process imports it the same way to unpickle its ``run_point``)."""
    folder, name = str(Path(path).resolve().parent), Path(path).stem
    sys.path.insert(0, folder)
    module = importlib.import_module(name)
    return lambda g, out: module.run_sweep(g, out=out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=24)
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per point")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--before", help="an older sweep module (a file) to time beside the current one")
    args = ap.parse_args(argv)
    loop = LoopbackCluster(Path(tempfile.mkdtemp(prefix="bench-sweep-")))
    try:
        loop.start_scheduler()
        loop.add_worker()
        loop.add_worker()
        with Client(loop.address, timeout=30) as client:
            loop.wait_workers(client, 2)
            configs = {"local": lambda g, out: run_sweep(g, out=out),
                       "--cluster local": lambda g, out: run_sweep(g, out=out, cluster="local"),
                       "scheduler + 2 workers": lambda g, out: run_sweep(g, out=out, cluster=client)}
            if args.before:
                configs = {"local (before)": load_before(args.before), **configs}
            for name, run in configs.items():                 # warm-up: one point each
                timed(run, grid(2, 0.05, offset=1000 + 10 * len(name)), client)
            print(f"{args.points} points of {args.duration:g} s, {os.cpu_count()} cores")
            for r in range(args.rounds):
                rates = {name: timed(run, grid(args.points, args.duration, offset=r * 10 + i), client)
                         for i, (name, run) in enumerate(configs.items())}
                base = rates["local"]
                for name, rate in rates.items():
                    print(f"round {r + 1}  {name:24s} {rate:8.1f} points/min  x{rate / base:.2f} of local")
    finally:
        loop.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
