"""Options shared by the commands, error-to-exit-code mapping and the progress line."""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Optional

import typer

from zenform.agents.errors import DivergenceError, ScenarioError

ScenarioArg = Annotated[Path, typer.Argument(help="Scenario TOML file (e.g. scenarios/paper.toml).")]
SetOpt = Annotated[Optional[list[str]], typer.Option(
    "--set", "-s", help="Override a key: --set controller.law=finite_time (TOML value, else a string). Repeatable.")]
OutOpt = Annotated[Optional[Path], typer.Option("--out", "-o", help="Run directory (default runs/<name>-<engine>-<time>).")]
TolOpt = Annotated[float, typer.Option("--tol", help="Convergence tolerance on the largest |error| component (m).")]
OverwriteOpt = Annotated[bool, typer.Option("--overwrite", help="Reuse an --out directory that holds a run.")]
FiguresOpt = Annotated[bool, typer.Option("--figures/--no-figures", help="Draw the paper's figures as PNG.")]

EXIT_INPUT = 2
EXIT_DIVERGED = 3
EXIT_RUNTIME = 4
EXIT_INTERRUPTED = 130


def fail(message: str, code: int) -> None:
    typer.echo(f"zenform: {message}", err=True)
    raise typer.Exit(code)


@contextmanager
def errors_to_exit():
    """Library exceptions become one message and an exit status; nothing else prints."""
    from zenform.runtime.rundir import RunDirError

    try:
        yield
    except ScenarioError as exc:
        fail(str(exc), EXIT_INPUT)
    except RunDirError as exc:
        fail(str(exc), EXIT_INPUT)
    except DivergenceError as exc:
        fail(str(exc), EXIT_DIVERGED)
    except KeyboardInterrupt:
        fail("interrupted", EXIT_INTERRUPTED)
    except RuntimeError as exc:   # TransportError and friends subclass RuntimeError
        fail(f"{type(exc).__name__}: {exc}", EXIT_RUNTIME)


class Progress:
    """A live line on stderr: simulated time, ticks per second, broadcasts so far."""

    def __init__(self, tick: float, label: str = ""):
        self.tick = tick
        self.label = label
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self._last_pct = -10

    def __call__(self, done: int, total: int, sent: int, extra: str = "") -> None:
        wall = time.perf_counter() - self.t0
        rate = done / wall if wall > 0 else 0.0
        pct = 100.0 * done / total if total else 100.0
        line = (f"{self.label}t = {done * self.tick:7.3f} / {total * self.tick:.3f} s  "
                f"{rate:8.0f} ticks/s  {sent} broadcasts{extra}")
        if self.tty:
            sys.stderr.write("\r" + line + ("\n" if done >= total else ""))
            sys.stderr.flush()
        elif pct - self._last_pct >= 10 or done >= total:
            self._last_pct = pct
            sys.stderr.write(line + "\n")


def load(scenario: Path, sets: list[str] | None):
    from zenform.agents.scenario import load_scenario

    return load_scenario(scenario, sets or [])
