"""Load and soak figures for the distributed runtime (not part of the default test run).

    python bench/soak.py soak    [--ticks 300000] [--every 5]   memory of every process, flat?
    python bench/soak.py many    [--followers 32] [--ticks 200]  N followers on this machine
    python bench/soak.py foreign [--ticks 3000]                  clock rate under a garbage flood

``soak``: the paper scenario (real ``FollowerAgent``, 4 followers) for ``--ticks`` ticks;
VmRSS of the launcher (router + coordinator) and of every agent is read from
``/proc/PID/status`` every ``--every`` s; growth = (last sample before the last tick - the
sample at the end of warm-up) / the warm-up sample, warm-up = the first 10% of the ticks (at
least 30 s of them). ``many``: a ring where follower i hears i-1, i+1, i-2 and i+2, every
eighth follower leader-linked, a rotating polygon. ``foreign``: the same paper run twice,
alone and with a rogue process putting random bytes on every agent's state and ack key and
on the grant key as fast as it can; reports both tick rates and their ratio. Every command
prints one JSON object. ``--dummy`` uses the tests' cheap agent instead (for the smoke test).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "programs"))     # the dummy agent and the rogue

from zenform.agents.scenario import load_scenario  # noqa: E402
from zenform.runtime.launch.launcher import run_distributed  # noqa: E402
from zenform.runtime.lockstep.options import ClockOptions, Progress, Timeouts  # noqa: E402

PAPER = ROOT / "scenarios" / "paper.toml"
RING6 = ROOT / "scenarios" / "ring6.toml"


def rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _scenario(ticks: int, dummy: bool, n: int | None = None):
    if dummy:
        from zenform_dummy_agent import DummyAgent, ring
        return ring(n or 4, ticks), DummyAgent
    if n is None:
        return load_scenario(PAPER, [f"time.duration={ticks / 1000}"]), "zenform.agents.agent:FollowerAgent"
    return ring_scenario(n, ticks), "zenform.agents.agent:FollowerAgent"


def ring_scenario(n: int, ticks: int):
    """``n`` followers: i hears i-1, i+1, i-2, i+2; every eighth leader-linked; a polygon."""
    import math
    adj = [[1 if (j - i) % n in (1, 2, n - 1, n - 2) and i != j else 0 for j in range(n)] for i in range(n)]
    leader = [1 if i % 8 == 0 else 0 for i in range(n)]
    phases = [360.0 * i / n for i in range(n)]
    pos = [[round(1.5 * math.cos(2 * math.pi * i / n), 4), round(1.5 * math.sin(2 * math.pi * i / n), 4), 0]
           for i in range(n)]
    return load_scenario(RING6, [f"time.duration={ticks / 1000}", f"graph.adjacency={adj}",
                                 f"graph.leader={leader}", f"formation.phases_deg={phases}",
                                 f"followers.positions={pos}", f"followers.velocities={[[0, 0, 0]] * n}"])


def soak(ticks: int, every: float, dummy: bool = False) -> dict:
    scenario, factory = _scenario(ticks, dummy)
    samples: list[tuple[float, int, dict]] = []
    state = {"tick": 0, "pids": {}, "stop": threading.Event()}

    def on_start(info):
        state["pids"] = {("launcher" if p["role"] != "agent" else f"agent {p['index']}"): p["pid"]
                         for p in info["processes"]}

        def sample():
            while not state["stop"].wait(every):
                samples.append((time.monotonic(), state["tick"],
                                {name: rss_kib(pid) for name, pid in state["pids"].items()}))
        threading.Thread(target=sample, daemon=True).start()

    def progress(d):
        state["tick"] = d["tick"]

    t0 = time.monotonic()
    try:
        run = run_distributed(scenario, agent_factory=factory, progress=Progress(progress, interval=0.5),
                              on_start=on_start)
    finally:
        state["stop"].set()
    # only samples taken while the clock was still advancing: after the last tick the
    # agents pack and ship their whole histories (tens of MB each), which is not growth
    # (and while every process is still there: rss_kib is None for one that has exited, and
    # forked agents exit within milliseconds of the last tick, before its progress report)
    during = [s for prev, s in zip(samples, samples[1:]) if 0 < s[1] < ticks and s[1] > prev[1]
              and None not in s[2].values()]
    warm_tick = max(ticks // 10, min(30_000, ticks // 2))
    warm = [s for s in during if s[1] >= warm_tick]
    growth = {}
    if len(warm) >= 2:
        for name in warm[0][2]:
            w0, w1 = warm[0][2][name], warm[-1][2][name]
            peak = max(s[2][name] for s in warm)
            growth[name] = {"warm_kib": w0, "last_kib": w1, "peak_kib": peak,
                            "growth": (w1 - w0) / w0, "peak_growth": (peak - w0) / w0}
    return {"command": "soak", "ticks": ticks, "wall_s": time.monotonic() - t0,
            "ticks_per_s": run.timing["ticks_per_s"], "samples": len(samples), "warm_up_tick": warm_tick,
            "max_growth": max((g["growth"] for g in growth.values()), default=None),
            "max_peak_growth": max((g["peak_growth"] for g in growth.values()), default=None),
            "processes": growth, "rejected": run.traffic["rejected"]}


def many(n: int, ticks: int, dummy: bool = False) -> dict:
    scenario, factory = _scenario(ticks, dummy, n)
    t0 = time.monotonic()
    run = run_distributed(scenario, agent_factory=factory, clock=ClockOptions(timeouts=Timeouts(startup=600.0)))
    return {"command": "many", "followers": n, "ticks": ticks, "wall_s": time.monotonic() - t0,
            "startup_s": run.timing["startup_s"], "ticks_per_s": run.timing["ticks_per_s"],
            "state_messages": run.traffic["state_messages_sent"], "rejected": run.traffic["rejected"]}


def foreign(ticks: int, dummy: bool = False, pause: float = 0.0) -> dict:
    from zenform_rogue import rogue_main
    scenario, factory = _scenario(ticks, dummy)
    ctx = mp.get_context("spawn")
    alone = run_distributed(scenario, agent_factory=factory)
    stop, sent = ctx.Event(), ctx.Value("q", 0)
    box: dict = {}

    def on_start(info):
        box["p"] = ctx.Process(target=rogue_main, args=(info["endpoint"], info["run_id"],
                                                       scenario.n_followers, stop, sent),
                               kwargs={"mode": "garbage", "pause": pause}, daemon=True)
        box["p"].start()

    t_on = time.monotonic()
    try:
        flooded = run_distributed(scenario, agent_factory=factory, on_start=on_start)
    finally:
        stop.set()
        box["p"].join(timeout=10)
        if box["p"].is_alive():
            box["p"].kill()
            box["p"].join()
    wall = time.monotonic() - t_on
    a, f = alone.timing["ticks_per_s"], flooded.timing["ticks_per_s"]
    return {"command": "foreign", "ticks": ticks, "ticks_per_s_alone": a, "ticks_per_s_flooded": f,
            "slowdown": a / f, "rogue_puts": sent.value, "rogue_puts_per_s": sent.value / wall,
            "rejected": flooded.traffic["rejected"], "rejected_total": flooded.traffic["rejected_total"]}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("command", choices=["soak", "many", "foreign"])
    ap.add_argument("--ticks", type=int)
    ap.add_argument("--every", type=float, default=5.0)
    ap.add_argument("--followers", type=int, default=32)
    ap.add_argument("--dummy", action="store_true")
    a = ap.parse_args(argv)
    if a.command == "soak":
        out = soak(a.ticks or 300_000, a.every, a.dummy)
    elif a.command == "many":
        out = many(a.followers, a.ticks or 200, a.dummy)
    else:
        out = foreign(a.ticks or 3000, a.dummy)
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
