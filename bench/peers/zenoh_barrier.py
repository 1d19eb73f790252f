"""A bare Zenoh lock-step barrier, as tight as Python allows: the ceiling for a Python
process-per-agent design on this machine.

    python bench/peers/zenoh_barrier.py                        # N = 4, 8, 16, 32; peer and client
    python bench/peers/zenoh_barrier.py --sizes 4 --modes peer --ticks 2000 --repeats 3

One coordinator (this process) and N agent processes. Tick k: the coordinator puts a grant
(``<i`` k); every agent, for k > 0, takes its neighbours' states of tick k - 1 from FIFO
channel subscribers read in its main loop (no callbacks, no Python on Zenoh's threads),
does a toy step, puts its own 6-double state (``<i6d``, 52 bytes) and an acknowledgement
(``<ii`` index, tick); the coordinator grants k + 1 once all N acknowledgements of k are in.
Reliable publishers with blocking congestion control, as in the runtime.

Topologies (the runtime's ``transport`` helpers, multicast scouting off, explicit endpoints):
``client``: the coordinator's session is the router, every agent a client (two hops per
state); ``peer``: the coordinator and every agent listen on their own free loopback port,
each agent connects to the coordinator and to the lower-numbered agents it is linked with
(one hop per state, gossip off).

Graph: the paper's adjacency for N = 4, a ring otherwise. Start-up (not timed): the
coordinator probes the grant key and every agent says hello on its state key until each
agent has heard the probe and every neighbour; then each reports ready. Every wait is
bounded: an alarm thread puts an empty, process-local sample on the keys being waited on
at the deadline or when a child dies, and the main loop fails. ticks/s = ticks over the
coordinator's span from the first grant to the last acknowledgement.
"""

from __future__ import annotations

import argparse
import collections
import json
import secrets
import struct
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    SIZES,
    Children,
    PeerRunFailed,
    adjacency,
    die_with_parent,
    linked,
    neighbours,
    recv_results,
    summarize,
)

MODES = ("peer", "client")
GRANT = struct.Struct("<i")
STATE = struct.Struct("<i6d")
ACK = struct.Struct("<ii")
HELLO = READY = PROBE = -1
STOP = -3
HELLO_EVERY = 0.02


class Alarm(threading.Thread):
    """At ``deadline`` (or when ``check()`` says so) put an empty process-local sample on
    every key in ``keys``, so a main loop blocked in ``recv()`` wakes and fails."""

    def __init__(self, session, keys, deadline: float, check=None):
        super().__init__(name="barrier-alarm", daemon=True)
        self.session, self.keys, self.deadline, self.check = session, list(keys), deadline, check
        self.stopped = threading.Event()
        self.reason: str | None = None

    def run(self) -> None:
        import zenoh
        while not self.stopped.wait(0.1):
            why = "deadline passed" if time.monotonic() >= self.deadline else \
                (self.check() if self.check else None)
            if why:
                self.reason = why
                for k in self.keys:
                    try:
                        self.session.put(k, b"", allowed_destination=zenoh.Locality.SESSION_LOCAL)
                    except Exception:
                        pass
                return

    def fail(self, where: str):
        return TimeoutError(f"{where}: {self.reason or 'woken'}")


def agent_main(i: int, n: int, ticks: int, prefix: str, mode: str, connect, listen,
               deadline: float, q) -> None:
    die_with_parent()
    try:
        q.put(_agent(i, n, ticks, prefix, mode, connect, listen, deadline))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which reaps
        q.put({"who": i, "error": repr(exc)})


