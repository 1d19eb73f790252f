"""zenform side by side with its peers, in one run on one machine: prints a table, writes JSON.

    python bench/bench_all.py                 # the full comparison (several minutes)
    python bench/bench_all.py --smoke         # tiny sizes, seconds (used by a test)
    python bench/bench_all.py --sizes 4 8 --repeats 1 --skip helics

Rows (ticks per second are medians of ``--repeats`` runs, with min-max):
- reference engine: agent-substeps/s of the compiled kernel and of the numpy reference
  (bench/bench_engine.py's runs, short durations);
- zenform distributed runtime, the paper's law (``FollowerAgent``), N followers: the paper
  scenario for N = 4, for other N the paper scenario with a ring graph
  (bench/bench_runtime.py's ``real_scenario`` and ``one``), in peer and client mode, with
  one process per follower and in scale mode with K followers per process (``--per-process``,
  default 1 4 8; each follower is still its own Zenoh session on its own keys), each under the
  coordinator's grant per tick and under neighbour synchronisation (``--sync``);
- HELICS (bench/peers/helics_lockstep.py): one value federate per process, zmq, ipc and tcp
  cores, the fastest reported; skipped when ``helics`` is not installed (``.[bench]``);
- a bare Zenoh barrier (bench/peers/zenoh_barrier.py): the ceiling for a Python
  process-per-agent design, peer mesh and client mode;
- ratios zenform / HELICS and zenform / barrier per N (best configuration of each);
- traffic of one short zenform run (its ``traffic.json``): bytes per state message
  (application payload and what the kernel moved), messages per tick, event-triggered
  against periodic broadcast.

The peers' lock-step job does a toy step per tick; zenform's agents run the paper's law
(about 40 us of compute per agent-tick), so the ratios include that compute.
Writes bench/results/all.json (``--json PATH``; ``-`` for nowhere; ``--smoke`` writes
bench/results/all-smoke.json unless told otherwise).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "bench" / "peers"))

import bench_engine  # noqa: E402
import bench_runtime  # noqa: E402
import helics_lockstep  # noqa: E402
import zenoh_barrier  # noqa: E402
from _common import SIZES, summarize  # noqa: E402

from zenform.runtime.errors import RunAborted, TransportError  # noqa: E402

PARTS = ("engine", "zenform", "helics", "barrier", "traffic")
# ticks per run for each N: about the same wall time per run, the whole run within ~10 min
DEFAULT_TICKS = {4: 2000, 8: 1500, 16: 1000, 32: 600}


def ticks_for(n: int, fixed: int | None) -> int:
    return fixed if fixed else DEFAULT_TICKS.get(n, max(300, 8000 // max(n, 1)))


# ---------------------------------------------------------------- reference engine

def engine_part(short: float) -> dict:
    """Agent-substeps/s, compiled kernel (best of 3) and numpy reference (one run)."""
    sets = [f"time.duration={short}"]
    bench_engine._run(sets, True)                     # loads the kernels from numba's cache
    c_wall, c_sub = min(bench_engine._run(sets, True) for _ in range(3))
    n_wall, n_sub = bench_engine._run(sets, False)
    c, n = c_sub / c_wall, n_sub / n_wall
    return {"scenario": "scenarios/paper.toml", "duration_s": short,
            "compiled_substeps_per_s": c, "numpy_substeps_per_s": n, "speedup": c / n}


# ---------------------------------------------------------------- zenform runtime

def config_name(mode: str, k: int, sync: str = "coordinator") -> str:
    """``peer`` / ``client`` for one process per follower, ``peer, 4/proc`` in scale mode,
    ``+ nbr sync`` under neighbour synchronisation."""
    name = mode if k == 1 else f"{mode}, {k}/proc"
    return name if sync == "coordinator" else f"{name}, nbr sync"


def configs(n: int, modes, per_process, syncs) -> list[tuple[str, int, str]]:
    """(mode, K, sync) for N followers: K above N becomes N (all in one process), once."""
    out = []
    for sync in syncs:
        for k in per_process:
            for m in modes:
                c = (m, min(k, n), sync)
                if c not in out:
                    out.append(c)
    return out


def zenform_part(sizes, modes, ticks, repeats, agent: str, log, per_process=(1,),
                 syncs=("coordinator",)) -> dict:
    """Every (mode, agents per process K, sync) configuration; K = 1 is one process per
    follower, K > 1 scale mode (``--agents-per-process K``); sync ``coordinator`` (a grant
    per tick) or ``neighbours`` (``--sync neighbours``)."""
    rows = []
    for n in sizes:
        t = ticks_for(n, ticks)
        make = bench_runtime.real_scenario if agent == "real" else bench_runtime.dummy_scenario
        scenario, factory = make(n, t)
        for mode, k, sync in configs(n, modes, per_process, syncs):
            vals, runs, errors = [], [], []
            for _ in range(repeats):
                try:
                    r = bench_runtime.one(scenario, factory, mode, k if k > 1 else None, sync)
                    runs.append(r)
                    vals.append(r["ticks_per_s"])
                except RunAborted:
                    raise                 # Ctrl-C / SIGTERM: stop the whole benchmark
                except (TransportError, TimeoutError) as exc:  # reported; the others still count
                    vals.append(None)
                    errors.append(f"{type(exc).__name__}: {exc}")
            row = {"n": n, "mode": mode, "agents_per_process": k, "sync": sync,
                   "config": config_name(mode, k, sync),
                   "agent": agent, "ticks": t, "repeats": repeats, **summarize(vals), "errors": errors}
            if runs:
                med = sorted(runs, key=lambda r: r["ticks_per_s"])[len(runs) // 2]
                row["median_run"] = med
            rows.append(row)
            log(f"zenform {row['config']:14} N={n:<3} {_fmt(row)} ticks/s"
                + (f"  errors: {errors[0]}" if errors else ""))
    return {"system": "zenform", "agent": agent, "rows": rows, "best": _best(rows, sizes, "config")}


# ---------------------------------------------------------------- peers

def helics_part(sizes, cores, ticks, repeats, log) -> dict:
    rows = []
    for n in sizes:
        sub = helics_lockstep.bench([n], cores, ticks_for(n, ticks), repeats, log=log)
        rows += sub["rows"]
    return {"system": "helics", "version": helics_lockstep.version(), "rows": rows,
            "best": _best(rows, sizes, "core")}


def barrier_part(sizes, modes, ticks, repeats, log) -> dict:
    rows = []
    for n in sizes:
        sub = zenoh_barrier.bench([n], modes, ticks_for(n, ticks), repeats, log=log)
        rows += sub["rows"]
    return {"system": "zenoh barrier", "rows": rows, "best": _best(rows, sizes, "mode")}


# ---------------------------------------------------------------- traffic

def traffic_part(n: int, ticks: int, agent: str, mode: str = "client") -> dict:
    """One short zenform run into a run directory; the figures from its traffic.json."""
    from zenform.runtime.launch.launcher import LOCAL_CLOCK, run_distributed
    from zenform.runtime.launch.options import Output, Topology
    from zenform.runtime.lockstep.options import ClockOptions, Timeouts
    make = bench_runtime.real_scenario if agent == "real" else bench_runtime.dummy_scenario
    scenario, factory = make(n, ticks)
    clock = ClockOptions(timeouts=Timeouts(LOCAL_CLOCK.timeouts.startup, 30.0))
    with tempfile.TemporaryDirectory(prefix="zenform-bench-") as tmp:
        out = Path(tmp) / "run"
        if agent == "real":
            run_distributed(scenario, agent_factory=factory, topology=Topology(mode=mode), clock=clock,
                            output=Output(out, figures=False))
            tr = json.loads((out / "traffic.json").read_text())
        else:  # the dummy scenario is not a Scenario the run directory can describe
            tr = run_distributed(scenario, agent_factory=factory, topology=Topology(mode=mode), clock=clock).traffic
    k = int(tr["n_ticks"])
    sent, delivered = tr["state_messages_sent"], tr["state_messages_offered"]
    s = tr["sync"]
    # every crossing of a socket the kernel count covers: client mode counts the router's
    # sockets, where a state goes in once and out once per listener, a grant out to every
    # agent, an acknowledgement in once
    crossings = sent + delivered + s["grant_deliveries"] + s["acks_sent"]
    kb = tr.get("kernel_bytes")
    return {
        "n": n, "ticks": k, "mode": mode, "agent": agent, "links": tr["links"],
        "app_bytes_per_state_message": tr["state_payload_bytes"] / sent if sent else None,
        "app_bytes_per_sync_message": tr["sync_payload_bytes"] / tr["sync_messages"]
        if tr["sync_messages"] else None,
        "kernel_bytes": kb,
        "kernel_bytes_per_tick": kb / k if kb is not None and k else None,
        "kernel_bytes_per_message_crossing": kb / crossings if kb is not None and crossings else None,
        "message_crossings": crossings,
        "state_messages_per_tick": sent / k if k else None,
        "state_deliveries_per_tick": delivered / k if k else None,
        "sync_messages_per_tick": tr["sync_messages"] / k if k else None,
        "periodic_state_messages_per_tick": tr["periodic_baseline_messages"] / k if k else None,
        "periodic_deliveries_per_tick": tr["periodic_baseline_delivered"] / k if k else None,
        "event_to_periodic_ratio": tr["event_to_periodic_ratio"],
        "planes": {p: {"messages": v["messages"], "kernel_bytes": v.get("kernel_bytes")}
                   for p, v in tr.get("planes", {}).items()},
        "saving_vs_periodic": tr["saving_vs_periodic"],
        "state_payload_bytes": tr["state_payload_bytes"],
        "periodic_baseline_payload_bytes": tr["periodic_baseline_payload_bytes"],
    }


# ---------------------------------------------------------------- table

def _best(rows, sizes, key: str) -> dict:
    best = {}
    for n in sizes:
        ok = [r for r in rows if r["n"] == n and r["median"] is not None]
        if ok:
            b = max(ok, key=lambda r: r["median"])
            best[str(n)] = {key: b[key], "median": b["median"], "min": b["min"], "max": b["max"]}
    return best


def _fmt(row) -> str:
    if not row or row.get("median") is None:
        return "failed"
    return f"{row['median']:.0f} ({row['min']:.0f}-{row['max']:.0f})"


def ratios(out: dict, sizes) -> dict:
    z = out.get("zenform", {}).get("best", {})
    res = {}
    for peer in ("helics", "barrier"):
        b = out.get(peer, {}).get("best", {})
        res[f"zenform_over_{peer}"] = {str(n): (z[str(n)]["median"] / b[str(n)]["median"])
                                       if str(n) in z and str(n) in b else None for n in sizes}
    # like with like: one process per follower in the same transport mode, zenform and barrier
    zr = {(r["n"], r["mode"]): r["median"] for r in out.get("zenform", {}).get("rows", [])
          if r.get("agents_per_process", 1) == 1 and r.get("sync", "coordinator") == "coordinator"}
    br = {(r["n"], r["mode"]): r["median"] for r in out.get("barrier", {}).get("rows", [])}
    res["zenform_over_barrier_same_mode"] = {
        f"{n}/{m}": zr[(n, m)] / br[(n, m)] for (n, m) in zr
        if (n, m) in br and zr[(n, m)] and br[(n, m)]}
    zn = {(r["n"], r["mode"]): r["median"] for r in out.get("zenform", {}).get("rows", [])
          if r.get("agents_per_process", 1) == 1 and r.get("sync") == "neighbours"}
    res["zenform_nbr_sync_over_barrier_same_mode"] = {
        f"{n}/{m}": zn[(n, m)] / br[(n, m)] for (n, m) in zn
        if (n, m) in br and zn[(n, m)] and br[(n, m)]}
    return res


def table(out: dict, sizes) -> str:
    cols = [f"N={n}" for n in sizes]
    w = 34
    lines = [f"{'ticks/s, median (min-max)':<44}" + "".join(f"{c:>{w}}" for c in cols)]

    def line(label, cells):
        lines.append(f"{label:<44}" + "".join(f" {c:>{w - 1}}" for c in cells))

    def rows_of(part, key):
        p = out.get(part)
        if not p:
            return
        keys = []
        for r in p["rows"]:
            if r[key] not in keys:
                keys.append(r[key])
        for kv in keys:
            by_n = {r["n"]: r for r in p["rows"] if r[key] == kv}
            line(f"  {kv}", [_fmt(by_n[n]) if n in by_n else "-" for n in sizes])

    def best_line(part, label, key):
        p = out.get(part)
        if not p:
            return
        b = p["best"]
        line(label, [f"{b[str(n)]['median']:.0f} {b[str(n)][key]}" if str(n) in b else "-"
                     for n in sizes])

    if "zenform" in out:
        agent = "paper law" if out["zenform"]["agent"] == "real" else "toy agent"
        best_line("zenform", f"zenform runtime ({agent}), best", "config")
        rows_of("zenform", "config")
    if "helics" in out:
        if out["helics"].get("skipped"):
            line("HELICS: skipped, not installed", ["-"] + [""] * (len(sizes) - 1))
        else:
            best_line("helics", f"HELICS {out['helics'].get('version', '')[:5]}, fastest core", "core")
            rows_of("helics", "core")
    if "barrier" in out:
        best_line("barrier", "bare Zenoh barrier, best", "mode")
        rows_of("barrier", "mode")
    r = out.get("ratios", {})
    for name, label in (("zenform_over_helics", "zenform / HELICS (best vs best)"),
                        ("zenform_over_barrier", "zenform / bare barrier (best vs best)")):
        if name in r:
            line(label, [f"{v:.2f}" if v else "-" for v in (r[name].get(str(n)) for n in sizes)])
    for key, what in (("zenform_over_barrier_same_mode", ""),
                      ("zenform_nbr_sync_over_barrier_same_mode", ", nbr sync")):
        same = r.get(key, {})
        for m in ("peer", "client"):
            if any(k.endswith("/" + m) for k in same):
                line(f"  process per agent{what}, {m}",
                     [f"{same[f'{n}/{m}']:.2f}" if f"{n}/{m}" in same else "-" for n in sizes])
    if "engine" in out:
        e = out["engine"]
        lines.append("")
        lines.append(f"reference engine (paper, {e['duration_s']:g} s runs): compiled "
                     f"{e['compiled_substeps_per_s']:.3g} agent-substeps/s, numpy "
                     f"{e['numpy_substeps_per_s']:.3g}: {e['speedup']:.0f} times")
    if "traffic" in out:
        t = out["traffic"]
        lines.append("")
        lines.append(f"traffic, one zenform run (N={t['n']}, {t['ticks']} ticks, {t['mode']} mode, "
                     f"{t['agent']} agent, {t['links']} links):")
        kb = t["kernel_bytes_per_message_crossing"]
        lines.append(f"  bytes per state message: application payload {t['app_bytes_per_state_message']:.1f}; "
                     f"kernel (TCP payload incl. Zenoh framing, mean per message crossing): "
                     + (f"{kb:.1f}" if kb else "n/a"))
        lines.append(f"  sync payload bytes per grant/ack: {t['app_bytes_per_sync_message']:.1f}; "
                     f"kernel bytes per tick (everything): "
                     + (f"{t['kernel_bytes_per_tick']:.0f}" if t["kernel_bytes_per_tick"] else "n/a"))
        lines.append(f"  messages per tick: states sent {t['state_messages_per_tick']:.2f} "
                     f"(periodic {t['periodic_state_messages_per_tick']:.0f}), delivered "
                     f"{t['state_deliveries_per_tick']:.2f} (periodic {t['periodic_deliveries_per_tick']:.0f}), "
                     f"grants + acks {t['sync_messages_per_tick']:.0f}")
        clock = t.get("planes", {}).get("clock", {})
        lines.append(f"  control plane: event-triggered / periodic {t['event_to_periodic_ratio']:.3f} "
                     f"(saving {100 * t['saving_vs_periodic']:.1f}%); clock plane: "
                     f"{clock.get('messages', t['sync_messages_per_tick'] * t['ticks']):,.0f} messages")
    return "\n".join(lines)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--smoke", action="store_true", help="tiny sizes, one repeat, seconds (for a test)")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--ticks", type=int, default=None,
                    help=f"ticks per run for every N (default per N: {DEFAULT_TICKS})")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip", nargs="+", choices=PARTS, default=[])
    ap.add_argument("--per-process", type=int, nargs="+", default=[1, 4, 8], metavar="K",
                    help="zenform configurations: agents per process (1: one process per follower; "
                         "K > 1: scale mode; above N: all N in one process)")
    ap.add_argument("--sync", nargs="+", choices=("coordinator", "neighbours"),
                    default=["coordinator", "neighbours"], help="zenform configurations: what starts a tick")
    ap.add_argument("--helics-cores", nargs="+", choices=helics_lockstep.CORES,
                    default=list(helics_lockstep.CORES))
    ap.add_argument("--modes", nargs="+", choices=("peer", "client"), default=["peer", "client"],
                    help="Zenoh topologies for zenform and the barrier")
    ap.add_argument("--agent", choices=("real", "dummy"), default="real",
                    help="zenform's agent: the paper's law, or a toy (the transport alone)")
    ap.add_argument("--traffic-ticks", type=int, default=3000)
    ap.add_argument("--engine-duration", type=float, default=0.05, help="simulated s per engine run")
    ap.add_argument("--timeout", type=float, default=120.0, help="per peer run (s)")
    ap.add_argument("--json", default=None, help="output JSON ('-' for nowhere)")
    a = ap.parse_args(argv)
    traffic_n = 4
    if a.smoke:
        a.sizes, a.ticks, a.repeats, a.traffic_ticks, a.engine_duration = [2], 150, 1, 150, 0.005
        a.agent, a.timeout, traffic_n, a.per_process = "dummy", 40.0, 2, [1, 2]
        a.sync = ["coordinator", "neighbours"]
    json_path = a.json or str(ROOT / "bench" / "results" / ("all-smoke.json" if a.smoke else "all.json"))

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    def on_term(signum, frame):
        raise RunAborted(f"terminated by signal {signum}")
    previous = signal.signal(signal.SIGTERM, on_term) if \
        threading.current_thread() is threading.main_thread() else None
    try:
        return _main(a, json_path, traffic_n, argv, log)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(a, json_path, traffic_n, argv, log) -> dict:
    t_all = time.monotonic()
    out = {"benchmark": "zenform against HELICS and a bare Zenoh barrier, lock-step on loopback",
           "argv": sys.argv[1:] if argv is None else list(argv), "smoke": a.smoke,
           "when": time.strftime("%Y-%m-%dT%H:%M:%S"),
           "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                       "platform": platform.platform(), "loadavg_start": os.getloadavg()},
           "sizes": a.sizes, "repeats": a.repeats,
           "ticks": {str(n): ticks_for(n, a.ticks) for n in a.sizes},
           "graph": "paper adjacency (scenarios/paper.toml) for N = 4, a ring otherwise"}
    try:
        import zenoh
        out["machine"]["zenoh"] = getattr(zenoh, "__version__", None) or _dist_version("eclipse-zenoh")
    except ImportError:
        pass
    if "engine" not in a.skip:
        log("reference engine ...")
        t_part = time.monotonic()
        out["engine"] = engine_part(a.engine_duration)
        out["engine"]["part_wall_s"] = time.monotonic() - t_part
    if "zenform" not in a.skip:
        t_part = time.monotonic()
        out["zenform"] = zenform_part(a.sizes, a.modes, a.ticks, a.repeats, a.agent, log,
                                      a.per_process, a.sync)
        out["zenform"]["part_wall_s"] = time.monotonic() - t_part
    if "helics" not in a.skip:
        if helics_lockstep.available():
            t_part = time.monotonic()
            out["helics"] = helics_part(a.sizes, a.helics_cores, a.ticks, a.repeats, log)
            out["helics"]["part_wall_s"] = time.monotonic() - t_part
        else:
            out["helics"] = {"skipped": "helics not installed", "rows": [], "best": {}}
            log("helics not installed (pip install -e '.[bench]'): skipped")
    if "barrier" not in a.skip:
        t_part = time.monotonic()
        out["barrier"] = barrier_part(a.sizes, a.modes, a.ticks, a.repeats, log)
        out["barrier"]["part_wall_s"] = time.monotonic() - t_part
    out["ratios"] = ratios(out, a.sizes)
    if "traffic" not in a.skip:
        log("traffic run ...")
        t_part = time.monotonic()
        out["traffic"] = traffic_part(traffic_n, a.traffic_ticks, a.agent)
        out["traffic"]["part_wall_s"] = time.monotonic() - t_part
    out["machine"]["loadavg_end"] = os.getloadavg()
    out["wall_s"] = time.monotonic() - t_all
    text = table(out, a.sizes)
    out["table"] = text
    print(text)
    print(f"\n{os.cpu_count()} CPUs, Python {platform.python_version()}, load average "
          f"{out['machine']['loadavg_start'][0]:.1f} at start, {out['machine']['loadavg_end'][0]:.1f} at end; "
          f"{out['wall_s']:.0f} s")
    if json_path != "-":
        p = Path(json_path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(out, indent=1) + "\n")
        log(f"wrote {p}")
    return out


def _dist_version(name: str):
    try:
        from importlib.metadata import version
        return version(name)
    except Exception:
        return None


if __name__ == "__main__":
    main()
