"""The first hour's waits, against issue 14's targets (warm numba cache, wall time of the
whole command as a new process, median of ``--repeat``):

    python bench/bench_startup.py               # median of 3
    python bench/bench_startup.py --repeat 5

- ``zenform run scenarios/paper.toml --set time.duration=1.0 --no-figures``   target < 3 s
- the same with figures                                                      target < 4 s
- ``zenform sim scenarios/paper.toml`` (30 s), figures included              target < 5 s
- ``zenform sim scenarios/paper.toml --no-figures`` (for reference)

One untimed warm-up run of each engine first (it fills the kernel cache). The load average
is printed before and after: ``zenform sim``'s figure worker starts only when a core is idle
(``figures.spare_core``), so a busy machine measures the in-process drawing. ``--phases``
adds one more 1 s ``zenform run --no-figures`` and prints when each of its status lines
came (seconds since the command started), to show where the start-up goes.
``--spawn-too`` also times the two ``zenform run`` cases with every agent spawned as before
the fork server (``ZENFORM_AGENT_START=spawn``), in the same session. ``--only TEXT`` keeps
the cases whose label holds TEXT (``--only "sim 30 s"``: the two ``zenform sim`` cases).

On the sim case's figures: the worker draws each kind of figure once on made-up data and
builds the run's figures and axes while the engine runs (``figure_warm``, ``figure_frames``);
run ``bench/bench_figures.py`` for the engine and the drawing apart.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"
_SCRIPT = Path(sys.executable).parent / "zenform"     # the console script, as a user types it
ZENFORM = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "zenform"]
CASES = (  # label, arguments after the scenario, target (s)
    ("run 1 s, --no-figures", ["run", "--set", "time.duration=1.0", "--no-figures"], 3.0),
    ("run 1 s, figures", ["run", "--set", "time.duration=1.0"], 4.0),
    ("sim 30 s, figures", ["sim"], 5.0),
    ("sim 30 s, --no-figures", ["sim", "--no-figures"], None),
)


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def wall(args: list[str], out: Path, env: dict | None = None) -> float:
    """Seconds of one ``zenform COMMAND SCENARIO ARGS --out OUT --overwrite``."""
    command, rest = args[0], args[1:]
    t0 = time.perf_counter()
    subprocess.run([*ZENFORM, command, str(PAPER), *rest, "--out", str(out), "--overwrite"],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=600,
                   env=None if env is None else {**os.environ, **env})
    return time.perf_counter() - t0


def phases(out: Path) -> list[tuple[float, str]]:
    """(seconds since start, line) of every status line of one 1 s ``zenform run``, and its exit."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([*ZENFORM, "run", str(PAPER), "--set", "time.duration=1.0", "--no-figures",
                             "--out", str(out), "--overwrite"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, bufsize=1)
    seen = []
    for line in proc.stdout:
        seen.append((time.perf_counter() - t0, line.strip()[:72]))
    proc.wait(timeout=600)
    seen.append((time.perf_counter() - t0, f"(exit {proc.returncode}; output closed)"))
    return seen


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--phases", action="store_true", help="also time the status lines of one 1 s run")
    ap.add_argument("--spawn-too", action="store_true", help="also time the run cases with spawned agents")
    ap.add_argument("--only", metavar="TEXT", help="only the cases whose label holds TEXT (e.g. 'sim 30 s')")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="zenform-bench-startup-") as tmp:
        tmp = Path(tmp)
        cases = [case for case in CASES if a.only is None or a.only in case[0]]
        print(f"load before {_load()}; warm-up runs (untimed)")
        if any(args[0] == "run" for _, args, _ in cases) or a.phases or a.spawn_too:
            wall(["run", "--set", "time.duration=0.1", "--no-figures"], tmp / "warm-run")
        wall(["sim", "--set", "time.duration=0.1", "--no-figures"], tmp / "warm-sim")
        if a.spawn_too:
            cases += [(f"{label} (spawn)", args, None, {"ZENFORM_AGENT_START": "spawn"})
                      for label, args, _ in CASES if args[0] == "run"]
        for label, args, target, *env in cases:
            walls = [wall(args, tmp / f"{i}", *env) for i in range(a.repeat)]
            med = statistics.median(walls)
            verdict = ("" if target is None else
                       f"  target < {target:.0f} s: {'met' if med < target else 'MISSED'} ({med / target:.2f} of it)")
            print(f"{label:32s} {med:6.2f} s median of {len(walls)} "
                  f"(min {min(walls):.2f}, max {max(walls):.2f}){verdict}")
        if a.phases:
            print("status lines of one 1 s zenform run --no-figures:")
            for at, line in phases(tmp / "phases"):
                print(f"  {at:5.2f} s  {line}")
    print(f"load after {_load()}")


if __name__ == "__main__":
    main()