def _agent(i, n, ticks, prefix, mode, connect, listen, deadline) -> dict:
    from zenform.runtime.transport import zenoh_transport as transport
    a = adjacency(n)
    hears = neighbours(a, i)
    grant_key, ack_key = f"{prefix}/grant", f"{prefix}/ack"
    state_keys = [f"{prefix}/s/{j}" for j in hears]
    with transport.open_session(mode, listen=listen, connect=connect) as session:
        grants = transport.subscriber(session, grant_key)
        subs = [transport.subscriber(session, k) for k in state_keys]
        pub_state = transport.publisher(session, f"{prefix}/s/{i}")
        pub_ack = transport.publisher(session, ack_key)
        alarm = Alarm(session, [grant_key] + state_keys, deadline)
        alarm.start()
        pending = [collections.deque() for _ in subs]
        x = [float(i), 0.0, 0.0, 0.0, 0.0, 0.0]

        # start-up: hello until the probe and every neighbour were heard, then ready
        heard, probed, next_hello = set(), False, 0.0
        hello, ready = STATE.pack(HELLO, *x), ACK.pack(i, READY)
        while True:
            now = time.monotonic()
            if now >= deadline:
                raise TimeoutError(f"agent {i}: start-up not done before the deadline")
            if now >= next_hello:
                pub_state.put(hello)
                if probed and len(heard) == len(subs):
                    pub_ack.put(ready)
                next_hello = now + HELLO_EVERY
            for idx, s in enumerate(subs):
                while (smp := s.try_recv()) is not None:
                    b = smp.payload.to_bytes()
                    if b and GRANT.unpack_from(b)[0] == HELLO:
                        heard.add(idx)
                    elif b:
                        pending[idx].append(b)   # a neighbour already in tick 0
            smp = grants.try_recv()
            started = False
            while smp is not None:
                g = GRANT.unpack_from(smp.payload.to_bytes())[0] if smp.payload.to_bytes() else None
                if g == PROBE:
                    probed = True
                elif g == 0:
                    started = True
                    break
                smp = grants.try_recv()
            if started:
                break
            time.sleep(0.002)

        def take(idx: int) -> bytes:
            """The next state of neighbour idx (hellos skipped)."""
            while True:
                b = pending[idx].popleft() if pending[idx] else subs[idx].recv().payload.to_bytes()
                if not b:
                    raise alarm.fail(f"agent {i} waiting for agent {hears[idx]}")
                if STATE.unpack_from(b)[0] != HELLO:
                    return b

        put_state, put_ack, pack_state, pack_ack = pub_state.put, pub_ack.put, STATE.pack, ACK.pack
        recv_grant, unpack = grants.recv, STATE.unpack
        idxs = range(len(subs))
        bad = 0
        t0 = time.monotonic()
        for k in range(ticks):
            if k:
                while True:
                    b = recv_grant().payload.to_bytes()
                    if not b:
                        raise alarm.fail(f"agent {i} waiting for grant {k}")
                    g = GRANT.unpack_from(b)[0]
                    if g != PROBE:
                        break
                if g != k:
                    raise RuntimeError(f"agent {i}: grant {g} where {k} was due")
                s = 0.0
                for idx in idxs:
                    st = unpack(take(idx))
                    if st[0] != k - 1:
                        bad += 1
                    s += st[2]
                x[1] = 0.5 * x[1] + 0.5 * s / max(len(subs), 1)   # a toy step on what was read
            put_state(pack_state(k, *x))
            put_ack(pack_ack(i, k))
        t1 = time.monotonic()
        while True:   # wait for the stop (bounded by the alarm)
            b = recv_grant().payload.to_bytes()
            if not b or GRANT.unpack_from(b)[0] == STOP:
                break
        alarm.stopped.set()
        return {"who": i, "t0": t0, "t1": t1, "bad": bad}


def _open_listening(mode: str):
    from zenform.runtime.errors import TransportError
    from zenform.runtime.transport import zenoh_transport as transport
    try:
        return transport.open_listening(mode)
    except TransportError as exc:
        raise PeerRunFailed(str(exc)) from None


