"""A follower's law that raised, as text: the one-line reason, the law's own frames and the
whole traceback.

Both engines end a run whose law raises alike (``errors.LawError``): the reason and the law's
frames (its files and lines, no frame of zenform's runtime) make the one message on stderr, and
the whole traceback goes to the run directory's ``error.txt``. A distributed agent puts all
three in its ``Fault``'s reason (``fault_reason``), and the coordinator's ``AgentFailed``
splits them again, so the frames are chosen where the paths are the agent's own.
"""

from __future__ import annotations

import os
import sysconfig
import traceback
from pathlib import Path

import zenform.agents
import zenform.runtime
from zenform.agents.errors import DivergenceError
from zenform.runtime.errors import TRACEBACK_HEAD, AgentFailed, LawError, TransportError

#: characters of the whole traceback a ``Fault`` carries (its last ones): a Fault travels on
#: the clock plane, whose messages are at most ``codec.MAX_CONTROL`` (64 KiB)
MAX_TRACEBACK = 16_000


def _folder(module) -> str:
    return str(Path(module.__path__[0]).resolve()) + os.sep


def _installed() -> tuple[str, ...]:
    """The standard library's and the installed packages' folders."""
    paths = {sysconfig.get_paths().get(k) for k in ("stdlib", "platstdlib", "purelib", "platlib")}
    return tuple(str(Path(p).resolve()) + os.sep for p in paths if p)


def law_frames(tb) -> list[traceback.FrameSummary]:
    """The law's own frames of the traceback ``tb``: those after the last frame of zenform's
    runtime (its call into the law), less the standard library's and installed packages'
    (numpy's own, say; zenform's shipped laws count as the law's). When all of them are
    library frames, the last; none when the error is the runtime's own."""
    runtime, agents, installed = _folder(zenform.runtime), _folder(zenform.agents), _installed()
    frames = traceback.extract_tb(tb)
    paths = [str(Path(f.filename).resolve()) if f.filename and not f.filename.startswith("<") else f.filename
             for f in frames]
    last = max((n for n, p in enumerate(paths) if p.startswith(runtime)), default=-1)
    tail = list(range(last + 1, len(frames)))
    own = [n for n in tail if paths[n].startswith(agents) or not paths[n].startswith(installed)]
    return [frames[n] for n in (own or tail[-1:])]


def one_line(exc: BaseException) -> str:
    """``Type: message`` on one line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def whole_traceback(exc: BaseException) -> str:
    """The traceback as Python prints it, its last ``MAX_TRACEBACK`` characters."""
    text = "".join(traceback.format_exception(exc))
    if len(text) <= MAX_TRACEBACK:
        return text
    return f"{TRACEBACK_HEAD}\n  ... (the first {len(text) - MAX_TRACEBACK:,} characters left out)\n" + \
        text[-MAX_TRACEBACK:]


def fault_reason(exc: BaseException) -> str:
    """What an agent's ``Fault`` says of ``exc``: one line for the runtime's own errors
    (``TransportError``), a ``DivergenceError`` (the state, not the code, went wrong) and an
    exception never raised; for any other, that line, the law's frames and the whole
    traceback (``errors.AgentFailed`` splits them)."""
    if isinstance(exc, (TransportError, DivergenceError)) or exc.__traceback__ is None:
        return one_line(exc)
    frames = "".join(traceback.format_list(law_frames(exc.__traceback__)))
    return f"{one_line(exc)}\n{frames}{whole_traceback(exc)}"


def law_error(exc: BaseException, agent: int, tick: int | None, partial=None) -> LawError | None:
    """``exc``, raised while follower ``agent`` ran tick ``tick`` (None: was built), as a ``LawError`` (with
    ``partial``, the record so far); None when no frame of it is the law's (the runtime's own
    error, to be raised as it is)."""
    reason = fault_reason(exc)
    failed = LawError(agent, tick, reason)
    if not failed.frames:
        return None
    failed.partial = partial
    return failed


def as_law_error(exc: BaseException) -> LawError | None:
    """An agent's ``AgentFailed`` whose reason holds the law's frames, as a ``LawError``
    (None for any other error). Its frames are also a note, which Python shows under the
    error (the law's traceback ran in the agent's process, not here)."""
    if isinstance(exc, LawError) or not isinstance(exc, AgentFailed) or not exc.frames:
        return exc if isinstance(exc, LawError) else None
    law = LawError(exc.agent, exc.tick, f"{exc.reason}\n{exc.frames}{exc.traceback}")
    law.add_note(f"the law's own frames, in agent {exc.agent}'s process:\n{exc.frames.rstrip()}")
    return law
