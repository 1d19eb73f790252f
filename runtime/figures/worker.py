"""A figure worker process, started by ``pool``: one import of matplotlib, then drawing loops.

``python -m zenform.runtime.figures.worker [--warm=N,DURATION,TICK,TOL] JOBS_FD,ANSWERS_FD ...``
imports what drawing needs, then forks into one loop per pair of pipes. Each loop reads
pickled ``("module:function", args)`` jobs until its pipe closes, and answers each with
``(True, path)`` or ``(False, error text)``. With ``--warm`` the worker first draws each kind
of figure once on made-up data and builds the run's frames (``warm``, ``frames``), at a lower
priority, until a job arrives. It leaves with ``os._exit``.
"""

from __future__ import annotations

import gc
import os
import pickle
import select
import sys
from collections.abc import Sequence

from zenform.runtime.figures import cache as figure_cache
from zenform.runtime.figures import warm as figure_warm
from zenform.runtime.figures.pool import run_here
from zenform.runtime.figures.style import plt


def _warm(plan: tuple | None = None, jobs_fds: Sequence[int] = ()) -> int:
    """Load what drawing needs (fonts, the mathtext parser; the imports are this module's);
    with ``plan`` (followers, duration, tick, tol) also draw each kind of figure once and
    build the frames of the run's figures (``figure_warm.frame_steps``), until a job is
    waiting on ``jobs_fds``. Returns how many of those steps were done."""
    figure_cache.share()
    fig = plt.figure(figsize=(1, 1))          # loads the fonts and the mathtext parser
    fig.text(0.5, 0.5, "$e_{i,x}$ (m)")
    fig.canvas.draw()
    plt.close(fig)
    if plan is None:
        return 0
    done = 0
    before = _lower_priority()                 # the engine's threads come first
    try:                                       # made-up figures first: they would take the frames
        for step in figure_warm.steps(*plan) + figure_warm.frame_steps(*plan):
            if jobs_fds and select.select(list(jobs_fds), [], [], 0)[0]:
                break                          # the run's figures are here
            step()
            done += 1
    finally:
        _restore_priority(before)
    return done


#: niceness added while warming up (the engine's kernel and disturbance threads share the cores)
WARM_NICE = 10


def _lower_priority() -> int | None:
    try:
        before = os.getpriority(os.PRIO_PROCESS, 0)
        os.setpriority(os.PRIO_PROCESS, 0, before + WARM_NICE)
        return before
    except (AttributeError, OSError):
        return None


def _restore_priority(before: int | None) -> None:
    """Back to the priority it had, for the run's own figures (an unprivileged process may
    not raise it again: its figures then draw at the lower one, on cores the engine left)."""
    if before is not None:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, before)
        except OSError:
            pass


def parse_plan(arg: str) -> tuple:
    """``--warm=N,DURATION,TICK,TOL`` -> (N, DURATION, TICK, TOL)."""
    n, duration, tick, tol = arg.split("=", 1)[1].split(",")
    return int(n), float(duration), float(tick), float(tol)


def serve(inp, out) -> None:
    while True:
        try:
            job = pickle.load(inp)
        except EOFError:
            return
        try:
            answer = (True, run_here(job))
        except Exception as exc:  # noqa: BLE001 - the caller redraws it and sees the error
            answer = (False, f"{type(exc).__name__}: {exc}")
        pickle.dump(answer, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()


def _loop(pair: tuple[int, ...], others: list[tuple[int, ...]]) -> None:
    for fd in (fd for p in others for fd in p):
        os.close(fd)
    with os.fdopen(pair[0], "rb") as inp, os.fdopen(pair[1], "wb") as out:
        serve(inp, out)


def main(argv: list[str]) -> int:
    plans = [parse_plan(arg) for arg in argv if arg.startswith("--warm=")]
    pairs = [tuple(int(fd) for fd in arg.split(",")) for arg in argv if not arg.startswith("--")]
    os.dup2(2, 1)                              # stray prints land on stderr
    _warm(plans[0] if plans else None, [jobs for jobs, _ in pairs])
    gc.collect()
    gc.freeze()        # what the forks inherit is never scanned by their collections (no page copies)
    forks = []
    for k, pair in enumerate(pairs[1:], start=1):
        pid = os.fork()
        if pid == 0:                           # a drawing loop of its own
            code = 1
            try:
                _loop(pair, [p for j, p in enumerate(pairs) if j != k])
                code = 0
            finally:
                os._exit(code)
        forks.append(pid)
    if pairs:
        _loop(pairs[0], pairs[1:])
    for pid in forks:
        os.waitpid(pid, 0)
    return 0


if __name__ == "__main__":
    code = main(sys.argv[1:])
    sys.stderr.flush()
    os._exit(code)                             # no teardown: the answers are all sent
