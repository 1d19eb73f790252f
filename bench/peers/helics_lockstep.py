"""The lock-step job in HELICS: one value federate per process, each publishing a 6-double
vector per step and reading its neighbours' (time period 1), with a broker process.

    python bench/peers/helics_lockstep.py                          # N = 4, 8, 16, 32; zmq, ipc, tcp
    python bench/peers/helics_lockstep.py --sizes 4 --cores ipc --ticks 2000 --repeats 3

Graph: the paper's adjacency (scenarios/paper.toml) for N = 4, a ring with two neighbours
otherwise. Step k: every federate publishes its state of tick k (element 0 carries k),
requests time k + 1 and, once granted, reads its neighbours' vectors, which must be those of
tick k (checked: a mismatch fails the run). Ticks per second: ticks over the span from the
earliest federate's first step to the last federate's last grant (``CLOCK_MONOTONIC`` is
system-wide), so start-up and entering executing mode are not counted.

Needs ``helics`` (``pip install -e ".[bench]"``); ``available()`` says whether it imports.
"""

from __future__ import annotations

import argparse
import json
import secrets
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    SIZES,
    STATE_LEN,
    Children,
    PeerRunFailed,
    adjacency,
    die_with_parent,
    free_port_pair,
    neighbours,
    recv_results,
    summarize,
)

CORES = ("zmq", "ipc", "tcp")


def available() -> bool:
    try:
        import helics  # noqa: F401
        return True
    except Exception:
        return False


def version() -> str | None:
    try:
        import helics
        return str(helics.helicsGetVersion())
    except Exception:
        return None


def _broker_args(core: str, n: int, name: str, port: int | None) -> str:
    args = f"-f {n} --loglevel=warning"
    if core == "ipc":   # the broker's shared-memory queue: its own name, not _ipc_broker
        args += f" --local_interface={name}"
    if core in ("zmq", "tcp"):
        args += f" --local_interface=tcp://127.0.0.1 --port={port}"
    return args


def _core_args(core: str, i: int, name: str, port: int | None, local_port: int | None) -> str:
    args = "--federates=1 --loglevel=warning"
    if core == "ipc":
        return args + f" --broker_address={name} --local_interface={name}_core{i}"
    return args + (f" --broker_address=tcp://127.0.0.1 --brokerport={port}"
                   f" --local_interface=tcp://127.0.0.1 --localport={local_port}")


def broker_main(core: str, n: int, name: str, port, timeout: float, q) -> None:
    die_with_parent()
    import helics as h
    try:
        broker = h.helicsCreateBroker(core, name, _broker_args(core, n, name, port))
        q.put({"who": "broker", "ready": True})
        deadline = time.monotonic() + timeout
        while h.helicsBrokerIsConnected(broker) and time.monotonic() < deadline:
            h.helicsBrokerWaitForDisconnect(broker, 200)
        if h.helicsBrokerIsConnected(broker):
            h.helicsBrokerDisconnect(broker)
        h.helicsBrokerFree(broker)
    except Exception as exc:
        q.put({"who": "broker", "error": repr(exc)})
    finally:
        try:
            h.helicsCloseLibrary()
        except Exception:
            pass


def federate_main(core: str, i: int, n: int, ticks: int, name: str, port, local_port, q) -> None:
    die_with_parent()
    import helics as h
    fed = None
    try:
        a = adjacency(n)
        hears = neighbours(a, i)
        fi = h.helicsCreateFederateInfo()
        h.helicsFederateInfoSetCoreTypeFromString(fi, core)
        h.helicsFederateInfoSetCoreName(fi, f"{name}-core{i}")
        h.helicsFederateInfoSetCoreInitString(fi, _core_args(core, i, name, port, local_port))
        h.helicsFederateInfoSetTimeProperty(fi, h.HELICS_PROPERTY_TIME_PERIOD, 1.0)
        fed = h.helicsCreateValueFederate(f"{name}-fed{i}", fi)
        h.helicsFederateInfoFree(fi)
        pub = h.helicsFederateRegisterGlobalPublication(fed, f"{name}/s{i}",
                                                        h.HELICS_DATA_TYPE_VECTOR, "")
        inputs = [h.helicsFederateRegisterSubscription(fed, f"{name}/s{j}", "") for j in hears]
        h.helicsFederateEnterExecutingMode(fed)
        publish, request, get = (h.helicsPublicationPublishVector, h.helicsFederateRequestTime,
                                 h.helicsInputGetVector)
        x = [float(i)] * STATE_LEN
        bad = 0
        t0 = time.monotonic()
        for k in range(ticks):
            x[0] = float(k)
            publish(pub, x)
            request(fed, float(k + 1))
            held = [get(inp) for inp in inputs]
            s = 0.0
            for v in held:
                if len(v) != STATE_LEN or v[0] != k:
                    bad += 1
                s += v[1]
            x[1] = 0.5 * x[1] + 0.5 * s / max(len(held), 1)   # a toy step on what was read
        t1 = time.monotonic()
        h.helicsFederateDisconnect(fed)
        q.put({"who": i, "t0": t0, "t1": t1, "bad": bad})
    except Exception as exc:
        q.put({"who": i, "error": repr(exc)})
    finally:
        try:
            if fed is not None:
                h.helicsFederateFree(fed)
            h.helicsCloseLibrary()
        except Exception:
            pass


