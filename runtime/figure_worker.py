"""A figure worker (``python -m zenform.runtime.figure_worker``, started by figure_pool).

Imports what drawing needs at once, then reads pickled ``("module:function", args)`` jobs
from stdin until it closes, answering each on stdout with ``(True, path)`` or ``(False, error
text)``. Anything else the libraries print goes to stderr, never into the answers.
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


def main() -> int:
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)                              # stray prints land on stderr
    _warm()
    serve(sys.stdin.buffer, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
