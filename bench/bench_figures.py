"""Where the wall time of ``zenform sim`` of the 30 s paper run goes: engine, figures, total.

    python bench/bench_figures.py               # 30 s paper run, median of 3
    python bench/bench_figures.py --repeat 1 --set time.duration=5

Prints, each the median of ``--repeat`` (warm numba cache: one untimed warm-up run first):
the engine alone (``run_reference`` in this process); ``write_figures`` on its result drawn
in this process, and drawn by figure workers started before the engine (as ``zenform sim``
does when a core is idle); the wall time of the whole command ``zenform sim SCENARIO --out DIR --overwrite``
as a new process (imports, engine, npz, metrics, figures), with and without figures, and
the load average (the machine may be shared: compare runs made back to back).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def _median(walls: list[float]) -> str:
    return f"{statistics.median(walls):6.2f} s median of {len(walls)} (min {min(walls):.2f}, max {max(walls):.2f})"


def _engine_and_figures(scenario, repeat: int, tmp: Path) -> tuple[list[float], list[float], list[float]]:
    """Engine, figures drawn here, and figures drawn by prewarmed workers (if this
    version of the figures has them; the workers start before the engine, as in sim)."""
    from zenform.runtime.engine.reference import run_reference
    from zenform.runtime.figures import draw as fig

    engine, here, workers = [], [], []
    for r in range(repeat):
        t0 = time.perf_counter()
        result = run_reference(scenario)
        engine.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        fig.write_figures(tmp / f"figures{r}", scenario, result)
        here.append(time.perf_counter() - t0)
        if hasattr(fig, "figure_pool"):
            fig.figure_pool.prewarm()        # forced: figures.prewarm skips it on a busy machine
            result = run_reference(scenario)
            t0 = time.perf_counter()
            fig.write_figures(tmp / f"workers{r}", scenario, result)
            workers.append(time.perf_counter() - t0)
    return engine, here, workers


def _cli(scenario_path: Path, sets: list[str], repeat: int, tmp: Path, *extra: str) -> list[float]:
    cmd = [sys.executable, "-m", "zenform", "sim", str(scenario_path), "--out", str(tmp / "cli"), "--overwrite", *extra]
    for s in sets:
        cmd += ["--set", s]
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        walls.append(time.perf_counter() - t0)
    return walls


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", type=Path, default=PAPER)
    ap.add_argument("--set", dest="sets", action="append", default=[], help="KEY=VALUE, as for zenform sim")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-cli", action="store_true", help="only the in-process engine and figures")
    args = ap.parse_args(argv)

    from zenform.agents.scenario import load_scenario
    from zenform.runtime.engine.reference import run_reference

    scenario = load_scenario(args.scenario, args.sets)
    tmp = Path(tempfile.mkdtemp(prefix="zenform-bench-figures-"))
    run_reference(scenario)                     # warm-up: numba cache loaded, pages touched
    engine, here, workers = _engine_and_figures(scenario, args.repeat, tmp)
    print(f"scenario               {args.scenario.name} {' '.join(args.sets)} "
          f"({scenario.n_ticks + 1:,} samples x {scenario.n_followers} followers), load {_load()}")
    print(f"engine only            {_median(engine)}")
    print(f"write_figures here     {_median(here)}")
    if workers:
        print(f"write_figures workers  {_median(workers)}")
    if not args.skip_cli:
        print(f"zenform sim            {_median(_cli(args.scenario, args.sets, args.repeat, tmp))}")
        print(f"zenform sim --no-fig.  {_median(_cli(args.scenario, args.sets, args.repeat, tmp, '--no-figures'))}")
    print(f"figures in             {tmp / 'figures0'}   load now {_load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
