"""Scale mode against the in-process engine: N followers, K per OS process, on a ring and on k_nearest.

    python bench/scale.py                                   # N = 16 64 256 1024, ring and k_nearest, K auto
    python bench/scale.py --sizes 64 256 --graphs ring --k 16 --sync neighbours
    python bench/scale.py --skip-engine --duration 0.3      # the distributed runs only
    python bench/scale.py --smoke                           # seconds: 12 followers, K = 4, 30 ticks
    python bench/scale.py --sizes 16 64 --diff --sync both --faults loss=0.2,delay=2 --skip-engine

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

``--diff``: after each distributed run, the in-process engine on the very same scenario (the
distributed run's duration; also with ``--skip-engine``, which skips only the rate run) and a
bit-for-bit comparison: every series (NaN equal to NaN), every follower's trigger ticks, the
counted state messages (sent and offered, against ``traffic_model.periodic_baseline`` of the
engine's triggers) and, with faults, the fault events. Column ``equal``: ``yes``, or ``NO``
and what differs first. ``--sync both``: one row per clock. ``--faults loss=P,delay=D``: the
scenario's ``[faults]`` table (``delay`` is ``delay_ticks``; any other scalar key as named).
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

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from zenform.agents import graphs  # noqa: E402
from zenform.agents.scenario import scenario_from_dict  # noqa: E402
from zenform.runtime.engine.reference import run_reference  # noqa: E402
from zenform.runtime.launch.launcher import check_agents_per_process, run_distributed  # noqa: E402
from zenform.runtime.launch.options import Topology  # noqa: E402
from zenform.runtime.lockstep.options import ClockOptions, Progress, Timeouts  # noqa: E402
from zenform.runtime.network import faults as fault_record  # noqa: E402
from zenform.runtime.results.diff import compare_array, compare_triggers  # noqa: E402
from zenform.runtime.results.traffic_model import periodic_baseline  # noqa: E402

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


#: ``--faults`` short names of ``[faults]`` keys
FAULT_ALIASES = {"delay": "delay_ticks"}


def build_data(n: int, graph: str, duration: float, seed: int = 0, faults: dict | None = None) -> dict:
    """The scenario data (TOML tables) of ``build``."""
    base = tomllib.loads((ROOT / "scenarios" / "paper.toml").read_text())
    adj = graphs.ring(n, 1) if graph == "ring" else graphs.k_nearest(n, 3, seed)
    adj, b = graphs.with_leader(adj, leader_every=8)
    radius = 0.5 + 0.02 * n
    data = graphs.swarm_data(base, n, adj, b, radius=radius, spacing=min(2 * radius, radius + 1.0))
    data["time"]["duration"] = float(duration)
    if faults:
        data["faults"] = dict(faults)
    return data


def build(n: int, graph: str, duration: float, seed: int = 0, faults: dict | None = None):
    """The paper's law on ``graph`` (``ring``: one each side; ``k_nearest``: k = 3) of n followers,
    each starting at most 1 m outside its place (twice the polygon's radius for small n): the
    paper's stiff law on its Euler substeps diverges in tick 0 from ~10 m off (n = 512).
    ``faults``: the ``[faults]`` table (e.g. ``{"loss": 0.2, "delay_ticks": 2}``)."""
    return scenario_from_dict(build_data(n, graph, duration, seed, faults), f"{graph}-{n}")


def parse_faults(text: str | None) -> dict:
    """``loss=0.2,delay=2`` as a ``[faults]`` table: ``{"loss": 0.2, "delay_ticks": 2}``."""
    out: dict = {}
    for item in filter(None, (p.strip() for p in (text or "").split(","))):
        key, sep, value = item.partition("=")
        if not sep or not value.strip():
            raise argparse.ArgumentTypeError(f"--faults: {item!r} is not KEY=VALUE")
        key = FAULT_ALIASES.get(key.strip(), key.strip())
        try:
            out[key] = int(value) if value.strip().lstrip("-").isdigit() else float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--faults: {key} = {value!r} is not a number") from None
    return out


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


def distributed(sc, per, sync: str) -> tuple[dict, object]:
    """The distributed run's figures and the run itself (``DistributedRun``)."""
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
            "state_messages": run.traffic["state_messages_sent"], "traffic": _in_process(run.traffic)}, run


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


def counted(sc, run, ref) -> dict[str, tuple[int, int]]:
    """The state messages the distributed run counted beside those the engine's triggers imply."""
    model = periodic_baseline(sc, ref.trigger_ticks)
    return {k: (int(run.traffic[k]), int(model[k])) for k in ("state_messages_sent", "state_messages_offered")}


def fault_rows(events) -> np.ndarray:
    """A run's fault events in ``faults.npz`` order ((0, 6) without faults)."""
    return fault_record.event_array([] if events is None else events)


