"""Sweep points on Dask distributed: an embedded ``LocalCluster``, a running scheduler at
``tcp://HOST:PORT``, or a ``distributed.Client`` the caller made (dask-jobqueue's
``SLURMCluster`` among them).

One task per point, keyed by the sweep and the point, so two sweeps on one scheduler never
share a task. A worker lost mid-point is Dask's to handle: the scheduler runs the point on
another worker, and the table keeps one row per key. A point that raised past ``run_point``
is a failed row. A scheduler that stays unreachable for ``LOST_S`` ends the sweep with
``ClusterError``; the table keeps every finished point. Every ``--distributed`` point runs in
a child Python of its own (``point.run_in_child``): Dask workers are daemonic processes.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import time
from collections.abc import Iterator
from concurrent.futures import CancelledError
from contextlib import contextmanager
from typing import Any

from distributed import Client, LocalCluster, wait

from zenform.runtime.studies.executors import TICK_S, Finished, error_text
from zenform.runtime.studies.point import PointTask, failed_row, run_task

CONNECT_S = 10.0             # reaching a scheduler at startup
LOST_S = 15.0                # a scheduler unreachable this long mid-sweep is lost
LOCAL = "local"


class ClusterError(RuntimeError):
    """The Dask scheduler cannot be reached, or was lost during the sweep."""


def total_threads(client: Client) -> int:
    """Threads over every worker the scheduler knows now (at least 1)."""
    try:
        return max(1, sum(client.nthreads().values()))
    except (OSError, TimeoutError):
        return 1


@contextmanager
def open_client(cluster: Any) -> Iterator[Client]:
    """A client for ``cluster``: ``"local"`` (a ``LocalCluster`` of one single-threaded
    worker process per core, closed at the end), a scheduler address, or a ``Client``
    (used as it is, left open)."""
    if isinstance(cluster, Client):
        yield cluster
        return
    if cluster == LOCAL:
        with LocalCluster(n_workers=os.cpu_count() or 1, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address="127.0.0.1:0",
                          silence_logs=logging.ERROR) as local, Client(local) as client:
            yield client
        return
    try:
        client = Client(str(cluster), timeout=CONNECT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(f"cannot reach the Dask scheduler at {cluster}: {exc}") from None
    with client:
        yield client


def dashboard(client: Client) -> str:
    """The dashboard's address, or "" when none is served (the dashboard needs ``bokeh``,
    which this machine is taken to share with the scheduler's)."""
    if importlib.util.find_spec("bokeh") is None:
        return ""
    try:
        return client.dashboard_link if "dashboard" in client.scheduler_info().get("services", {}) else ""
    except (OSError, TimeoutError, KeyError):
        return ""


def dask_rows(client: Client, tasks: list[PointTask], prefix: str) -> Finished:
    """Submit one task per point (key ``zenform-<prefix>-<point key>``) and give the rows
    as they finish. Ctrl-C cancels what has not finished."""
    futures = {client.submit(run_task, t, key=f"zenform-{prefix}-{t.key}", pure=False): t for t in tasks}
    pending = set(futures)
    lost_since: float | None = None
    try:
        while pending:
            done = _first_done(pending)
            pending -= done
            lost_since = _check_connection(client, lost_since)
            running = min(total_threads(client) if lost_since is None else 0, len(pending))
            if not done:
                yield None, running
            for fut in done:
                yield _row_of(fut, futures[fut], client), running
    except BaseException:
        if pending and client.status == "running":
            client.cancel(list(pending))
        raise


def _first_done(pending: set) -> set:
    """The futures of ``pending`` done within ``TICK_S`` (at least one, else none)."""
    try:
        wait(list(pending), timeout=TICK_S, return_when="FIRST_COMPLETED")
    except (TimeoutError, CancelledError):        # none done yet; cancelled ones are done
        pass
    return {f for f in pending if f.done()}


def scheduler_address(client: Client) -> str:
    """The address the client talks to (``?`` when it has none)."""
    return getattr(client.scheduler, "address", None) or "?"


def _check_connection(client: Client, lost_since: float | None) -> float | None:
    if client.status == "running":
        return None
    now = time.monotonic()
    if lost_since is not None and now - lost_since > LOST_S:
        raise ClusterError(f"lost the Dask scheduler at {scheduler_address(client)} "
                           f"(unreachable for {LOST_S:g} s)")
    return lost_since if lost_since is not None else now


def _row_of(fut, task: PointTask, client: Client) -> dict:
    if fut.status == "finished":
        return fut.result()
    if fut.status == "cancelled":               # only the scheduler's loss cancels a point of ours
        raise ClusterError(f"lost the Dask scheduler at {scheduler_address(client)} (the client's "
                           "connection to it closed)")
    exc = fut.exception() if fut.status == "error" else None
    return failed_row(task, error_text(exc) if exc is not None else f"the task was {fut.status}")
