"""Figures drawn in worker processes, started early so that their imports overlap the engine.

``prewarm()`` starts one fresh interpreter (``python -m zenform.runtime.figures.worker``),
never a fork of a process that may hold a Zenoh session or numba's threads. It imports
matplotlib and the figure modules, then forks into up to ``MAX_WORKERS`` drawing loops.
``submit`` feeds the loops the jobs, ``("module:function", args)``, each to whichever loop is
free, and ``collect`` waits for the paths. A job that no worker finished runs in this
process, so a real error surfaces here.
"""

from __future__ import annotations

import atexit
import importlib
import os
import pickle
import queue
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

Job = tuple[str, tuple]

#: at most this many workers (two cores: they draw while this process writes the npz)
MAX_WORKERS = 2
#: seconds a worker may take to exit once its stdin is closed
EXIT_TIMEOUT = 5.0

_owner = 0          # the pid that started them: a forked child must not use or end them


class Worker:
    """One drawing loop of the worker process ``proc``: the pipe its jobs go down
    (``stdin``) and the one its answers come back on (``stdout``)."""

    def __init__(self, stdin, stdout, proc: subprocess.Popen, siblings: list):
        self.stdin, self.stdout, self.proc = stdin, stdout, proc
        self.siblings = siblings            # every loop of ``proc``, this one included
        self.closed = False

    def poll(self):
        """The worker process's exit code, None while it runs (it exits once every one of
        its loops was closed)."""
        return self.proc.poll()


_workers: list[Worker] = []


def resolve(name: str) -> Callable:
    """``"package.module:function"`` -> the function."""
    module, _, attr = name.partition(":")
    return getattr(importlib.import_module(module), attr)


def run_here(job: Job):
    name, args = job
    return resolve(name)(*args)


def prewarm(workers: int | None = None, plan: tuple | None = None) -> None:
    """Start the workers unless they are running; returns at once. ``plan`` (followers,
    duration, tick, tol): the worker draws made-up figures of that shape first, to warm up
    (``figure_worker --warm``)."""
    global _owner
    if _workers and _owner == os.getpid():
        return
    _workers.clear()
    _owner = os.getpid()
    n = max(1, min(MAX_WORKERS, workers or os.cpu_count() or 1))
    pipes = [(os.pipe(), os.pipe()) for _ in range(n)]        # (jobs r, w), (answers r, w)
    theirs = [fd for (jr, _), (_, aw) in pipes for fd in (jr, aw)]
    warm = [] if plan is None else ["--warm=" + ",".join(repr(v) for v in plan)]
    cmd = [sys.executable, "-m", "zenform.runtime.figures.worker", *warm,
           *[f"{jr},{aw}" for (jr, _), (_, aw) in pipes]]
    try:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, pass_fds=theirs)
    finally:
        for fd in theirs:
            os.close(fd)
    siblings: list[Worker] = []
    for (_, jw), (ar, _) in pipes:
        siblings.append(Worker(os.fdopen(jw, "wb"), os.fdopen(ar, "rb"), proc, siblings))
    _workers.extend(siblings)


def started() -> bool:
    return bool(_workers) and _owner == os.getpid()


def _close(worker: Worker) -> None:
    """Close the loop's pipes (it then exits); once every loop of its process is closed,
    wait for the process (which waits for its forks), killing it after EXIT_TIMEOUT."""
    worker.closed = True
    for stream in (worker.stdin, worker.stdout):
        try:
            stream.close()
        except OSError:
            pass
    if not all(w.closed for w in worker.siblings):
        return
    try:
        worker.proc.wait(timeout=EXIT_TIMEOUT)
    except subprocess.TimeoutExpired:
        worker.proc.kill()
        worker.proc.wait()


def shutdown() -> None:
    """End the workers that were started and not used (also at interpreter exit)."""
    if _owner != os.getpid():
        _workers.clear()
        return
    while _workers:
        _close(_workers.pop())


atexit.register(shutdown)


class Batch:
    """Jobs being drawn by the workers: ``results[i]`` is job i's path, or None if no
    worker finished it."""

    def __init__(self, jobs: list[Job], procs: list[Worker], order: list[int] | None = None):
        self.results: list[Path | None] = [None] * len(jobs)
        self._todo: queue.SimpleQueue = queue.SimpleQueue()
        for i in (range(len(jobs)) if order is None else order):
            # pickled here, now: a feeding thread then only writes bytes (without the GIL),
            # and no loop waits for it while this thread writes the npz and the metrics
            self._todo.put((i, pickle.dumps(jobs[i], protocol=pickle.HIGHEST_PROTOCOL)))
        self._threads = [threading.Thread(target=self._feed, args=(p,), daemon=True) for p in procs]
        for th in self._threads:
            th.start()

    def _feed(self, proc: Worker) -> None:
        try:
            while True:
                try:
                    i, job = self._todo.get_nowait()
                except queue.Empty:
                    return
                proc.stdin.write(job)
                proc.stdin.flush()
                ok, value = pickle.load(proc.stdout)
                if not ok:      # the job failed there: it runs here, and raises here
                    return
                self.results[i] = value
        except (OSError, EOFError, pickle.PickleError):
            return              # a worker that died leaves its jobs to this process
        finally:
            _close(proc)

    def join(self) -> None:
        for th in self._threads:
            th.join()


def submit(jobs: list[Job], order: list[int] | None = None) -> Batch | None:
    """Hand the jobs to the prewarmed workers (which then exit), in ``order`` (job indices;
    the longest first keeps the workers busy to the end); None without workers."""
    if not started() or not jobs:
        return None
    procs = list(_workers)
    _workers.clear()
    return Batch(jobs, procs, order)


def collect(jobs: list[Job], batch: Batch | None) -> list[Path]:
    """Every job's path, in order; a job no worker finished is drawn here."""
    if batch is not None:
        batch.join()
    done = batch.results if batch is not None else [None] * len(jobs)
    return [path if path is not None else run_here(job) for job, path in zip(jobs, done)]


def run_jobs(jobs: list[Job]) -> list[Path]:
    """Every job's path, in order: across the prewarmed workers, else here."""
    return collect(jobs, submit(jobs))
