"""Reproduce the replay flood of docs/multi-host.md, "Floods", in a bounded way:

    python tests/programs/zenform_flood_probe.py [--mode mixed|garbage|sink] [--pause 0] [--ticks 2000]
        [--sync neighbours] [--wait-timeout 10] [--nice 0] [--router-rx N] [--max-s 90]

A router (its own process), a ring of four dummy followers in lock-step (``run_distributed``),
and the rogue of ``zenform_rogue.py`` (no secret) in another process, started with the run,
flooding the run's keys (``--mode sink``: a subscriber to every key of the run that never
reads). Prints the run's progress (tick, ticks/s, the rogue's puts so far) every 0.5 s and
one JSON line at the end: the outcome (``ok`` or the error), the wall time, the rogue's puts
and the receivers' rejection counts. Everything it starts is killed at the end; ``--max-s``
bounds the whole (SIGALRM: the run is aborted, as by Ctrl-C).

Experiment knobs (environment, seen by every process of the run): ``ZF_PROBE_INBOX`` and
``ZF_PROBE_CHANNEL`` (the agents' inbox and FIFO channel depths), ``ZF_PROBE_PRIORITY``
(zenform's publishers at that ``zenoh.Priority``, e.g. DATA_HIGH), ``ZENFORM_ZENOH_CONFIG``
(a Zenoh configuration under zenform's, as ``--zenoh-config`` gives it: socket buffers,
``wait_before_drop``); ``--router-rx N``: the router's Zenoh receive threads. SIGUSR1 to an
agent process prints its Python stacks (faulthandler).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))   # the repository: tests.*

CTX = mp.get_context("spawn")


def shallow_agent(scenario, index):
    """``DummyAgent``, in a process whose receive queues are ``$ZF_PROBE_INBOX`` deep (the
    inbox, ``bus.Inbox``) and ``$ZF_PROBE_CHANNEL`` (FIFO channels), when set: an experiment
    on the depth of the queues a flood fills."""
    from zenform.runtime.transport import bus
    from zenform.runtime.transport import zenoh_transport as transport
    from zenform_dummy_agent import DummyAgent

    if os.environ.get("ZF_PROBE_INBOX"):
        bus.Inbox.__init__.__defaults__ = (int(os.environ["ZF_PROBE_INBOX"]),)
    if os.environ.get("ZF_PROBE_CHANNEL"):
        transport.CHANNEL_CAPACITY = int(os.environ["ZF_PROBE_CHANNEL"])
    _prioritise()
    import faulthandler
    faulthandler.register(signal.SIGUSR1, all_threads=True)     # the Python stacks, on demand
    return DummyAgent(scenario, index)


def _prioritise() -> None:
    """zenform's publishers at Zenoh priority ``$ZF_PROBE_PRIORITY`` (e.g. DATA_HIGH), when set."""
    import zenoh

    from zenform.runtime.transport import zenoh_transport as transport

    name = os.environ.get("ZF_PROBE_PRIORITY")
    if not name:
        return
    prio = getattr(zenoh.Priority, name)

    def publisher(session, key):
        return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                         reliability=zenoh.Reliability.RELIABLE, priority=prio)
    transport.publisher = publisher


def _sink(endpoint, run_id, stop, sent):
    """A subscriber to every key of the run that never reads (its channel holds 16)."""
    import zenoh

    from zenform.runtime.transport import zenoh_transport as transport
    with transport.open_client(endpoint) as s:
        s.declare_subscriber(f"zenform/{run_id}/**", zenoh.handlers.FifoChannel(16))
        stop.wait(300)


def _rogue(endpoint, run_id, stop, sent, mode, pause, nice):
    if nice:
        os.nice(nice)
    if mode == "sink":
        return _sink(endpoint, run_id, stop, sent)
    from zenform_rogue import rogue_main
    rogue_main(endpoint, run_id, 4, stop, sent, mode=mode, pause=pause)


