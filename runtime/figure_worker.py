"""A figure worker (``python -m zenform.runtime.figure_worker JOBS_FD,ANSWERS_FD ...``,
started by figure_pool).

Imports what drawing needs at once, then forks into one drawing loop per pair of pipes
given (the first loop stays in this process, which waits for the others at the end): each
reads pickled ``("module:function", args)`` jobs from its jobs pipe until it closes,
answering each on its answers pipe with ``(True, path)`` or ``(False, error text)``.
Anything the libraries print goes to stderr, never into the answers. The fork is of a
process that imported only numpy, matplotlib and the figure modules (no Zenoh, no numba,
no threads of its own).
"""

from __future__ import annotations

import os
import pickle
import sys

from zenform.runtime.figure_pool import run_here


def _warm() -> None:
    from zenform.runtime import figure_paths, figure_series, figure_triggers  # noqa: F401
    from zenform.runtime.figure_style import plt

    fig = plt.figure(figsize=(1, 1))          # loads the fonts and the mathtext parser
    fig.text(0.5, 0.5, "$e_{i,x}$ (m)")
    fig.canvas.draw()
    plt.close(fig)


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
    pairs = [tuple(int(fd) for fd in arg.split(",")) for arg in argv]
    os.dup2(2, 1)                              # stray prints land on stderr
    _warm()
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
    sys.exit(main(sys.argv[1:]))
