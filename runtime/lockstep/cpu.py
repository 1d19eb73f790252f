"""CPU time of this process, split into the calling thread and every other thread.

A lock-step run on a small machine is CPU-bound, so where the CPU goes says more than wall
time: an agent's main thread (decoding, the agent's step, encoding) against Zenoh's own
threads (receive, transmit, timers) and the watchdog. Linux only (``/proc/self/task``);
elsewhere the split is None.
"""

from __future__ import annotations

import os
import threading

_HZ = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _task_cpu(tid: int) -> float | None:
    try:
        with open(f"/proc/self/task/{tid}/stat") as f:
            fields = f.read().rpartition(")")[2].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / _HZ     # utime + stime (fields 14, 15)


def thread_split() -> tuple[float, float] | None:
    """``(this thread's CPU s, all other threads' CPU s)`` of the process so far; threads
    that have ended count in neither (Zenoh's live for the session), or None off Linux."""
    me = threading.get_native_id()
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return None
    own = other = 0.0
    for tid in tids:
        cpu = _task_cpu(tid)
        if cpu is None:
            continue
        if tid == me:
            own += cpu
        else:
            other += cpu
    return own, other


def since(start: tuple[float, float] | None) -> dict:
    """``{"cpu_main_s", "cpu_other_s"}`` since ``start`` (a ``thread_split()``); empty when
    either reading is missing."""
    now = thread_split()
    if start is None or now is None:
        return {}
    return {"cpu_main_s": now[0] - start[0], "cpu_other_s": now[1] - start[1]}