def main(argv=None) -> int:
    from zenform.runtime.launch.launcher import run_distributed
    from zenform.runtime.launch.options import Topology
    from zenform.runtime.launch.standalone import run_router
    from zenform.runtime.lockstep.options import ClockOptions, Progress, Timeouts
    from zenform.runtime.transport import zenoh_transport as transport
    from zenform_dummy_agent import ring

    ap = argparse.ArgumentParser()
    ap.add_argument("--mode", default="mixed")
    ap.add_argument("--pause", type=float, default=0.0)
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--sync", default="neighbours")
    ap.add_argument("--wait-timeout", type=float, default=10.0)
    ap.add_argument("--nice", type=int, default=0)
    ap.add_argument("--max-s", type=float, default=90.0)
    ap.add_argument("--router-rx", type=int, default=0, help="the router's Zenoh rx worker threads (0: zenform's)")
    a = ap.parse_args(argv)
    _prioritise()

    endpoint = transport.loopback_endpoint()
    before = os.environ.get("ZENOH_RUNTIME")
    if a.router_rx:
        os.environ["ZENOH_RUNTIME"] = f"(rx: (worker_threads: {a.router_rx}))"
    router = CTX.Process(target=run_router, args=([endpoint],), daemon=True)
    router.start()
    if before is None:
        os.environ.pop("ZENOH_RUNTIME", None)
    else:
        os.environ["ZENOH_RUNTIME"] = before
    stop, sent, box = CTX.Event(), CTX.Value("q", 0), {}
    t0 = time.monotonic()

    def on_start(info):
        box["p"] = CTX.Process(target=_rogue, args=(endpoint, info["run_id"], stop, sent, a.mode, a.pause, a.nice),
                               daemon=True)
        box["p"].start()

    def progress(d):
        print(f"{time.monotonic() - t0:6.1f} s  tick {d['tick']:5d}  {d['ticks_per_s']:6.0f} ticks/s  "
              f"rogue puts {sent.value}", file=sys.stderr, flush=True)

    def on_alarm(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(int(a.max_s))
    out = {"mode": a.mode, "pause": a.pause, "ticks": a.ticks, "sync": a.sync, "nice": a.nice,
           "inbox": os.environ.get("ZF_PROBE_INBOX"), "channel": os.environ.get("ZF_PROBE_CHANNEL"),
           "priority": os.environ.get("ZF_PROBE_PRIORITY"), "router_rx": a.router_rx}
    try:
        run = run_distributed(ring(4, a.ticks), agent_factory="zenform_flood_probe:shallow_agent",
                              topology=Topology(connect=[endpoint]),
                              clock=ClockOptions(a.sync, timeouts=Timeouts(wait=a.wait_timeout)),
                              progress=Progress(progress), on_start=on_start)
        out.update(outcome="ok", rejected=run.traffic["rejected"], ticks_per_s=run.timing.get("ticks_per_s"))
        from tests.runtime.launch.test_runtime_distributed import check_equal_to_reference
        try:
            check_equal_to_reference(ring(4, a.ticks), run, a.sync)
            out["equal_to_reference"] = True
        except AssertionError as exc:
            out["equal_to_reference"] = False
            out["difference"] = repr(exc)[:300]
    except BaseException as exc:  # noqa: BLE001 - a probe reports whatever ended it
        import traceback
        traceback.print_exc()
        out.update(outcome=f"{type(exc).__name__}: {exc}"[:300])
        if exc.__context__ is not None:      # an error while handling the run's own (a close)
            out["cause"] = f"{type(exc.__context__).__name__}: {exc.__context__}"[:300]
    finally:
        signal.alarm(0)
        out.update(wall_s=round(time.monotonic() - t0, 1), rogue_puts=sent.value)
        stop.set()
        for p in (box.get("p"), router):
            if p is not None:
                p.join(timeout=3)
                if p.is_alive():
                    p.kill()
                    p.join(timeout=5)
    print(json.dumps(out), flush=True)
    return 0 if out["outcome"] == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
