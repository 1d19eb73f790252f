"""Scale mode against the in-process engine: N followers, K per OS process, on a ring and on k_nearest.

    python bench/scale.py                                   # N = 16 64 256 1024, ring and k_nearest, K auto
    python bench/scale.py --sizes 64 256 --graphs ring --k 16 --sync neighbours
    python bench/scale.py --skip-engine --duration 0.3      # the distributed runs only
    python bench/scale.py --smoke                           # seconds: 12 followers, K = 4, 30 ticks

Scenarios are built in code (``zenform.agents.graphs``): the paper's law and gains
(``scenarios/paper.toml``), a ring (each follower hears one on each side) or k_nearest
(k = 3), a rotating polygon of N phases, followers at rest on a circle. For each size and
graph, in the same run: the distributed run (``run_distributed``, client mode, K per
process: ``--k``, default ``auto``) and the in-process engine (``run_reference``, the lanes)
on the same scenario.

Figures, all steady state (between the first and the last progress report, so start-up and
the end are left out): ticks/s and agent-ticks/s of both and their ratio; CPU per agent-tick,
whole machine (/proc/stat, so other load on the machine counts too) and of the run's own
processes (/proc/PID/stat of the launcher and the agent processes); the law's own compute
per agent-tick (the agents' ``compute_s``: the scalar or group step inside the node) and the
engine's CPU per agent-tick; start-up (launch to the first tick; the coordinator's
``startup_s``) and wall time; peak memory: the sum of every process's peak RSS (VmHWM). JSON
to bench/results/scale.json (``--json PATH``; ``--json -`` to skip).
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
from zenform.runtime.engine.reference import run_reference  # noqa: E402
from zenform.runtime.launch.launcher import check_agents_per_process, run_distributed  # noqa: E402
from zenform.runtime.launch.options import Topology  # noqa: E402
from zenform.runtime.lockstep.options import ClockOptions, Progress, Timeouts  # noqa: E402

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


def build(n: int, graph: str, duration: float, seed: int = 0):
    """The paper's law on ``graph`` (``ring``: one each side; ``k_nearest``: k = 3) of n followers,
    each starting at most 1 m outside its place (twice the polygon's radius for small n): the
    paper's stiff law on its Euler substeps diverges in tick 0 from ~10 m off (n = 512)."""
    base = tomllib.loads((ROOT / "scenarios" / "paper.toml").read_text())
    adj = graphs.ring(n, 1) if graph == "ring" else graphs.k_nearest(n, 3, seed)
    adj, b = graphs.with_leader(adj, leader_every=8)
    radius = 0.5 + 0.02 * n
    data = graphs.swarm_data(base, n, adj, b, radius=radius, spacing=min(2 * radius, radius + 1.0))
    data["time"]["duration"] = float(duration)
    return scenario_from_dict(data, f"{graph}-{n}")


def machine_busy_s() -> float:
    """CPU seconds the whole machine has been busy (/proc/stat: all but idle and iowait)."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    return (sum(v[:8]) - v[3] - v[4]) * TICK_S


def process_cpu_s(pid: int) -> float:
    """utime + stime of ``pid`` (0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) * TICK_S


def peak_rss_kib(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


class Watch(threading.Thread):
    """The run's processes: their peak RSS (sampled every 0.1 s) and CPU at each snapshot."""

    def __init__(self):
        super().__init__(daemon=True)
        self.pids: set[int] = {os.getpid()}
        self.peak: dict[int, int] = {}
        self.cpu: dict[int, float] = {}
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.wait(0.1):
            self.sample()

    def sample(self) -> None:
        for pid in list(self.pids):
            self.peak[pid] = max(self.peak.get(pid, 0), peak_rss_kib(pid))
            cpu = process_cpu_s(pid)
            if cpu > 0:
                self.cpu[pid] = cpu

    def own_cpu_s(self) -> float:
        self.sample()
        return sum(self.cpu.values())


def steady(snaps: list[tuple[float, int, float, float]], n: int) -> dict:
    """Rates between the first and last snapshot (time, ticks done, machine CPU, own CPU)."""
    if len(snaps) < 2 or snaps[-1][1] <= snaps[0][1]:
        return {"ticks_per_s": None, "agent_ticks_per_s": None, "machine_cpu_us": None, "own_cpu_us": None}
    (t0, k0, m0, o0), (t1, k1, m1, o1) = snaps[0], snaps[-1]
    at = (k1 - k0) * n
    return {"ticks_per_s": (k1 - k0) / (t1 - t0), "agent_ticks_per_s": at / (t1 - t0),
            "machine_cpu_us": (m1 - m0) / at * 1e6, "own_cpu_us": (o1 - o0) / at * 1e6}


def distributed(sc, per, sync: str) -> dict:
    n = int(sc.n_followers)
    watch = Watch()
    snaps: list = []

    def report(d: dict) -> None:
        snaps.append((time.perf_counter(), int(d["tick"]), machine_busy_s(), watch.own_cpu_s()))

    def started(info: dict) -> None:
        watch.pids.update(int(p["pid"]) for p in info["processes"] if p.get("pid"))
        watch.start()

    t0 = time.perf_counter()
    try:
        run = run_distributed(sc, topology=Topology(agents_per_process=per),
                              clock=ClockOptions(sync, Timeouts(startup=900.0, wait=120.0)),
                              progress=Progress(report, 0.25), on_start=started)
    finally:
        watch.halt.set()
    wall = time.perf_counter() - t0
    agents = run.timing["agents"].values()
    compute = sum(a["compute_s"] for a in agents) / (n * int(sc.n_ticks)) * 1e6
    k = check_agents_per_process(sc, per)
    rates = steady(snaps, n)
    if len(snaps) < 2:           # too short for two reports: the coordinator's rate, no CPU figures
        tps = run.timing["ticks_per_s"]
        rates.update(ticks_per_s=tps, agent_ticks_per_s=None if tps is None else tps * n)
    return {"k": k, "processes": -(-n // k), **rates, "startup_s": run.timing["startup_s"],
            "wall_s": wall, "law_compute_us": compute, "peak_rss_mib": sum(watch.peak.values()) / 1024,
            "state_messages": run.traffic["state_messages_sent"], "traffic": _in_process(run.traffic)}


def _in_process(traffic: dict) -> dict:
    """What traffic.json says stayed in-process and crossed a socket (when it says so)."""
    return {k: traffic[k] for k in ("state_messages_in_process", "state_messages_over_socket") if k in traffic}


def engine(sc) -> dict:
    """The in-process engine on ``sc``: steady rates from its progress reports."""
    n = int(sc.n_followers)
    snaps: list = []

    def report(done: int, total: int, sent: int) -> None:
        snaps.append((time.perf_counter(), done, machine_busy_s(), time.process_time()))

    t0 = time.perf_counter()
    run_reference(sc, progress=report)
    wall = time.perf_counter() - t0
    out = steady(snaps, n)
    whole = n * int(sc.n_ticks) / wall
    return {"wall_s": wall, "first_report_s": snaps[0][0] - t0 if snaps else None, "whole_run_agent_ticks_per_s": whole,
            **out, "peak_rss_mib": peak_rss_kib(os.getpid()) / 1024}


HEAD = (f"{'graph':>9} {'N':>5} {'K':>4} {'procs':>5} {'ticks/s':>8} {'agent-t/s':>10} {'engine':>9} {'ratio':>6} "
        f"{'CPU us/at':>9} {'own':>6} {'law us':>7} {'eng us':>7} {'start s':>8} {'wall s':>7} {'peak MiB':>9}")


def line(graph: str, n: int, d: dict, e: dict) -> str:
    def f(v, spec):
        return "-" if v is None else format(v, spec)
    eng = e.get("agent_ticks_per_s") or e.get("whole_run_agent_ticks_per_s")
    ratio = None if not eng or d["agent_ticks_per_s"] is None else d["agent_ticks_per_s"] / eng
    return (f"{graph:>9} {n:>5} {d['k']:>4} {d['processes']:>5} {f(d['ticks_per_s'], '8.1f')} "
            f"{f(d['agent_ticks_per_s'], '10.0f')} {f(eng, '9.0f')} {f(ratio, '6.3f')} "
            f"{f(d['machine_cpu_us'], '9.0f')} {f(d['own_cpu_us'], '6.0f')} {f(d['law_compute_us'], '7.1f')} "
            f"{f(e.get('own_cpu_us'), '7.1f')} {f(d['startup_s'], '8.1f')} {f(d['wall_s'], '7.1f')} "
            f"{f(d['peak_rss_mib'], '9.0f')}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[16, 64, 256, 1024])
    ap.add_argument("--graphs", nargs="+", choices=["ring", "k_nearest"], default=["ring", "k_nearest"])
    ap.add_argument("--k", default="auto", help="agents per process: a whole number or auto")
    ap.add_argument("--sync", choices=["coordinator", "neighbours"], default="neighbours")
    ap.add_argument("--duration", type=float, default=0.3, help="simulated seconds of the distributed run")
    ap.add_argument("--engine-duration", type=float, default=1.0,
                    help="simulated seconds of the engine's run (its reports come every 512 ticks)")
    ap.add_argument("--skip-engine", action="store_true")
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "scale.json"))
    a = ap.parse_args(argv)
    if a.smoke:
        a.sizes, a.graphs, a.k, a.duration, a.engine_duration = [12], ["ring"], "4", 0.03, 0.03
    per = a.k if a.k == "auto" else int(a.k)
    rows = []
    print(HEAD, flush=True)
    for n in a.sizes:
        for graph in a.graphs:
            d = distributed(build(n, graph, a.duration), per, a.sync)
            e = {} if a.skip_engine else engine(build(n, graph, a.engine_duration))
            rows.append({"graph": graph, "n": n, "sync": a.sync, "distributed": d, "engine": e})
            print(line(graph, n, d, e), flush=True)
    doc = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
           "command": "python bench/scale.py " + " ".join(sys.argv[1:] if argv is None else argv), "rows": rows}
    if a.json != "-" and not a.smoke:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
