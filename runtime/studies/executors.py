"""Where sweep points run: local processes, or the workers of a Dask cluster.

Both give the rows as points finish, and a tick (``None``) at least every ``TICK_S`` so the
progress line moves while points run. A point whose code raised past ``run_point`` (a lost
process pool, a worker killed more often than Dask's allowed failures) comes back as a
failed row, never as an exception of the sweep.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Generator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager

from zenform.runtime.launch.agent_server import main_left_out
from zenform.runtime.studies.point import PointTask, failed_row, run_task

TICK_S = 1.0                 # the progress line's refresh while no point finishes
#: one row per finished point, or None for a tick; with the points a worker holds now
Finished = Generator[tuple[dict | None, int], None, None]


def error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def default_workers(n_points: int, distributed: bool) -> int:
    """A distributed point is already N + 1 processes: one at a time; else one per core."""
    return 1 if distributed else max(1, min(n_points, os.cpu_count() or 1))


def local_rows(tasks: list[PointTask], workers: int) -> Finished:
    """Run ``tasks`` in ``workers`` spawned processes. Ctrl-C ends the workers mid-point and
    cancels what has not started."""
    with _local_pool(workers) as pool:
        with main_left_out():        # the workers start on the first submit, without the caller's __main__
            futures = {pool.submit(run_task, t): t for t in tasks}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=TICK_S, return_when=FIRST_COMPLETED)
            running = min(workers, len(pending))
            if not done:
                yield None, running
            for fut in done:
                exc = fut.exception()
                yield (failed_row(futures[fut], error_text(exc)) if exc else fut.result()), running


@contextmanager
def _local_pool(workers: int):
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))
    try:
        yield pool
    except BaseException:
        # stop at once: cancel what has not started, end the workers mid-run
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
