"""Scale mode: 64 and 128 followers, K agents per OS process, on a chosen graph.

    python bench/scale.py                                   # 64 and 128 followers, K = 16, ring, 0.2 s
    python bench/scale.py --sizes 64 --k 8 --graph k_nearest --duration 0.5
    python bench/scale.py --graph random_geometric --radius 0.25
    python bench/scale.py --smoke                           # seconds: 6 followers, K = 3, 20 ticks

Scenarios are built in code (``zenform.agents.graphs``): the paper's law and gains
(``scenarios/paper.toml``), a rotating polygon of N phases, followers at rest on a circle.
Prints, per size: processes, ticks/s (the coordinator's, start-up excluded), start-up time,
state messages, and memory: the peak RSS of each agent process (VmHWM, sampled from /proc
while it runs) divided by the agents it hosts; the launcher's (router + coordinator) RSS
separately. Writes JSON to bench/results/scale.json (``--json PATH``; ``--json -`` to skip).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from zenform.agents import graphs  # noqa: E402
from zenform.agents.scenario import scenario_from_dict  # noqa: E402
from zenform.runtime.launch.launcher import run_distributed  # noqa: E402
from zenform.runtime.launch.options import Topology  # noqa: E402
from zenform.runtime.lockstep.options import ClockOptions, Timeouts  # noqa: E402


def build(n: int, graph: str, *, duration: float, k_graph: int, radius: float, seed: int):
    base = tomllib.loads((ROOT / "scenarios" / "paper.toml").read_text())
    if graph == "ring":
        adj, b = graphs.with_leader(graphs.ring(n, k_graph), leader_every=8)
    elif graph == "k_nearest":
        adj, b = graphs.with_leader(graphs.k_nearest(n, k_graph, seed), leader_every=8)
    else:
        adj, b = graphs.with_leader(graphs.random_geometric(n, radius, seed), leader_every=8)
    data = graphs.swarm_data(base, n, adj, b, radius=0.5 + 0.02 * n)
    data["time"]["duration"] = float(duration)
    return scenario_from_dict(data, f"{graph}-{n}")


def _status_kib(pid: int, field: str) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


class _Sampler(threading.Thread):
    """Keeps the largest VmHWM (peak RSS) seen for each pid until stopped."""

    def __init__(self):
        super().__init__(daemon=True)
        self.pids: dict[int, dict] = {}
        self.peak: dict[int, int] = {}
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.wait(0.1):
            self.sample()

    def sample(self) -> None:
        for pid in list(self.pids):
            v = _status_kib(pid, "VmHWM")
            if v is not None:
                self.peak[pid] = max(v, self.peak.get(pid, 0))


def one(n: int, k: int, graph: str, *, duration: float, k_graph: int, radius: float, seed: int,
        mode: str) -> dict:
    sc = build(n, graph, duration=duration, k_graph=k_graph, radius=radius, seed=seed)
    sampler = _Sampler()

    def started(info):
        for p in info["processes"]:
            sampler.pids[int(p["pid"])] = p
        sampler.start()

    t0 = time.monotonic()
    try:
        run = run_distributed(sc, topology=Topology(mode=mode, agents_per_process=k),
                              clock=ClockOptions(timeouts=Timeouts(startup=600.0, wait=60.0)), on_start=started)
    finally:
        sampler.halt.set()
    wall = time.monotonic() - t0
    per_agent = []
    launcher_kib = None
    for pid, p in sampler.pids.items():
        if p["role"] == "agents" or p["role"] == "agent":
            hosted = len(p.get("indices", [p.get("index")]))
            if pid in sampler.peak:
                per_agent.append(sampler.peak[pid] / hosted)
        elif pid == os.getpid():
            launcher_kib = _status_kib(pid, "VmHWM")
    n_proc = sum(1 for p in run.processes if p["role"] in ("agent", "agents"))
    edges = int((sc.adjacency > 0).sum())
    return {"n": n, "k": k, "graph": graph, "edges": edges, "processes": n_proc, "mode": mode,
            "ticks": int(sc.n_ticks), "ticks_per_s": run.timing["ticks_per_s"],
            "startup_s": run.timing["startup_s"], "wall_s": wall,
            "state_messages": run.traffic["state_messages_sent"],
            "state_delivered": run.traffic["state_messages_delivered"],
            "rss_per_agent_mib": (sum(per_agent) / len(per_agent) / 1024) if per_agent else None,
            "rss_per_process_mib": ([round(sampler.peak[p] / 1024, 1) for p in sampler.peak if p != os.getpid()]),
            "launcher_rss_mib": None if launcher_kib is None else launcher_kib / 1024}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--k", type=int, default=16, help="agents per process")
    ap.add_argument("--graph", choices=sorted(graphs.SWARM_GRAPHS), default="ring")
    ap.add_argument("--k-graph", type=int, default=2, help="ring: neighbours per side; k_nearest: k")
    ap.add_argument("--radius", type=float, default=0.2, help="random_geometric radius (unit square)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=0.2, help="simulated seconds (1,000 ticks/s)")
    ap.add_argument("--mode", choices=["client", "peer"], default="client")
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "scale.json"))
    a = ap.parse_args(argv)
    if a.smoke:
        a.sizes, a.k, a.duration = [6], 3, 0.02
    rows = []
    print(f"{'N':>5} {'K':>3} {'procs':>5} {'graph':>16} {'edges':>6} {'ticks/s':>8} {'start s':>8} "
          f"{'states':>7} {'MiB/agent':>9} {'launcher MiB':>12}", flush=True)
    for n in a.sizes:
        r = one(n, a.k, a.graph, duration=a.duration, k_graph=a.k_graph, radius=a.radius,
                seed=a.seed, mode=a.mode)
        rows.append(r)
        mem = "-" if r["rss_per_agent_mib"] is None else f"{r['rss_per_agent_mib']:.1f}"
        lm = "-" if r["launcher_rss_mib"] is None else f"{r['launcher_rss_mib']:.0f}"
        print(f"{n:>5} {a.k:>3} {r['processes']:>5} {a.graph:>16} {r['edges']:>6} "
              f"{r['ticks_per_s']:>8.1f} {r['startup_s']:>8.1f} {r['state_messages']:>7} {mem:>9} {lm:>12}",
              flush=True)
    doc = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
           "command": "python bench/scale.py " + " ".join(sys.argv[1:] if argv is None else argv),
           "rows": rows}
    if a.json != "-" and not a.smoke:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
