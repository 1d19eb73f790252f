"""Shared pieces of the peer benchmarks: the graph, child processes that are always reaped,
free ports and the median-with-spread summary.

Every peer benchmark has the same shape: a parent that starts N (+1) spawned processes,
waits for them with bounded waits and reaps every one of them in a ``finally`` (SIGTERM,
then SIGKILL), also on Ctrl-C. Children ask the kernel for SIGTERM when the parent dies
(``PR_SET_PDEATHSIG``), so a killed parent leaves no orphan behind either.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import socket
import statistics
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "paper.toml"
SIZES = (4, 8, 16, 32)
STATE_LEN = 6   # doubles per state message: position and velocity in 3-D


def adjacency(n: int) -> list[list[int]]:
    """The paper's graph (scenarios/paper.toml) for n = 4, otherwise a ring: a[i][j] = 1 when
    agent i hears agent j."""
    if n == 4:
        with open(PAPER, "rb") as f:
            a = tomllib.load(f)["graph"]["adjacency"]
        return [[1 if v > 0 else 0 for v in row] for row in a]
    a = [[0] * n for _ in range(n)]
    for i in range(n):
        for j in ((i - 1) % n, (i + 1) % n):
            if j != i:
                a[i][j] = 1
    return a


def neighbours(a, i: int) -> tuple[int, ...]:
    """The agents that agent ``i`` hears."""
    return tuple(j for j, v in enumerate(a[i]) if v and j != i)


def linked(a, i: int) -> tuple[int, ...]:
    """The agents ``i`` hears or that hear ``i``."""
    return tuple(j for j in range(len(a)) if j != i and (a[i][j] or a[j][i]))


def free_port(host: str = "127.0.0.1") -> int:
    """The runtime's choice: free a moment ago, outside the ephemeral range."""
    from zenform.runtime.transport.zenoh_transport import free_port as runtime_free_port
    return runtime_free_port(host)


def free_port_pair(host: str = "127.0.0.1", tries: int = 50) -> int:
    """A port p with p and p + 1 both free a moment ago (some cores bind two)."""
    for _ in range(tries):
        p = free_port(host)
        if p >= 65535:
            continue
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                s.bind((host, p + 1))
            return p
        except OSError:
            continue
    raise RuntimeError("no two consecutive free TCP ports found")


def die_with_parent() -> None:
    """Linux: SIGTERM this process when its parent dies (the runtime's own mechanism); Ctrl-C
    is left to the parent, which reaps."""
    from zenform.runtime.launch.spawn import die_with_parent as runtime_die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    runtime_die_with_parent()


class Children:
    """Spawned child processes, all reaped on exit from the ``with`` block (any exit)."""

    def __init__(self):
        self.ctx = mp.get_context("spawn")
        self.procs: list = []

    def __enter__(self) -> Children:
        return self

    def start(self, target, *args, name: str | None = None):
        p = self.ctx.Process(target=target, args=args, name=name, daemon=True)
        p.start()
        self.procs.append(p)
        return p

    def join(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for all; True when every child has exited."""
        deadline = time.monotonic() + timeout
        for p in self.procs:
            p.join(timeout=max(0.0, deadline - time.monotonic()))
        return not any(p.is_alive() for p in self.procs)

    def reap(self, grace: float = 2.0) -> None:
        self.join(grace)
        alive = [p for p in self.procs if p.is_alive()]
        for p in alive:
            p.terminate()
        deadline = time.monotonic() + 2.0
        for p in alive:
            p.join(timeout=max(0.0, deadline - time.monotonic()))
        for p in alive:
            if p.is_alive():
                p.kill()
                p.join(timeout=2.0)
        for p in self.procs:
            try:
                p.close()
            except ValueError:
                pass

    def __exit__(self, exc_type, exc, tb) -> None:
        # after an error or Ctrl-C do not wait for a clean exit: terminate at once
        self.reap(grace=2.0 if exc_type is None else 0.0)


class PeerRunFailed(RuntimeError):
    """A peer benchmark run failed (a child's error, a wrong value); the bench loop goes on."""


def recv_results(queue, count: int, deadline: float, procs=()) -> list:
    """``count`` items from a multiprocessing queue, bounded by ``deadline`` (monotonic);
    raises ``TimeoutError`` if they do not all come, ``PeerRunFailed`` if a child failed."""
    import queue as _q
    out = []
    while len(out) < count:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError(f"only {len(out)} of {count} results before the deadline")
        try:
            item = queue.get(timeout=min(left, 0.5))
        except _q.Empty:
            dead = [p for p in procs if p.exitcode not in (None, 0)]
            if dead:
                raise PeerRunFailed(f"{dead[0].name} exited with code {dead[0].exitcode}") from None
            continue
        if isinstance(item, dict) and item.get("error"):
            raise PeerRunFailed(f"child {item.get('who')}: {item['error']}")
        out.append(item)
    return out


def summarize(values: list[float]) -> dict:
    """Median, min and max of repeated measurements (None entries are failed runs)."""
    ok = [v for v in values if v is not None]
    if not ok:
        return {"median": None, "min": None, "max": None, "runs": values}
    return {"median": statistics.median(ok), "min": min(ok), "max": max(ok), "runs": values}