def run_once(n: int, ticks: int, mode: str = "peer", timeout: float = 120.0) -> dict:
    """One run of the barrier; every agent process is reaped. Returns ticks_per_s."""
    from zenform.runtime.transport import zenoh_transport as transport
    if mode not in MODES:
        raise ValueError(f"mode {mode!r} is not one of {MODES}")
    a = adjacency(n)
    prefix = f"zbar/{secrets.token_hex(4)}"
    t_start = time.monotonic()
    deadline = t_start + timeout
    session, endpoint = _open_listening("peer" if mode == "peer" else "router")
    with session, Children() as kids:
        acks = transport.subscriber(session, f"{prefix}/ack")
        pub_grant = transport.publisher(session, f"{prefix}/grant")
        if mode == "peer":
            listen = [transport.loopback_endpoint() for _ in range(n)]
            connect = [[endpoint] + [listen[j] for j in linked(a, i) if j < i] for i in range(n)]
        else:
            listen, connect = [None] * n, [[endpoint]] * n
        q = kids.ctx.Queue()
        for i in range(n):
            kids.start(agent_main, i, n, ticks, prefix, mode, connect[i], listen[i], deadline, q,
                       name=f"barrier-agent-{i}")

        def child_died():
            dead = [p for p in kids.procs if p.exitcode not in (None, 0)]
            return f"{dead[0].name} exited with code {dead[0].exitcode}" if dead else None

        alarm = Alarm(session, [f"{prefix}/ack"], deadline, child_died)
        alarm.start()
        try:
            ready, next_probe, probe = set(), 0.0, GRANT.pack(PROBE)
            while len(ready) < n:
                now = time.monotonic()
                if alarm.reason or now >= deadline:
                    raise TimeoutError(f"start-up: {len(ready)} of {n} agents ready "
                                       f"({alarm.reason or 'deadline passed'})")
                if now >= next_probe:
                    pub_grant.put(probe)
                    next_probe = now + HELLO_EVERY
                while (smp := acks.try_recv()) is not None:
                    b = smp.payload.to_bytes()
                    if b:
                        j, t = ACK.unpack(b)
                        if t == READY:
                            ready.add(j)
                time.sleep(0.002)
            startup_s = time.monotonic() - t_start
            put, pack, recv, unpack = pub_grant.put, GRANT.pack, acks.recv, ACK.unpack
            t0 = time.monotonic()
            for k in range(ticks):
                put(pack(k))
                got = 0
                while got < n:
                    b = recv().payload.to_bytes()
                    if not b:
                        raise alarm.fail(f"coordinator waiting for the acks of tick {k}")
                    if unpack(b)[1] == k:
                        got += 1
            t1 = time.monotonic()
            put(pack(STOP))
            res = recv_results(q, n, deadline, kids.procs)
        finally:
            alarm.stopped.set()
    bad = sum(r["bad"] for r in res)
    if bad:
        raise PeerRunFailed(f"zenoh barrier: {bad} neighbour states were not of the previous tick")
    return {"ticks_per_s": ticks / (t1 - t0), "span_s": t1 - t0, "startup_s": startup_s,
            "wall_s": time.monotonic() - t_start}


def bench(sizes=SIZES, modes=MODES, ticks: int = 2000, repeats: int = 3, timeout: float = 120.0,
          log=print) -> dict:
    rows = []
    for n in sizes:
        for mode in modes:
            vals, errors = [], []
            for _ in range(repeats):
                try:
                    vals.append(run_once(n, ticks, mode, timeout)["ticks_per_s"])
                except (PeerRunFailed, TimeoutError) as exc:
                    vals.append(None)
                    errors.append(str(exc))
            row = {"n": n, "mode": mode, "ticks": ticks, "repeats": repeats, **summarize(vals),
                   "errors": errors}
            rows.append(row)
            if log:
                med = "failed" if row["median"] is None else \
                    f"{row['median']:.0f} ({row['min']:.0f}-{row['max']:.0f})"
                log(f"zenoh barrier {mode:6} N={n:<3} {med} ticks/s" +
                    (f"  errors: {errors[0]}" if errors else ""))
    best = {}
    for n in sizes:
        ok = [r for r in rows if r["n"] == n and r["median"] is not None]
        if ok:
            b = max(ok, key=lambda r: r["median"])
            best[str(n)] = {"mode": b["mode"], "median": b["median"], "min": b["min"], "max": b["max"]}
    return {"system": "zenoh barrier", "rows": rows, "best": best}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=120.0, help="per run (s)")
    a = ap.parse_args(argv)
    out = bench(a.sizes, a.modes, a.ticks, a.repeats, a.timeout)
    print(json.dumps(out["best"], indent=1))
    return out


if __name__ == "__main__":
    main()
