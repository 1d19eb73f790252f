"""How the in-process reference engine scales with N: start-up and steady agent-ticks/s.

    python bench/bench_engine_scale.py                      # N = 4 ... 1,024, ring and k_nearest
    python bench/bench_engine_scale.py --sizes 4 256 --graphs ring --work 50000
    python bench/bench_engine_scale.py --smoke              # seconds: N = 4 and 8, tiny runs

The scenarios are ``scenarios/paper.toml`` with a generated graph (``[graph] type = "ring"``,
``k = 1``, ``leader = [0]``, or ``"k_nearest"``, ``k = 3``, with as few leader links as
reach every follower, ``leader_indices``), the formation's phases left to
their default (N of them) and the followers started at rest on a circle
(``[followers] layout = "circle"``). Per graph and size it prints:

- start-up: ``load_scenario`` plus a one-tick ``run_reference`` (the agents built, the
  kernel loaded and one tick run, the result assembled);
- the steady agent-ticks/s: the difference of two run lengths over the difference of their
  wall times (``steady_costs``, ``in_process_rate``), its ratio to the smallest size's, and
  the CPU time per agent-tick (both threads: the kernel and the disturbance draws);
- and, for the largest size, the wall time and peak RSS of ``zenform sim`` of 0.1 s as a
  command with ``--no-figures`` (and with its figures too: ``--figures``).

Writes one JSON document to bench/results/engine_scale.json (``--json``; ``--json -`` to skip).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"

#: the neighbours' parameter ``k`` of each generated graph
GRAPH_K = {"ring": 1, "k_nearest": 3}


def leader_indices(n: int, graph: str) -> list[int]:
    """The followers that hear the leader: follower 0 on a ring; on ``k_nearest`` (seed 0)
    follower 0, then the lowest one not yet reached, until the leader reaches every one
    (``graphs.with_leader``)."""
    from zenform.agents import graphs
    if graph == "ring":
        return [0]
    _, leader = graphs.with_leader(graphs.k_nearest(n, GRAPH_K[graph], 0))
    return [int(i) for i in np.flatnonzero(leader > 0)]


def scenario_data(n: int, graph: str, duration: float) -> dict:
    """The TOML data of the paper's scenario on a generated ``graph`` of ``n`` followers."""
    data = tomllib.loads(PAPER.read_text())
    data["name"] = f"{graph}{n}"
    data["compare_with_paper"] = False
    data["time"]["duration"] = float(duration)
    data["graph"] = {"type": graph, "n": int(n), "k": GRAPH_K[graph], "leader": leader_indices(n, graph)}
    data["formation"].pop("phases_deg", None)
    followers = data["followers"]
    followers.pop("positions", None)
    followers.pop("velocities", None)
    followers["layout"] = "circle"
    return data


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def to_toml(data: dict) -> str:
    """``data`` (scalars, lists and one level of tables) as TOML text."""
    top = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    tables = [f"\n[{k}]\n" + "\n".join(f"{kk} = {_toml_value(vv)}" for kk, vv in v.items())
              for k, v in data.items() if isinstance(v, dict)]
    return "\n".join(top) + "\n" + "\n".join(tables) + "\n"


def with_duration(scenario, duration: float):
    """``scenario`` with another ``time.duration`` (its other fields shared, not copied)."""
    return dataclasses.replace(scenario, time=dataclasses.replace(scenario.time, duration=float(duration)))


def _times(scenario) -> tuple[float, float]:
    """Wall and CPU time (this process, every thread) of one ``run_reference``."""
    from zenform.runtime.engine.reference import run_reference
    t0, c0 = time.perf_counter(), time.process_time()
    run_reference(scenario)
    return time.perf_counter() - t0, time.process_time() - c0


def steady_costs(scenario, *, ticks: int | None = None, work: int = 100_000, repeats: int = 1) -> dict:
    """The in-process engine's steady state on ``scenario``: ``run_reference`` of ``ticks``
    and of 3 ``ticks`` ticks, alternated ``repeats`` times; the difference of the agent-ticks
    over the difference of the shortest wall times (``agent_ticks_per_s``) and the difference
    of the smallest CPU times over it (``cpu_us_per_agent_tick``, both threads), so start-up
    and the result's assembly cancel (NaN when the longer run was not the slower: raise
    ``work``). ``ticks`` defaults to ``work / (2 N)`` (``work`` agent-ticks apart), at least 20."""
    n = scenario.n_followers
    short = max(20, int(ticks if ticks is not None else work / (2 * n)))
    tick = scenario.time.tick
    runs: dict[int, list[tuple[float, float]]] = {short: [], 3 * short: []}
    for _ in range(max(1, repeats)):
        for m in runs:
            runs[m].append(_times(with_duration(scenario, m * tick)))
    agent_ticks = 2 * short * n
    dw = min(w for w, _ in runs[3 * short]) - min(w for w, _ in runs[short])
    dc = min(c for _, c in runs[3 * short]) - min(c for _, c in runs[short])
    return {"agent_ticks_per_s": agent_ticks / dw if dw > 0 else float("nan"),
            "cpu_us_per_agent_tick": dc / agent_ticks * 1e6 if dc > 0 else float("nan")}


