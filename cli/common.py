"""Options shared by the commands, error-to-exit-code mapping and the progress line."""

from __future__ import annotations

import errno
import re
import sys
import tempfile
import time
from collections import deque
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, NoReturn

import typer

from zenform.agents.errors import DivergenceError, ScenarioError

ScenarioArg = Annotated[Path, typer.Argument(help="Scenario TOML file (e.g. scenarios/paper.toml).",
                                             metavar="SCENARIO")]
SetOpt = Annotated[list[str] | None, typer.Option(
    "--set", "-s", metavar="KEY=VALUE",
    help="Override a key, e.g. --set controller.law=finite_time (a TOML value, else a string); KEY= removes "
         "the key. Repeatable, applied in order.")]
OutOpt = Annotated[Path | None, typer.Option(
    "--out", "-o", metavar="DIR", help="Run directory (default runs/<name>-<engine>-<time>).")]
TolOpt = Annotated[float, typer.Option("--tol", help="Convergence tolerance on the largest |error| component, in "
                                                     "the unit the law declares for it (m for the paper's law).")]
OverwriteOpt = Annotated[bool, typer.Option("--overwrite", help="Reuse an --out directory that holds a run.")]
FiguresOpt = Annotated[bool, typer.Option("--figures/--no-figures", help="Draw the paper's figures as PNG.")]

EXIT_INPUT = 2
EXIT_DIVERGED = 3
EXIT_RUNTIME = 4
EXIT_INTERRUPTED = 130

# an output path the user chose that cannot be written: bad input, not a runtime failure
_PATH_ERRNOS = {errno.ENOTDIR, errno.EACCES, errno.EPERM, errno.EROFS, errno.EEXIST, errno.EISDIR,
                errno.ENOENT, errno.ENAMETOOLONG}


def fail(message: str, code: int) -> NoReturn:
    typer.echo(f"zenform: {message}", err=True)
    raise typer.Exit(code)


def scenario_message(exc: ScenarioError) -> str:
    """One line for one problem; the list (one per line) for several."""
    if len(exc.problems) == 1:
        problem = exc.problems[0]
        if str(problem.value) == exc.source:           # the file itself: say it once
            return f"{exc.source}: {problem.reason}"
        return f"{exc.source}: {problem}"
    return str(exc).rstrip()


def os_message(exc: OSError) -> str:
    """``PATH: reason`` (read or write alike) without Python's ``[Errno N]`` wrapping."""
    reason = exc.strerror or str(exc)
    return f"{exc.filename}: {reason}" if exc.filename is not None else reason


def zenoh_message(exc: BaseException) -> str:
    """A Zenoh library error without its Rust source locations: the innermost OS reason
    (``Address already in use``) when there is one, else the message, paths removed."""
    text = re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(exc))
    inner = re.findall(r"([A-Za-z][^:\[\]]*?) \(os error \d+\)", text)
    return inner[-1] if inner else text.strip(" .[]")


def is_zenoh_error(exc: BaseException) -> bool:
    return type(exc).__module__.split(".")[0] == "zenoh"


def law_message(exc) -> str:
    """A law that raised (``LawError``, either engine): the error, the law's own frames
    (file, line, source) and where the whole traceback is kept."""
    lines = [str(exc), *exc.frames.rstrip("\n").split("\n")] if exc.frames else [str(exc)]
    if exc.error_file:
        lines.append(f"zenform: the whole traceback is in {exc.error_file}")
    return "\n".join(lines)


@contextmanager
def errors_to_exit():
    """Library exceptions become one message and an exit status; nothing else prints."""
    from zenform.runtime.errors import LawError
    from zenform.runtime.launch.options import OptionError
    from zenform.runtime.results.rundir import RunDirError

    try:
        yield
    except LawError as exc:       # before RuntimeError: the law's own frames, no zenform frame
        fail(law_message(exc), EXIT_RUNTIME)
    except ScenarioError as exc:
        fail(scenario_message(exc), EXIT_INPUT)
    except OptionError as exc:    # options the scenario or each other rule out (they name the option)
        fail(str(exc), EXIT_INPUT)
    except RunDirError as exc:
        fail(str(exc), EXIT_INPUT)
    except DivergenceError as exc:
        fail(str(exc), EXIT_DIVERGED)
    except KeyboardInterrupt:
        fail("interrupted", EXIT_INTERRUPTED)
    except OSError as exc:        # a folder that cannot be written (input), a full disk (runtime)
        fail(os_message(exc), EXIT_INPUT if exc.errno in _PATH_ERRNOS else EXIT_RUNTIME)
    except RuntimeError as exc:   # TransportError and friends subclass RuntimeError
        named = type(exc) is not RuntimeError          # our own TransportError family: keep its name
        fail(f"{type(exc).__name__}: {exc}" if named else str(exc), EXIT_RUNTIME)
    except Exception as exc:      # zenoh.ZError: a busy port, a malformed endpoint
        if not is_zenoh_error(exc):
            raise
        fail(f"Zenoh: {zenoh_message(exc)}", EXIT_RUNTIME)


