"""What code a run executes, as hashes: zenform's own source and the law the scenario names.

``code_hashes(scenario)`` is what a run records (``manifest.json`` ``code``) and what the
launcher, every host daemon and every agent process compare before tick 0; ``mismatch``
says in one line why two of them cannot run together. What is hashed, each as SHA-256
over ``label/relative/path``, a NUL, the file's bytes, a NUL, files in sorted order:

- ``zenform``: every ``*.py`` of the installed packages ``zenform``, ``zenform.agents``,
  ``zenform.runtime`` and ``zenform.cli``, each file under the innermost of them that holds
  it (so an editable install and a wheel of the same source hash alike).
- ``law``: the package the ``[agent] class``'s module comes from: every ``*.py`` under the
  folder(s) of its top-level package (a namespace package's folders too), or, for a
  top-level module of its own, that one file. A law inside zenform is zenform's hash.

Files are found, never imported (``importlib.util.find_spec`` of the top-level name), and
hashed afresh at each call: an editable install runs the files as they are now. Only Python
sources count: compiled extensions and data files are not hashed. docs/multi-host.md,
"Which code runs".
"""

from __future__ import annotations

import hashlib
import importlib.util
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path

from zenform.agents.contract import ENTRY_POINT_GROUP, PAPER_LAW

#: the import names of zenform's own packages
ZENFORM_PACKAGES = ("zenform", "zenform.agents", "zenform.cli", "zenform.runtime")
#: how many hex digits ``mismatch`` and ``zenform show`` print of a hash
SHORT = 12


@dataclass(frozen=True)
class CodeHashes:
    """The code of one run: zenform's hash, and the law's module, what of it was hashed
    (``law_source``: ``zenform``, ``package NAME (FOLDER)``, ``file PATH`` or ``not found``)
    and its hash (None when the module is not found here)."""

    zenform: str
    law_module: str
    law_source: str
    law: str | None

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict | None) -> CodeHashes | None:
        """The hashes a manifest or a message recorded; None for none (an older run)."""
        if not isinstance(d, dict) or not isinstance(d.get("zenform"), str):
            return None
        return cls(str(d["zenform"]), str(d.get("law_module", "?")), str(d.get("law_source", "?")),
                   d.get("law") if isinstance(d.get("law"), str) else None)


def _digest(files: Iterable[tuple[str, Path]]) -> str:
    h = hashlib.sha256()
    for label, path in sorted(files, key=lambda f: f[0]):
        h.update(label.encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def _folders(name: str) -> list[Path]:
    """The folders of package ``name`` (found, not imported beyond its parents), or []."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        return []
    return [Path(p).resolve() for p in spec.submodule_search_locations]


def zenform_hash() -> str:
    """SHA-256 (hex) of zenform's installed source (see the module docstring)."""
    roots = sorted(((name, folder) for name in ZENFORM_PACKAGES for folder in _folders(name)),
                   key=lambda r: len(r[1].parts), reverse=True)
    files: dict[Path, str] = {}
    for name, folder in roots:                  # the innermost package first claims its files
        for path in folder.rglob("*.py"):
            files.setdefault(path, f"{name}/{path.relative_to(folder).as_posix()}")
    return _digest((label, path) for path, label in files.items())


def law_module(spec: str) -> str:
    """The module an ``[agent] class`` names: ``module:attr``'s module, or an entry point's
    (read from the package metadata, not loaded); the name itself when it is neither."""
    if ":" not in spec:
        found = [ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name == spec]
        if not found:
            return spec
        spec = found[0].value
    return spec.partition(":")[0].strip()


def law_hash(module: str, zenform: str | None = None) -> tuple[str, str | None]:
    """``(what was hashed, its SHA-256 or None)`` for the law module ``module`` (a module of
    zenform: ``zenform``, default ``zenform_hash()``)."""
    top = module.split(".")[0]
    if top == "zenform":
        return "zenform", zenform or zenform_hash()
    importlib.invalidate_caches()               # a law folder made since the last look
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        spec = None
    if spec is None:
        return "not found", None
    if spec.submodule_search_locations:
        folders = [Path(p).resolve() for p in spec.submodule_search_locations]
        files = [(f"{top}/{p.relative_to(f).as_posix()}", p) for f in folders for p in f.rglob("*.py")]
        return f"package {top} ({', '.join(map(str, folders))})", _digest(files)
    if spec.origin is None or not Path(spec.origin).is_file():
        return f"built-in module {top}", None
    path = Path(spec.origin).resolve()
    return f"file {path}", _digest([(path.name, path)])


def code_hashes_for(spec: str) -> CodeHashes:
    """The hashes of a run of the law ``spec`` (``[agent] class``, or ``PAPER_LAW``)."""
    module, own = law_module(spec), zenform_hash()
    source, digest = law_hash(module, own)
    return CodeHashes(own, module, source, digest)


def code_hashes(scenario) -> CodeHashes:
    """The hashes of a run of ``scenario``: zenform's and its law's."""
    agent = getattr(scenario, "agent", None)
    return code_hashes_for(agent.cls if agent is not None else PAPER_LAW)


def short(digest: str | None) -> str:
    return "none (not found)" if digest is None else digest[:SHORT]


def mismatch(mine: CodeHashes, theirs: CodeHashes, *, me: str, them: str) -> str | None:
    """Why ``theirs`` (on ``them``, e.g. ``host h2``) cannot run with ``mine`` (on ``me``):
    one line naming the module and both hashes; None when they agree."""
    if mine.zenform != theirs.zenform:
        return (f"zenform's code on {them} (sha256 {short(theirs.zenform)}) is not the one on {me} "
                f"({short(mine.zenform)}): install the same zenform on both")
    if mine.law_module != theirs.law_module:
        return f"the law on {them} is module {theirs.law_module}, on {me} {mine.law_module}"
    if mine.law != theirs.law:
        return (f"the law's code differs: module {mine.law_module} on {them} is sha256 {short(theirs.law)} "
                f"({theirs.law_source}), on {me} {short(mine.law)} ({mine.law_source}): "
                f"put the same law on every host")
    return None


def token(hashes: CodeHashes) -> str:
    """The hashes as one short word, ``ZENFORM12.LAW12`` (``zenform agent --code-hash``)."""
    return f"{short(hashes.zenform)}.{short(hashes.law) if hashes.law else 'none'}"


def token_mismatch(expected: str, mine: CodeHashes, *, me: str, them: str) -> str | None:
    """Why the code ``mine`` (on ``me``) is not the one ``expected`` (a ``token`` made on
    ``them``): one line naming the module and both hashes, or None."""
    zen, _, law = expected.strip().partition(".")
    if zen != short(mine.zenform):
        return (f"zenform's code on {me} (sha256 {short(mine.zenform)}) is not the one on {them} ({zen}): "
                f"install the same zenform on both")
    if law != (short(mine.law) if mine.law else "none"):
        return (f"the law's code differs: module {mine.law_module} on {me} is sha256 {short(mine.law)} "
                f"({mine.law_source}), on {them} {law}: put the same law on every host")
    return None