def in_process_rate(scenario, *, ticks: int | None = None, work: int = 100_000, repeats: int = 1) -> float:
    """The in-process engine's steady agent-ticks/s on ``scenario`` (``steady_costs``): the
    function ``bench/scale.py`` calls for its in-process column."""
    return steady_costs(scenario, ticks=ticks, work=work, repeats=repeats)["agent_ticks_per_s"]


def startup(path: Path) -> float:
    """Seconds from ``load_scenario`` to the end of a one-tick ``run_reference``."""
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.engine.reference import run_reference
    t0 = time.perf_counter()
    sc = load_scenario(path, [f"time.duration={sc_tick(path)}"])
    run_reference(sc)
    return time.perf_counter() - t0


def sc_tick(path: Path) -> float:
    """The tick of the scenario file at ``path``."""
    return float(tomllib.loads(path.read_text())["time"]["tick"])


def sim_command(path: Path, duration: float, figures: bool) -> dict:
    """Wall time and peak RSS (MiB) of ``zenform sim`` as a command, into a scratch directory."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "zenform", "sim", str(path), "--set", f"time.duration={duration}",
               "--out", str(Path(out) / "run")] + ([] if figures else ["--no-figures"])
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        err = proc.stderr.read().decode() if proc.stderr else ""
        proc.stderr.close()
        proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: {err[-400:]}")
    return {"figures": figures, "duration_s": duration, "wall_s": wall, "peak_rss_mib": usage.ru_maxrss / 1024}


def one(path: Path, n: int, graph: str, work: int, repeats: int) -> dict:
    """Start-up and steady rate of one scenario file."""
    from zenform.agents.scenario import load_scenario
    t0 = time.perf_counter()
    sc = load_scenario(path)
    load_s = time.perf_counter() - t0
    start_s = startup(path)
    return {"graph": graph, "n": n, "edges": int((sc.adjacency > 0).sum()), "load_s": load_s,
            "startup_s": start_s, **steady_costs(sc, work=work, repeats=repeats)}


def _print_row(r: dict, base: float) -> None:
    print(f"{r['graph']:>10} {r['n']:>5} {r['edges']:>6} {r['load_s']:>7.2f} {r['startup_s']:>9.2f} "
          f"{r['agent_ticks_per_s']:>14,.0f} {r['agent_ticks_per_s'] / base:>8.2f} "
          f"{r['cpu_us_per_agent_tick']:>10.2f}", flush=True)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[4, 16, 64, 256, 1024])
    ap.add_argument("--graphs", nargs="+", choices=sorted(GRAPH_K), default=["ring", "k_nearest"])
    ap.add_argument("--work", type=int, default=200_000, help="agent-ticks between the two runs of a rate")
    ap.add_argument("--repeats", type=int, default=2, help="alternated runs of each length (the shortest counts)")
    ap.add_argument("--sim-duration", type=float, default=0.1, help="zenform sim at the largest size (s)")
    ap.add_argument("--no-sim", action="store_true", help="skip the zenform sim commands")
    ap.add_argument("--figures", action="store_true", help="also zenform sim with its figures (minutes at N = 1,024)")
    ap.add_argument("--smoke", action="store_true", help="N = 4 and 8, a ring, tiny runs")
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "engine_scale.json"))
    a = ap.parse_args(argv)
    if a.smoke:
        a.sizes, a.graphs, a.work, a.sim_duration = [4, 8], ["ring"], 400, 0.005
    import zenform.runtime.engine.reference  # noqa: F401  (numba and the kernels, outside the timings)
    rows, sims = [], []
    with tempfile.TemporaryDirectory() as tmp:
        print(f"{'graph':>10} {'N':>5} {'edges':>6} {'load s':>7} {'start-up s':>9} "
              f"{'agent-ticks/s':>14} {'vs N0':>8} {'CPU us/at':>10}", flush=True)
        for graph in a.graphs:
            base = None
            for n in a.sizes:
                path = Path(tmp) / f"{graph}{n}.toml"
                path.write_text(to_toml(scenario_data(n, graph, a.sim_duration)))
                r = one(path, n, graph, a.work, a.repeats)
                base = base or r["agent_ticks_per_s"]
                r["ratio_to_first"] = r["agent_ticks_per_s"] / base
                rows.append(r)
                _print_row(r, base)
            if not a.no_sim:
                for figures in (False, True) if a.figures else (False,):
                    try:
                        s = sim_command(path, a.sim_duration, figures) | {"graph": graph, "n": a.sizes[-1]}
                    except RuntimeError as exc:
                        print(f"zenform sim {graph} N = {a.sizes[-1]} failed: {exc}", flush=True)
                        continue
                    sims.append(s)
                    print(f"zenform sim {graph} N = {s['n']}, {a.sim_duration:g} s"
                          f"{'' if figures else ' --no-figures'}: {s['wall_s']:.2f} s wall, "
                          f"peak RSS {s['peak_rss_mib']:.0f} MiB", flush=True)
    doc = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
           "command": "python bench/bench_engine_scale.py " + " ".join(sys.argv[1:] if argv is None else argv),
           "rows": rows, "sim": sims}
    if a.json != "-" and not a.smoke:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    return doc


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