@contextmanager
def input_errors(option: str | None = None):
    """A value an option refuses (``ValueError`` while the options are built) as one line and
    exit 2, after ``OPTION: `` when given."""
    try:
        yield
    except ValueError as exc:
        fail(f"{option}: {exc}" if option else str(exc), EXIT_INPUT)


def writable_target(path: Path, option: str, *, is_file: bool) -> None:
    """Refuse (exit 2) an output path that cannot be created: a parent that is a file, or a
    folder that cannot be written. Checked before any work, so nothing runs in vain."""
    path = Path(path)
    if is_file and path.is_dir():
        fail(f"{option} {path}: is a folder; give a file name", EXIT_INPUT)
    if not is_file and path.exists() and not path.is_dir():
        fail(f"{option} {path}: exists and is not a folder", EXIT_INPUT)
    parent = path.parent if is_file else path
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        fail(f"{option} {path}: {parent} is a file, not a folder", EXIT_INPUT)
    try:                          # a probe, not os.access: root passes that where it cannot write
        with tempfile.TemporaryFile(dir=parent, prefix=".zenform-probe-"):
            pass
    except OSError as exc:
        fail(f"{option} {path}: cannot write in {parent}: {exc.strerror or exc}", EXIT_INPUT)


def faults_line(totals: dict) -> str:
    """The faults of a run in one line (``zenform sim`` and ``zenform run``)."""
    return (f"faults: {totals.get('state_messages_dropped', 0)} state messages dropped, "
            f"{totals.get('state_messages_delayed', 0)} delayed, "
            f"{len(totals.get('crashed', []))} follower(s) crashed (faults.npz)")


#: seconds over which the live ticks/s is measured (a moving rate, not since the start)
RATE_WINDOW = 2.0


class MovingRate:
    """Ticks per second over the reports of the last RATE_WINDOW seconds of wall time (over
    the last two, when they are further apart): a start-up pause (compiling, waiting for
    agents) leaves the rate with the next report. Keeps at most ``maxlen`` reports."""

    def __init__(self, window: float = RATE_WINDOW, maxlen: int = 256):
        self.window = window
        self._seen: deque[tuple[float, int]] = deque(maxlen=maxlen)

    def __call__(self, wall: float, done: int) -> float:
        seen = self._seen
        seen.append((wall, done))
        while len(seen) > 2 and wall - seen[0][0] > self.window:
            seen.popleft()
        w0, d0 = seen[0]
        return (done - d0) / (wall - w0) if wall > w0 else 0.0


class ProgressLine:
    """A live line on stderr: simulated time, ticks per second (``MovingRate``), broadcasts so far."""

    def __init__(self, tick: float, label: str = ""):
        self.tick = tick
        self.label = label
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self._last_pct: float = -10
        self._rate = MovingRate()
        self._rate(0.0, 0)

    def __call__(self, done: int, total: int, sent: int, extra: str = "") -> None:
        wall = time.perf_counter() - self.t0
        rate = self._rate(wall, done)
        pct = 100.0 * done / total if total else 100.0
        line = (f"{self.label}t = {done * self.tick:7.3f} / {total * self.tick:.3f} s  "
                f"{rate:8.0f} ticks/s  {sent} broadcasts{extra}")
        if self.tty:
            sys.stderr.write("\r\x1b[K" + line + ("\n" if done >= total else ""))
            sys.stderr.flush()
        elif pct - self._last_pct >= 10 or done >= total:
            self._last_pct = pct
            sys.stderr.write(line + "\n")


class StatusLine:
    """Start-up phases on stderr ("compiling the kernel (once)", "waiting for agents 3/4"):
    on a terminal each replaces the last, and the progress line replaces them; else one
    line each."""

    def __init__(self, label: str = ""):
        self.label = label
        self.tty = sys.stderr.isatty()

    def __call__(self, text: str) -> None:
        if self.tty:
            sys.stderr.write(f"\r\x1b[K{self.label}{text}")
        else:
            sys.stderr.write(f"{self.label}{text}\n")
        sys.stderr.flush()


def load(scenario: Path, sets: list[str] | None):
    from zenform.agents.scenario import load_scenario

    return load_scenario(scenario, sets or [])
