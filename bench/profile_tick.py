"""Where a distributed tick's time goes: CPU per agent-tick by thread, and (with py-spy) by line.

    python bench/profile_tick.py                           # N = 4, one process per follower, peer mode
    python bench/profile_tick.py --n 16 --per-process 4 --mode client
    python bench/profile_tick.py --n 64 --per-process auto --sync neighbours   # the launcher's K
    python bench/profile_tick.py --py-spy                  # also sample every process (pip install py-spy)
    python bench/profile_tick.py --agent dummy             # the runtime alone (toy agent)
    python bench/profile_tick.py --sync neighbours         # ticks started by the neighbours' messages

One run of the paper's law (bench/bench_runtime.py's ``real_scenario``). Prints, per
agent-tick: wall time blocked, computing and sending (the agents' own clocks), and the CPU
of the agent's main thread (decode, ``agent.step``, encode, put) against its other threads
(Zenoh's receive / transmit / timer threads and the watchdog), read from
/proc/self/task by ``zenform.runtime.lockstep.cpu``; and the coordinator's the same way (per tick).
The machine's CPU budget per tick is ``cores / ticks_per_s``: when the sum of all CPU per
tick comes near it, the run is CPU-bound and only less CPU per agent-tick makes it faster.

With ``--py-spy`` the run is sampled by ``py-spy record --subprocesses`` and the Python
lines of the agents' main threads that hold the most samples are listed (time inside a
native call such as a Zenoh ``put`` counts on the line that makes the call).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))


def _per_process(text: str) -> int | str:
    return "auto" if text == "auto" else int(text)


def measure(n: int, ticks: int, mode: str, per_process: int | str, agent: str,
            sync: str = "coordinator") -> dict:
    import bench_runtime

    from zenform.runtime.launch.options import auto_per_process, usable_cores
    if per_process == "auto":
        per_process = auto_per_process(n, usable_cores())
    make = bench_runtime.real_scenario if agent == "real" else bench_runtime.dummy_scenario
    scenario, factory = make(n, ticks)
    r = bench_runtime.one(scenario, factory, mode, per_process if per_process > 1 else None, sync)
    k = max(per_process, 1)
    # a scale-mode process's main thread serves K agents: per agent, divide by K
    r["cpu_main_per_agent_us"] = r["cpu_main_us"] / k
    r["cpu_other_per_agent_us"] = r["cpu_other_us"] / k
    r["cpu_per_tick_us"] = n * (r["cpu_main_per_agent_us"] + r["cpu_other_per_agent_us"]) \
        + r["coord_cpu_main_us"] + r["coord_cpu_other_us"]
    r["cpu_budget_per_tick_us"] = (os.cpu_count() or 1) / r["ticks_per_s"] * 1e6
    r.update(n=n, ticks=ticks, mode=mode, per_process=k, agent=agent, sync=sync)
    return r


def report(r: dict) -> str:
    lines = [f"N = {r['n']}, {r['per_process']} per process, {r['mode']} mode, {r['sync']} sync, {r['agent']} agent, "
             f"{r['ticks']} ticks: {r['ticks_per_s']:.0f} ticks/s",
             f"  agent wall per tick: blocked {r['wait_us']:.0f} us, computing {r['compute_us']:.0f} us, "
             f"sending {r['send_us']:.0f} us",
             f"  agent CPU per tick: main thread {r['cpu_main_per_agent_us']:.0f} us, "
             f"Zenoh + watchdog threads {r['cpu_other_per_agent_us']:.0f} us",
             f"  coordinator CPU per tick: main thread {r['coord_cpu_main_us']:.0f} us, "
             f"other threads {r['coord_cpu_other_us']:.0f} us (client mode: the router's work too)",
             f"  all CPU per tick {r['cpu_per_tick_us']:.0f} us of a budget of "
             f"{r['cpu_budget_per_tick_us']:.0f} us ({os.cpu_count()} cores / ticks per s): "
             f"{100 * r['cpu_per_tick_us'] / r['cpu_budget_per_tick_us']:.0f}% busy"]
    return "\n".join(lines)


def hot_lines(raw: Path, top: int = 15) -> list[tuple[float, str]]:
    """The leaf Python frames of the agents' main threads in py-spy's raw output, by share."""
    counts, total = collections.Counter(), 0
    for line in raw.read_text().splitlines():
        stack, _, n = line.rpartition(" ")
        if "phases (" not in stack and "run_nodes (" not in stack:   # a node's generator, or its driver's
            continue
        total += int(n)
        counts[stack.split(";")[-1]] += int(n)
    return [(100.0 * c / total, f) for f, c in counts.most_common(top)] if total else []


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4)
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--mode", choices=["peer", "client"], default="peer")
    ap.add_argument("--per-process", type=_per_process, default=1,
                    help="agents per process (scale mode if > 1; auto: the launcher's rule)")
    ap.add_argument("--agent", choices=["real", "dummy"], default="real")
    ap.add_argument("--sync", choices=["coordinator", "neighbours"], default="coordinator")
    ap.add_argument("--py-spy", action="store_true", help="sample the run with py-spy (must be installed)")
    ap.add_argument("--json", default="-", help="write the figures here ('-': nowhere)")
    a = ap.parse_args(argv)
    if not a.py_spy:
        r = measure(a.n, a.ticks, a.mode, a.per_process, a.agent, a.sync)
    else:
        spy = shutil.which("py-spy")
        if spy is None:
            sys.exit("py-spy is not installed: pip install py-spy")
        with tempfile.TemporaryDirectory() as tmp:
            raw, out = Path(tmp) / "raw.txt", Path(tmp) / "r.json"
            child = [sys.executable, __file__, "--n", str(a.n), "--ticks", str(a.ticks), "--mode", a.mode,
                     "--per-process", str(a.per_process), "--agent", a.agent, "--sync", a.sync,
                     "--json", str(out)]
            subprocess.run([spy, "record", "--subprocesses", "--rate", "500", "--format", "raw",
                            "-o", str(raw), "--", *child], check=True, capture_output=True)
            r = json.loads(out.read_text())
            r["py_spy_hot_lines"] = hot_lines(raw)
    print(report(r))
    for share, frame in r.get("py_spy_hot_lines", []):
        print(f"  {share:5.1f}%  {frame}")
    if a.json != "-":
        Path(a.json).write_text(json.dumps(r, indent=1) + "\n")
    return r


if __name__ == "__main__":
    main()