def _remove_ipc_queues(name: str) -> None:
    """The ipc core's shared-memory queues (/dev/shm/NAME_*) that a killed run leaves."""
    for f in Path("/dev/shm").glob(f"{name}*"):
        try:
            f.unlink()
        except OSError:
            pass


def _federation(n: int, ticks: int, core: str, name: str, port, timeout: float,
                deadline: float) -> list[dict]:
    with Children() as kids:
        q = kids.ctx.Queue()
        b = kids.start(broker_main, core, n, name, port, timeout, q, name=f"helics-broker-{core}")
        recv_results(q, 1, min(deadline, time.monotonic() + 30.0), [b])
        for i in range(n):
            lp = free_port_pair() if core in ("zmq", "tcp") else None
            kids.start(federate_main, core, i, n, ticks, name, port, lp, q, name=f"helics-fed-{i}")
        res = recv_results(q, n, deadline, kids.procs)
        kids.join(max(1.0, min(10.0, deadline - time.monotonic())))  # then the with block reaps
    return res


def run_once(n: int, ticks: int, core: str, timeout: float = 120.0) -> dict:
    """One run: N federates and a broker, all reaped; returns ticks_per_s and the spans."""
    if core not in CORES:
        raise ValueError(f"core {core!r} is not one of {CORES}")
    name = f"zb{secrets.token_hex(4)}"
    port = free_port_pair() if core in ("zmq", "tcp") else None
    t_start = time.monotonic()
    try:
        res = _federation(n, ticks, core, name, port, timeout, t_start + timeout)
    finally:
        _remove_ipc_queues(name)
    bad = sum(r["bad"] for r in res)
    if bad:
        raise PeerRunFailed(f"HELICS {core}: {bad} neighbour reads were not of the previous step")
    span = max(r["t1"] for r in res) - min(r["t0"] for r in res)
    return {"ticks_per_s": ticks / span if span > 0 else None, "span_s": span,
            "wall_s": time.monotonic() - t_start}


def bench(sizes=SIZES, cores=CORES, ticks: int = 2000, repeats: int = 3, timeout: float = 120.0,
          log=print) -> dict:
    """Every core at every N, median of ``repeats``; ``best`` is the fastest core per N."""
    rows = []
    for n in sizes:
        for core in cores:
            vals, errors = [], []
            for _ in range(repeats):
                try:
                    vals.append(run_once(n, ticks, core, timeout)["ticks_per_s"])
                except (PeerRunFailed, TimeoutError) as exc:
                    vals.append(None)
                    errors.append(str(exc))
            row = {"n": n, "core": core, "ticks": ticks, "repeats": repeats,
                   **summarize(vals), "errors": errors}
            rows.append(row)
            if log:
                med = "failed" if row["median"] is None else \
                    f"{row['median']:.0f} ({row['min']:.0f}-{row['max']:.0f})"
                log(f"helics {core:4} N={n:<3} {med} ticks/s" + (f"  errors: {errors[0]}" if errors else ""))
    best = {}
    for n in sizes:
        ok = [r for r in rows if r["n"] == n and r["median"] is not None]
        if ok:
            b = max(ok, key=lambda r: r["median"])
            best[str(n)] = {"core": b["core"], "median": b["median"], "min": b["min"], "max": b["max"]}
    return {"system": "helics", "version": version(), "rows": rows, "best": best}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--cores", nargs="+", choices=CORES, default=list(CORES))
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=120.0, help="per run (s)")
    a = ap.parse_args(argv)
    if not available():
        sys.exit("helics is not installed: pip install -e '.[bench]'")
    out = bench(a.sizes, a.cores, a.ticks, a.repeats, a.timeout)
    print(json.dumps(out["best"], indent=1))
    return out


if __name__ == "__main__":
    main()
