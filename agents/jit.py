"""How the kernels are compiled: numba's on-disk cache keyed on agents/, the marker that says
the paper's step is compiled, and the two decorators (``compiled``, ``inlined``)."""

from __future__ import annotations

import hashlib
import os
import sys
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
from numba import config as numba_config
from numba import njit
from numba.extending import register_jitable

F = TypeVar("F", bound=Callable[..., Any])

#: the file of ``agent_step`` (agents/kernel.py), named rather than imported: kernel.py
#: imports this module's decorators
KERNEL_SOURCE = str(Path(__file__).with_name("kernel.py"))


def _cache_dir() -> str:
    """numba's on-disk cache, keyed on every source file of agents/.

    numba checks only the jitted function's own file, so an edit to an inlined helper in
    another module (sign.py, observer.py, ...) would load a stale kernel: the digest in the
    folder name makes such an edit compile afresh.
    """
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + path.read_bytes())
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "zenform", "numba")
    return os.path.join(base, digest.hexdigest()[:16])


def warm_marker(name: str = "agent_step", source: str | None = None) -> Path:
    """A file in the kernel's cache folder saying the compiled function ``name`` (defined
    in ``source``, default ``KERNEL_SOURCE``) is compiled there, for this numba, this Python
    and this source file (numba's index checks the file's mtime too): a launcher skips
    compiling ``agent_step`` once more before it starts the agents, ``zenform sim`` says
    "compiling the kernel (once)" only when its engine's kernel has no marker."""
    stamp = Path(KERNEL_SOURCE if source is None else source).stat().st_mtime_ns
    return Path(_cache_dir()) / (f"warm-{name}-numba{numba.__version__}"
                                 f"-py{sys.version_info.major}{sys.version_info.minor}-{stamp}")


def inlined(fn: F) -> F:
    """A twin of the jitable ``fn`` (same code) that numba inlines wherever it is called
    (``inline="always"``). The lane kernel needs the closed loop inlined to vectorize it;
    the scalar kernel calls it instead, which is faster there (docs/performance.md, "The
    kernel")."""
    twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_inlined",
                              fn.__defaults__, fn.__closure__)
    twin.__doc__ = fn.__doc__
    return cast(F, register_jitable(inline="always")(twin))


def compiled(fn: F) -> F:
    """``njit(cache=True, nogil=True)`` with the cache in ``_cache_dir()`` (numba's global
    setting is left as it was)."""
    old = numba_config.CACHE_DIR  # type: ignore[attr-defined]  # set by numba at import, not in its stub
    numba_config.CACHE_DIR = _cache_dir()  # type: ignore[attr-defined]
    try:
        return cast(F, njit(cache=True, error_model="numpy", nogil=True)(fn))   # called as fn is
    finally:
        numba_config.CACHE_DIR = old  # type: ignore[attr-defined]
