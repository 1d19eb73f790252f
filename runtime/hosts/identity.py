"""What a host daemon is: its zenform version and a hash of the agent code it has installed.

A daemon runs only the code it was installed with: the scenario travels, the code does not.
So the launcher and the daemon compare ``version`` and ``code_hash`` (SHA-256 over the
sorted ``agents/**/*.py`` sources of the installed ``zenform.agents`` package: each file's
relative path, a NUL, its bytes, a NUL) and refuse to work together when they differ.
"""

from __future__ import annotations

import hashlib
import importlib.util
from dataclasses import dataclass
from pathlib import Path

from zenform._version import __version__


@dataclass(frozen=True)
class Identity:
    version: str
    code_hash: str


def code_hash(root: str | None = None) -> str:
    """SHA-256 (hex) of the agent sources under ``root`` (default: the installed package).
    Computed afresh each time (a few ms): an editable install's agents import the files as
    they are now, so that is what a daemon must report."""
    if root is None:                  # found, not imported: the daemon need not import the laws
        spec = importlib.util.find_spec("zenform.agents")
        if spec is None or spec.origin is None:
            raise RuntimeError("zenform.agents is not installed beside zenform.runtime")
        root = str(Path(spec.origin).parent)
    base = Path(root)
    h = hashlib.sha256()
    for path in sorted(base.rglob("*.py"), key=lambda p: p.relative_to(base).as_posix()):
        h.update(path.relative_to(base).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def identity() -> Identity:
    return Identity(__version__, code_hash())


def mismatch(mine: Identity, theirs: Identity, *, me: str, them: str) -> str | None:
    """Why ``mine`` and ``theirs`` cannot run together (one sentence), or None."""
    if mine.version != theirs.version:
        return (f"zenform version {theirs.version} on {them} is not {mine.version} on {me}: "
                f"install the same zenform on both")
    if mine.code_hash != theirs.code_hash:
        return (f"the agent code on {them} (agents/ sha256 {theirs.code_hash[:12]}) is not the one on {me} "
                f"({mine.code_hash[:12]}): install the same zenform on both (a daemon runs only the code "
                f"it was installed with)")
    return None
