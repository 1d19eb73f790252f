"""A figure worker (``python -m zenform.runtime.figures.worker [--warm=N,DURATION,TICK,TOL]
JOBS_FD,ANSWERS_FD ...``, started by figure_pool).

Imports what drawing needs at once, then forks into one drawing loop per pair of pipes
given (the first loop stays in this process, which waits for the others at the end): each
reads pickled ``("module:function", args)`` jobs from its jobs pipe until it closes,
answering each on its answers pipe with ``(True, path)`` or ``(False, error text)``.
Anything the libraries print goes to stderr, never into the answers. The fork is of a
process that imported only numpy, matplotlib and the figure modules (no Zenoh, no numba,
no threads of its own).

Every renderer of this process shares its text measurements (``figure_cache``). With
``--warm`` (N followers, the run's duration and tick, the tolerance) it first draws each
kind of figure once on made-up data (``figure_warm``) and builds the figures and axes the
run's figures will need (``figure_frames``), stopping as soon as a job arrives, so the
forks start with everything matplotlib does once already done; it warms up at a lower
priority (WARM_NICE: the engine's threads share the cores), and freezes the collector
before it forks (the forks never scan, so never copy, the pages they inherit). It ends
with ``os._exit`` once its loops are done: the interpreter's own teardown (collecting
matplotlib's objects) took 0.1-0.6 s that the command waited for.
"""

from __future__ import annotations

import gc
import os
import pickle
import select
import sys

from zenform.runtime.figures.pool import run_here


def _warm(plan: tuple | None = None, jobs_fds: list[int] = ()) -> int:
    """Import and load what drawing needs; with ``plan`` (followers, duration, tick, tol)
    also draw each kind of figure once and build the frames of the run's figures
    (``figure_frames``), until a job is waiting on ``jobs_fds``. Returns how many of
    those steps were done."""
    from zenform.runtime.figures import cache as figure_cache, paths as figure_paths, series as figure_series, triggers as figure_triggers  # noqa: F401
    from zenform.runtime.figures.style import plt

    figure_cache.share()
    fig = plt.figure(figsize=(1, 1))          # loads the fonts and the mathtext parser
    fig.text(0.5, 0.5, "$e_{i,x}$ (m)")
    fig.canvas.draw()
    plt.close(fig)
    if plan is None:
        return 0
    from zenform.runtime.figures import frames as figure_frames, warm as figure_warm

    done = 0
    before = _lower_priority()                 # the engine's threads come first
    try:                                       # made-up figures first: they would take the frames
        for step in figure_warm.steps(*plan) + figure_frames.steps(*plan):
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


def _loop(pair: tuple[int, int], others: list[tuple[int, int]]) -> None:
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
