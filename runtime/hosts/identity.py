"""What a host daemon is: its zenform version and the hash of the zenform code it runs.

A daemon runs only the code installed where it runs: the scenario travels, the code does
not. So the launcher and the daemon compare ``version`` and ``code_hash`` (zenform's own
source, ``results/code_hash.py`` ``zenform_hash``) when the launcher probes, and the law's
hash when it assigns a run (``daemon.py``); either refuses to work with the other when they
differ.
"""

from __future__ import annotations

from dataclasses import dataclass

from zenform._version import __version__
from zenform.runtime.results.code_hash import short, zenform_hash


@dataclass(frozen=True)
class Identity:
    version: str
    code_hash: str


def code_hash() -> str:
    """SHA-256 (hex) of zenform's installed source, computed afresh each time: an editable
    install's agents import the files as they are now, so that is what a daemon must report."""
    return zenform_hash()


def identity() -> Identity:
    return Identity(__version__, code_hash())


def mismatch(mine: Identity, theirs: Identity, *, me: str, them: str) -> str | None:
    """Why ``mine`` and ``theirs`` cannot run together (one sentence), or None."""
    if mine.version != theirs.version:
        return (f"zenform version {theirs.version} on {them} is not {mine.version} on {me}: "
                f"install the same zenform on both")
    if mine.code_hash != theirs.code_hash:
        return (f"zenform's code on {them} (sha256 {short(theirs.code_hash)}) is not the one on {me} "
                f"({short(mine.code_hash)}): install the same zenform on both (a daemon runs only the code "
                f"installed where it runs)")
    return None
