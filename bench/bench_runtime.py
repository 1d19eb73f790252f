"""Ticks per second of the distributed runtime (Zenoh on loopback) for 4, 8 and 16 followers.

    python bench/bench_runtime.py                      # the paper's FollowerAgent, 2000 ticks, median of 3
    python bench/bench_runtime.py --agent dummy        # a toy agent: the transport alone
    python bench/bench_runtime.py --sizes 4 --ticks 30000 --repeats 1   # the 30 s paper run
    python bench/bench_runtime.py --mode client        # through the router instead of the peer mesh
    python bench/bench_runtime.py --smoke              # seconds: 2 dummy agents, 200 ticks

Writes the JSON document to bench/results/runtime.json (``--json PATH``; ``--json -`` to skip).

Prints a table and then one JSON document. Where a tick's time goes, per agent-tick (mean
over agents): ``wait`` (blocked for the grant and owed states), ``compute`` (``agent.step``),
``send`` (encode + put of the state and the ack); ``coord`` is the coordinator's wait for the
acks per tick. The real agent's reference is the in-process loop of the same agents
(``zenform.runtime.engine.reference`` when present), giving the distributed/reference ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "programs"))

from zenform.runtime.launch.launcher import LOCAL_CLOCK, run_distributed  # noqa: E402
from zenform.runtime.launch.options import Topology  # noqa: E402
from zenform.runtime.lockstep.options import ClockOptions, Timeouts  # noqa: E402


def dummy_scenario(n: int, ticks: int):
    from zenform_dummy_agent import DummyAgent, ring
    return ring(n, ticks), DummyAgent


def real_scenario(n: int, ticks: int):
    """The paper scenario, widened to n followers on a ring (two leader-linked)."""
    from zenform.agents.agent import FollowerAgent
    from zenform.agents.scenario import load_scenario, scenario_from_dict
    base = load_scenario(ROOT / "scenarios" / "paper.toml")
    data = json.loads(json.dumps(base.resolved))
    tick = data["time"]["tick"]
    data["time"]["duration"] = ticks * tick
    if n != base.n_followers:
        a = np.zeros((n, n), dtype=int)
        for i in range(n):
            a[i, (i - 1) % n] = a[i, (i + 1) % n] = 1
        ang = 2 * np.pi * np.arange(n) / n
        data["graph"] = {"adjacency": a.tolist(), "leader": [1, 1] + [0] * (n - 2)}
        data["formation"]["phases_deg"] = list(np.degrees(ang))
        data["followers"]["positions"] = [[1.4 * np.cos(t), 1.4 * np.sin(t), 0.0] for t in ang]
        data["followers"]["velocities"] = [[0.0, 0.0, 0.0]] * n
    return scenario_from_dict(data, source=f"paper widened to {n}"), FollowerAgent


def reference_ticks_per_s(scenario, factory) -> float:
    try:
        from zenform.runtime.engine import reference
        run = getattr(reference, "run_reference", None)
    except ImportError:
        run = None
    t0 = time.perf_counter()
    if run is not None:
        run(scenario)
    else:
        agents = [factory(scenario, i) for i in range(scenario.n_followers)]
        last = [a.initial_broadcast() for a in agents]
        for k in range(scenario.n_ticks):
            held = [np.array([last[j] for j in a.neighbours]).reshape(-1, 6) for a in agents]
            for i, a in enumerate(agents):
                if a.step(k, held[i]):
                    last[i] = a.broadcast()
    return scenario.n_ticks / (time.perf_counter() - t0)


def one(scenario, factory, mode: str = "peer", agents_per_process: int | None = None,
        sync: str = "coordinator") -> dict:
    run = run_distributed(scenario, agent_factory=factory,
                          topology=Topology(mode=mode, agents_per_process=agents_per_process),
                          clock=ClockOptions(sync, Timeouts(LOCAL_CLOCK.timeouts.startup, wait=30.0)))
    t = run.timing
    n_ticks = scenario.n_ticks
    per = {k: statistics.fmean(a.get(k, float("nan")) for a in t["agents"].values()) / n_ticks * 1e6
           for k in ("wait_s", "compute_s", "send_s", "cpu_main_s", "cpu_other_s")}
    coord_cpu = t.get("coordinator_cpu_s", {})
    return {"ticks_per_s": t["ticks_per_s"], "startup_s": t["startup_s"],
            "wait_us": per["wait_s"], "compute_us": per["compute_s"], "send_us": per["send_s"],
            "coord_wait_us": t["coordinator_wait_s"] / n_ticks * 1e6,
            # CPU per agent-tick: the agent's main thread, and its other threads (Zenoh's, the watchdog)
            "cpu_main_us": per["cpu_main_s"], "cpu_other_us": per["cpu_other_s"],
            "coord_cpu_main_us": coord_cpu.get("cpu_main_s", float("nan")) / n_ticks * 1e6,
            "coord_cpu_other_us": coord_cpu.get("cpu_other_s", float("nan")) / n_ticks * 1e6,
            "state_messages": run.traffic["state_messages_sent"],
            "ratio_to_periodic": run.traffic["event_to_periodic_ratio"],   # control plane
            "clock_messages": run.traffic["planes"]["clock"]["messages"],
            "kernel_bytes_per_tick": (run.traffic["kernel_bytes"] or 0) / n_ticks}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agent", choices=["dummy", "real", "both"], default="real")
    ap.add_argument("--mode", choices=["peer", "client", "both"], default="peer")
    ap.add_argument("--smoke", action="store_true", help="2 dummy agents, 200 ticks, once (for a test)")
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "runtime.json"),
                    help="where to write the JSON document ('-' for nowhere)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[4, 8, 16])
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--reference", action="store_true", help="also time the in-process reference")
    a = ap.parse_args(argv)
    if a.smoke:
        a.agent, a.sizes, a.ticks, a.repeats = "dummy", [2], 200, 1
    kinds = ["dummy", "real"] if a.agent == "both" else [a.agent]
    modes = ["peer", "client"] if a.mode == "both" else [a.mode]
    rows = []
    for kind in kinds:
        for n in a.sizes:
          for mode in modes:
            scenario, factory = (dummy_scenario if kind == "dummy" else real_scenario)(n, a.ticks)
            runs = [one(scenario, factory, mode) for _ in range(a.repeats)]
            tps = [r["ticks_per_s"] for r in runs]
            med = sorted(runs, key=lambda r: r["ticks_per_s"])[len(runs) // 2]
            row = {"agent": kind, "mode": mode, "n": n, "ticks": a.ticks, "repeats": a.repeats,
                   "median_ticks_per_s": statistics.median(tps),
                   "min": min(tps), "max": max(tps), "median_run": med}
            if (a.reference or kind == "real") and mode == modes[0]:
                row["reference_ticks_per_s"] = reference_ticks_per_s(scenario, factory)
                row["ratio_to_reference"] = row["median_ticks_per_s"] / row["reference_ticks_per_s"]
            elif "reference_ticks_per_s" in (rows[-1] if rows else {}) and rows[-1]["n"] == n:
                row["reference_ticks_per_s"] = rows[-1]["reference_ticks_per_s"]
                row["ratio_to_reference"] = row["median_ticks_per_s"] / row["reference_ticks_per_s"]
            rows.append(row)
            print_row(row, header=len(rows) == 1)
    out = {"benchmark": "zenform distributed runtime over Zenoh on loopback",
           "argv": sys.argv[1:] if argv is None else argv,
           "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
           "when": time.strftime("%Y-%m-%dT%H:%M:%S"), "rows": rows}
    print(json.dumps(out, indent=1))
    if a.json != "-":
        path = Path(a.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {path}", file=sys.stderr)
    return out


def print_row(r: dict, header: bool) -> None:
    if header:
        print(f"{'agent':6} {'mode':6} {'N':>3} {'ticks/s (min-max)':>22} {'ms/tick':>8} "
              f"{'wait':>7} {'compute':>8} {'send':>6} {'coord':>7} {'msgs/periodic':>13} {'vs ref':>7}")
        print(f"{'':6} {'':6} {'':>3} {'':>22} {'':>8} {'us/agent-tick':>29} {'us/tick':>7}")
    m = r["median_run"]
    ref = f"{r['ratio_to_reference']:.2f}" if "ratio_to_reference" in r else "-"
    print(f"{r['agent']:6} {r['mode']:6} {r['n']:>3} {r['median_ticks_per_s']:>8.0f} ({r['min']:.0f}-{r['max']:.0f})"
          f"{'':>3} {1e3 / r['median_ticks_per_s']:>8.3f} {m['wait_us']:>7.0f} {m['compute_us']:>8.0f} "
          f"{m['send_us']:>6.0f} {m['coord_wait_us']:>7.0f} {m['ratio_to_periodic']:>13.3f} {ref:>7}",
          flush=True)


if __name__ == "__main__":
    main()
