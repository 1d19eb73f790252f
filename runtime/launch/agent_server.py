"""Where agent processes come from: a fork server preloaded with numpy, numba and the kernel.

``prestart()`` starts ``multiprocessing``'s fork server, a fresh interpreter that imports
``agent_preload`` while the launcher loads the scenario and opens the routers. Each agent is
then a fork of that server, which never imports Zenoh. ``entry`` gives a forked agent what a
spawned child gets from its parent: the environment, stdio, working directory and ``sys.path``.
``fingerprint`` detects stale preloaded code, and then the agents are spawned instead.
``main_left_out`` starts an agent, forked or spawned, without the caller's ``__main__`` (a
script without an ``if __name__ == "__main__"`` guard, a notebook's kernel, ``python -m``).
docs/runtime.md, "Where agent processes come from".
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import os
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from multiprocessing import spawn as mp_spawn
from pathlib import Path
from typing import Any

import zenform.agents
import zenform.runtime

PRELOAD = "zenform.runtime.launch.agent_preload"
#: ``ZENFORM_AGENT_START=spawn`` spawns every agent instead (a fresh interpreter each)
START_ENV = "ZENFORM_AGENT_START"
#: environment variables read when the preloaded modules are imported
IMPORT_ENV = ("NUMBA_", "PYTHON", "OMP_", "OPENBLAS_", "MKL_", "LLVM", "XDG_CACHE_HOME", "HOME")

#: the keys of ``multiprocessing``'s preparation data that make a new process import the
#: parent's ``__main__`` (by module name, ``python -m``; or by path, a script) before its target
MAIN_KEYS = ("init_main_from_name", "init_main_from_path")

_started: tuple | None = None      # (pid, fingerprint) of the server this process started
_no_main = threading.local()       # set while this thread starts an agent (``main_left_out``)
_stdlib_preparation_data: Any = None   # multiprocessing.spawn's own, once ``main_left_out`` wraps it
_wrap_lock = threading.Lock()


def available() -> bool:
    """Whether agents may come from the fork server: the platform has one and
    ``$ZENFORM_AGENT_START`` is not ``spawn``."""
    return os.environ.get(START_ENV, "") != "spawn" and "forkserver" in mp.get_all_start_methods()


def fingerprint() -> tuple:
    """What the server's imports depend on: the interpreter, zenform's source files (names,
    sizes, mtimes, every room's) and the environment variables of IMPORT_ENV."""
    files = []
    for pkg in (zenform.agents, zenform.runtime):
        root = Path(pkg.__path__[0])            # the package's folder

        for path in sorted(root.rglob("*.py")):
            try:
                st = path.stat()
            except OSError:
                continue
            files.append((str(path.relative_to(root)), st.st_size, st.st_mtime_ns))
    env = sorted((k, v) for k, v in os.environ.items() if k.startswith(IMPORT_ENV))
    return (sys.executable, tuple(files), tuple(env))


def prestart() -> bool:
    """Start the fork server now (it imports while the caller goes on); True if it runs
    (or already ran) for this process. False if the platform has none, spawn was asked
    for, or this process's ``multiprocessing`` fork server was started by other code (its
    preloads are unknown: the agents are then spawned)."""
    global _started
    if not available():
        return False
    if _started is not None and _started[0] == os.getpid():
        return True
    from multiprocessing import forkserver

    if getattr(forkserver._forkserver, "_forkserver_pid", None) is not None:
        return False        # started by someone else, with other preloads: not ours to use
    mp.set_forkserver_preload([PRELOAD])
    forkserver.ensure_running()
    _started = (os.getpid(), fingerprint(), time.time())
    return True


def started_at() -> float | None:
    """The wall time this process started its fork server (None: not started here)."""
    return _started[2] if _started is not None and _started[0] == os.getpid() else None


def context():
    """The ``multiprocessing`` context for agent processes: the fork server's when it was
    started by ``prestart`` (done here if not) and its imports are still current, else spawn."""
    if prestart() and _started is not None and _started[1] == fingerprint():
        return mp.get_context("forkserver")
    return mp.get_context("spawn")


def _preparation_data(name: str) -> dict:
    """``multiprocessing.spawn.get_preparation_data``, less ``MAIN_KEYS`` for a process this
    thread starts inside ``main_left_out`` (every other caller gets it unchanged)."""
    data = _stdlib_preparation_data(name)
    if getattr(_no_main, "on", False):
        for key in MAIN_KEYS:
            data.pop(key, None)
    return data


def defined_in_main(obj: object) -> bool:
    """Whether ``obj`` (an ``agent_factory``) pickles as a name in ``__main__``: an agent can
    only find it by running the caller's ``__main__`` (a guarded script's)."""
    return getattr(obj, "__module__", None) == "__main__"


@contextmanager
def main_left_out(leave_out: bool = True) -> Iterator[None]:
    """Processes this thread starts in the block (fork server or spawn alike) do not import
    the caller's ``__main__`` (``leave_out`` False: they do, as ``multiprocessing`` does by
    default). An agent's target, its spec and the law are importable by name, so re-running a
    script's top level (or a notebook kernel's launcher) is not needed, and a script without a
    ``__main__`` guard would start a second run in each agent. ``multiprocessing`` reads the
    preparation data from ``spawn.get_preparation_data`` while a process starts; that function
    is wrapped once, and only this thread's starts see the change."""
    if not leave_out:
        yield
        return
    global _stdlib_preparation_data
    with _wrap_lock:
        if _stdlib_preparation_data is None:
            _stdlib_preparation_data = mp_spawn.get_preparation_data
            setattr(mp_spawn, "get_preparation_data", _preparation_data)  # noqa: B010 - a module's function
    _no_main.on = True
    try:
        yield
    finally:
        _no_main.on = False


class Stdio:
    """The launcher's stdout and stderr, handed to an agent as file descriptors (a forked
    agent would otherwise write to the server's, which are those of when it started)."""

    def __reduce__(self):
        from multiprocessing import reduction

        return (_install_stdio, tuple(reduction.DupFd(fd) if _is_open(fd) else None for fd in (1, 2)))


def _is_open(fd: int) -> bool:
    try:
        os.fstat(fd)
        return True
    except OSError:            # a launcher started with its stdout closed: the agent keeps its own
        return False


def _install_stdio(out, err) -> None:
    for dup, target in ((out, 1), (err, 2)):
        fd = dup.detach() if dup is not None else target
        if fd != target:
            os.dup2(fd, target)
            os.close(fd)


def _close_alive_pipe() -> None:
    """Drop this agent's copy of the server's "alive" pipe, so that the server sees the
    launcher go (and the agents' PDEATHSIG fires) even while agents are alive."""
    try:
        from multiprocessing import forkserver

        server: Any = forkserver._forkserver        # its private state, which typeshed leaves out
        fd = server._forkserver_alive_fd            # None in a spawned child
        if fd is not None:
            os.close(fd)
            server._forkserver_alive_fd = None
    except (AttributeError, OSError):
        pass


def entry(target, args: tuple, env: dict, stdio) -> None:
    """An agent process's first frame, forked or spawned: the launcher's environment
    (``stdio``: its stdout and stderr, already in place when unpickled), then ``target(*args)``
    and the atexit handlers (a forked child leaves with ``os._exit``)."""
    _close_alive_pipe()
    os.environ.clear()
    os.environ.update(env)
    try:
        target(*args)
    finally:
        atexit._run_exitfuncs()
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
