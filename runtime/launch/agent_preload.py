"""What the agents' fork server imports once, before it forks any agent (``agent_server``).

The server imports the modules an agent process needs (``MODULES``: numpy, numba, the agent
and the spawn target) once, and sets up numba's compiler context and the cached kernels. So
every agent forked from the server starts with them loaded. The imports run with ``zenoh``
blocked (``BLOCKED``): a module that would import Zenoh is left out, so the server never
holds a Zenoh session or Zenoh's threads. docs/runtime.md, "Where agent processes come from".
"""

from __future__ import annotations

import atexit
import importlib
import os
import select
import signal
import sys
from types import FrameType
from typing import Any

#: the modules an agent process needs, in import order (none of them may import zenoh)
MODULES = ("numpy", "numba", "zenform.agents.agent", "zenform.runtime.launch.spawn")
#: the module whose numba dispatchers ``_load_cached_kernels`` fills from the on-disk cache
KERNEL = "zenform.agents.kernel"
#: modules kept out of the fork server
BLOCKED = ("zenoh",)


def _import_blocked(names, blocked, gone=lambda: False) -> list[str]:
    """Import ``names`` with ``blocked`` unimportable; the names that imported. Leaves at
    once (``os._exit``) if ``gone()`` says, between two imports, that no one needs them."""
    saved = {b: sys.modules.get(b) for b in blocked}
    for b in blocked:
        sys.modules[b] = None  # type: ignore[assignment]  # None: ``import zenoh`` raises ImportError meanwhile
    done = []
    try:
        for name in names:
            if gone():
                os._exit(0)
            try:
                importlib.import_module(name)
                done.append(name)
            except ImportError:
                pass
    finally:
        for b, mod in saved.items():
            if mod is None:
                del sys.modules[b]
            else:                       # cannot happen in a fresh fork server
                sys.modules[b] = mod
    return done


def _numba_context() -> None:
    """numba's typing and target contexts, which its first compile or cache load sets up
    (0.15-0.2 s of CPU: registries, the runtime's helper functions)."""
    try:
        from numba.core.registry import cpu_target

        cpu_target.typing_context.refresh()
        cpu_target.target_context.refresh()
    except Exception:  # noqa: BLE001 - an optimisation: the agent sets it up if this fails
        pass


def _load_cached_kernels() -> int:
    """Load every compiled kernel that numba's on-disk cache holds for this source (the
    dispatchers of ``zenform.agents.kernel``, each signature its index lists), without ever
    compiling one: an agent forked afterwards calls them at once (its own cache load took
    0.05-0.25 s). numba's cache branch of ``Dispatcher.compile``, by hand; any failure
    leaves the loading to the agent, as before. Returns how many were loaded."""
    loaded = 0
    try:
        from numba.core.compiler_lock import global_compiler_lock
        from numba.core.dispatcher import Dispatcher

        kernel = importlib.import_module(KERNEL)
        # numba's private cache API (``_cache``, ``targetctx.codegen``), which its types leave out
        dispatchers: list[Any] = [v for v in vars(kernel).values() if isinstance(v, Dispatcher)]
        for disp in dispatchers:
            cache = disp._cache
            index = getattr(getattr(cache, "_cache_file", None), "_load_index", None)
            if index is None:
                continue
            codegen = disp.targetctx.codegen()
            for key in index():
                sig = key[0]
                if key != cache._index_key(sig, codegen):    # another machine's or source's
                    continue
                with global_compiler_lock:
                    cres = cache.load_overload(sig, disp.targetctx)
                    if cres is None:
                        continue
                    if not cres.objectmode:
                        disp.targetctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
                    disp.add_overload(cres)
                    loaded += 1
    except Exception:  # noqa: BLE001 - an optimisation: the agent loads what it needs itself
        pass
    return loaded


def _server_frame() -> FrameType | None:
    """The frame of ``multiprocessing.forkserver.main`` if it is importing this module."""
    frame: FrameType | None = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_name == "main" and frame.f_globals.get("__name__") == "multiprocessing.forkserver":
            return frame
        frame = frame.f_back
    return None


def _launcher_gone(server) -> bool:
    """Whether the launcher that started the server already exited (a run refused on bad
    input): the server's "alive" pipe (``main``'s ``alive_r``) is at its end, so the
    server need not finish its imports (and keep the launcher's stderr open meanwhile)."""
    fd = server.f_locals.get("alive_r") if server is not None else None
    if not isinstance(fd, int):
        return False
    try:
        return bool(select.select([fd], [], [], 0)[0])
    except (OSError, ValueError):
        return False


def _quiet_stdout(server) -> None:
    """The server's stdout to /dev/null: the agents get the launcher's (``agent_server.Stdio``),
    and a pipe the launcher's stdout goes to then closes when the launcher exits, not when
    the server does (its stderr stays, for its own errors). Not if fd 1 is one of the
    server's own (a launcher started with its stdout closed hands it the next free numbers)."""
    if 1 in (server.f_locals.get("listener_fd"), server.f_locals.get("alive_r")):
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.close(null)
    except OSError:
        pass


def _leave_at_once(pid: int) -> None:
    """The server's exit (its launcher gone): skip the interpreter's teardown of numba and
    numpy (0.3-0.4 s, measured), so that its agents' PDEATHSIG follows at once. Not in a
    forked agent, which inherits this handler (other pid)."""
    if os.getpid() == pid:
        sys.stderr.flush()
        os._exit(0)


_SERVER = _server_frame()
if _SERVER is not None:
    # Ctrl-C reaches the whole process group: the server leaves it to the launcher (it
    # ignores SIGINT once serving; so do the agents, agent_process.agent_main)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
PRELOADED = _import_blocked(MODULES, BLOCKED, gone=lambda server=_SERVER: _launcher_gone(server))
if "numba" in PRELOADED:
    _numba_context()
    if _SERVER is not None:
        _load_cached_kernels()
if _SERVER is not None:
    _quiet_stdout(_SERVER)
    atexit.register(_leave_at_once, os.getpid())
del _SERVER