def _tick(k: int | None) -> str:
    return "none" if k is None else str(k)


def _first(arrays, triggers, per_follower, counts, faults) -> str | None:
    """What differs first: the array or trigger list that parts earliest, else a count, else the faults."""
    parted = [(d.first_tick if d.first_tick is not None else -1, d.name, d) for d in arrays if not d.equal]
    if not triggers.equal:
        parted.append((triggers.first_tick if triggers.first_tick is not None else -1, "triggers", triggers))
    if parted:
        tick, name, d = min(parted, key=lambda p: (p[0], p[1]))
        if name == "triggers" and per_follower:
            t = min(per_follower, key=lambda x: x.first_tick)
            return (f"triggers: follower {t.follower}, #{t.index}: tick {_tick(t.tick_a)} distributed, "
                    f"{_tick(t.tick_b)} engine")
        where = f" from tick {tick}" if tick >= 0 else ""
        return f"{name}{where}: {d.note or f'{d.n_differ} entries, max |diff| {d.max_abs:.3g}'}"
    for key, (a, b) in counts.items():
        if a != b:
            return f"{key}: {a} distributed, {b} engine"
    if faults is not None:
        return f"fault events: {faults[0]} distributed, {faults[1]} engine (or their rows)"
    return None


def compare(sc, run, ref) -> dict:
    """The distributed run against the engine's ``ref`` of the same scenario, bit for bit."""
    dist = run.sim_result(sc)
    names = list(ref.series) + [name for name in dist.series if name not in ref.series]
    arrays = [compare_array(name, dist.series.get(name), ref.series.get(name)) for name in names]
    triggers, per_follower = compare_triggers(dist.trigger_ticks, ref.trigger_ticks)
    counts = counted(sc, run, ref)
    ea, eb = fault_rows(run.fault_events), fault_rows(ref.fault_events)
    faults = None if ea.shape == eb.shape and np.array_equal(ea, eb) else (len(ea), len(eb))
    first = _first(arrays, triggers, per_follower, counts, faults)
    return {"equal": first is None, "first": first, "arrays": names, "triggers": int(triggers.shape_b[0]),
            "counts": {k: list(v) for k, v in counts.items()}, "fault_events": [len(ea), len(eb)]}


def diff_row(sc, run) -> dict:
    """``compare`` against a fresh ``run_reference`` of ``sc``, with the engine's wall time."""
    t0 = time.perf_counter()
    ref = run_reference(sc)
    return {**compare(sc, run, ref), "engine_wall_s": time.perf_counter() - t0}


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


def tail(sync: str | None, diff: dict | None) -> str:
    """The ``sync`` and ``equal`` columns (each only when asked for)."""
    out = "" if sync is None else f" {sync:>11}"
    if diff is not None:
        out += " yes" if diff["equal"] else f" NO: {diff['first']}"
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[16, 64, 256, 1024])
    ap.add_argument("--graphs", nargs="+", choices=["ring", "k_nearest"], default=["ring", "k_nearest"])
    ap.add_argument("--k", default="auto", help="agents per process: a whole number or auto")
    ap.add_argument("--sync", choices=["coordinator", "neighbours", "both"], default="neighbours")
    ap.add_argument("--diff", action="store_true",
                    help="compare each distributed run with the in-process engine bit for bit (column equal)")
    ap.add_argument("--faults", type=parse_faults, default={},
                    help="the scenario's [faults] table, e.g. loss=0.2,delay=2 (delay: delay_ticks)")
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
    syncs = ["coordinator", "neighbours"] if a.sync == "both" else [a.sync]
    rows = []
    print(HEAD + tail("sync" if len(syncs) > 1 else None, None) + (" equal" if a.diff else ""), flush=True)
    for n in a.sizes:
        for graph in a.graphs:
            e = None
            for sync in syncs:
                sc = build(n, graph, a.duration, faults=a.faults)
                d, run = distributed(sc, per, sync)
                diff = diff_row(sc, run) if a.diff else None
                del run
                if e is None:
                    e = {} if a.skip_engine else engine(build(n, graph, a.engine_duration, faults=a.faults))
                rows.append({"graph": graph, "n": n, "sync": sync, "faults": a.faults, "distributed": d, "engine": e,
                             **({"diff": diff, "equal": diff["equal"]} if diff is not None else {})})
                print(line(graph, n, d, e) + tail(sync if len(syncs) > 1 else None, diff), flush=True)
    doc = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
           "command": "python bench/scale.py " + " ".join(sys.argv[1:] if argv is None else argv), "rows": rows}
    if a.json != "-" and not a.smoke:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    return 0 if all(r.get("equal", True) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
