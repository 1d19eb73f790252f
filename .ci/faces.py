#!/usr/bin/env python3
"""The rooms' faces: for each room of runtime/ (a subpackage), the names the rest of the
project imports from the room's modules, and the face lines of its ``__init__.py``.

    python .ci/faces.py            # print each room's face lines
    python .ci/faces.py --write    # write them into runtime/<room>/__init__.py
    python .ci/faces.py --check    # also import every room, and fail on a heavy face

Importers: the other rooms, cli/, zenform/, agents/, tests/ and bench/ (a room's own modules
do not count), by ``from zenform.runtime.<room>.<module> import name``, ``from
zenform.runtime.<room> import name`` (a name of the face today) and the relative forms,
module level or inside functions. Private names (``_x``) and submodules are never in a face.

A face is *eager* (``from .module import Name as Name``) when none of its modules imports,
at module level and through zenform's own modules, a heavy package (HEAVY: matplotlib,
rerun, zenoh, numba), so importing any module of the room costs no more than before.
Otherwise it is *lazy*: ``__all__``, the same imports under ``TYPE_CHECKING`` for readers and
type checkers, and a module ``__getattr__`` (PEP 562) that imports a name's module on first
use. ``--write`` keeps each ``__init__.py``'s docstring (the room's paragraph) and replaces
everything after it.
"""

from __future__ import annotations

import argparse
import ast
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: where each import name lives in the source tree (setuptools package-dir)
PACKAGE_DIRS = {"zenform.agents": "agents", "zenform.runtime": "runtime", "zenform.cli": "cli", "zenform": "zenform"}
IMPORTERS = ("runtime", "cli", "zenform", "agents", "tests", "bench")
HEAVY = ("matplotlib", "rerun", "zenoh", "numba")
BEGIN = "# The face: written by .ci/faces.py (python .ci/faces.py --write)."


def module_name(path: Path) -> str | None:
    """The import name of a source file (``runtime/wire/codec.py`` -> ``zenform.runtime.wire.codec``)."""
    rel = path.relative_to(ROOT)
    for name, folder in sorted(PACKAGE_DIRS.items(), key=lambda kv: -len(kv[1])):
        if rel.parts[0] == folder:
            parts = [*name.split("."), *rel.with_suffix("").parts[1:]]
            return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    return None


def source_of(module: str) -> Path | None:
    """The file of a zenform module, or None (not ours, or absent)."""
    for name, folder in sorted(PACKAGE_DIRS.items(), key=lambda kv: -len(kv[0])):
        if module == name or module.startswith(name + "."):
            base = ROOT / folder / Path(*module[len(name):].lstrip(".").split(".")) if module != name else ROOT / folder
            for cand in (base.with_suffix(".py") if module != name else None, base / "__init__.py"):
                if cand is not None and cand.is_file():
                    return cand
            return None
    return None


def rooms() -> list[str]:
    """The rooms: subpackages of runtime/."""
    return sorted(p.parent.name for p in (ROOT / "runtime").glob("*/__init__.py"))


def room_modules(room: str) -> list[str]:
    """The room's modules by short name (``codec``, ``keys``, ...), its face excluded."""
    return sorted(p.stem for p in (ROOT / "runtime" / room).glob("*.py") if p.stem != "__init__")


def absolute(node: ast.ImportFrom, importer: str, is_package: bool) -> str:
    """The absolute module an ``ImportFrom`` names, relative forms resolved."""
    if not node.level:
        return node.module or ""
    base = importer.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def imports_of(path: Path, top_level_only: bool = False):
    """``(module, names)`` of every ``from ... import`` and ``(module, None)`` of every
    ``import ...`` in a file; with ``top_level_only`` only those run at import time (not in
    functions, not under ``if TYPE_CHECKING``)."""
    try:
        tree = ast.parse(path.read_text(), filename=str(path))
    except (SyntaxError, UnicodeDecodeError):
        return
    me = module_name(path) or ""
    is_package = path.name == "__init__.py"
    nodes = _top_level_nodes(tree) if top_level_only else ast.walk(tree)
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            yield absolute(node, me, is_package), [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, None


def _top_level_nodes(tree: ast.Module):
    """The statements a module runs when imported: its body, into ``if``/``try``/``with``
    blocks but not into functions, classes' methods or ``if TYPE_CHECKING``."""
    todo = list(tree.body)
    while todo:
        node = todo.pop(0)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            todo.extend(node.orelse)
            continue
        yield node
        if isinstance(node, (ast.If, ast.Try, ast.With, ast.ClassDef)):
            for field in ("body", "orelse", "finalbody", "handlers"):
                for child in getattr(node, field, []):
                    todo.extend(child.body if isinstance(child, ast.ExceptHandler) else [child])


def defined_names(path: Path) -> set[str]:
    """The names a module defines at top level (functions, classes, assignments)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                names.update(n.id for n in ast.walk(t) if isinstance(n, ast.Name))
    return names


def current_face(room: str) -> dict[str, str]:
    """``{name: module}`` of the room's face as its ``__init__.py`` states it today."""
    face = {}
    init = ROOT / "runtime" / room / "__init__.py"
    for module, names in imports_of(init):
        prefix = f"zenform.runtime.{room}."
        if names and module.startswith(prefix):
            for n in names:
                face[n] = module[len(prefix):].split(".")[0]
    return face


def importers() -> list[Path]:
    """Every source file that may import a room."""
    files = []
    for folder in IMPORTERS:
        files.extend(p for p in sorted((ROOT / folder).rglob("*.py")) if "__pycache__" not in p.parts)
    return files


def attributes_used(path: Path, package: str) -> set[str]:
    """The attributes a file reads off the room's package bound as a name (``from
    zenform.runtime import recording as rec`` then ``rec.log_run``, or ``import
    zenform.runtime.recording`` then ``zenform.runtime.recording.log_run``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    parent, _, last = package.rpartition(".")
    bound = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module == parent and not node.level:
            bound.update(a.asname or a.name for a in node.names if a.name == last)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name == package:
                    bound.add(a.asname or package)
    return {node.attr for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and ast.unparse(node.value) in bound}


def face_getters(room: str) -> set[str]:
    """Functions that return the room's package (``def rerun_face(): from zenform.runtime
    import recording; return recording``): their callers read the face off the result."""
    names = set()
    for path in importers():
        tree = ast.parse(path.read_text(), filename=str(path))
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            bound = {a.asname or a.name for n in ast.walk(fn) if isinstance(n, ast.ImportFrom)
                     and n.module == "zenform.runtime" and not n.level for a in n.names if a.name == room}
            if any(isinstance(n, ast.Return) and isinstance(n.value, ast.Name) and n.value.id in bound
                   for n in ast.walk(fn)):
                names.add(fn.name)
    return names


def getter_attributes(path: Path, getters: set[str]) -> set[str]:
    """The attributes a file reads off what a face getter returned: ``rec = rerun_face()``,
    then ``rec.open_stream`` or ``self.rec.open_stream`` anywhere in the file."""
    if not getters:
        return set()
    tree = ast.parse(path.read_text(), filename=str(path))
    bound = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call):
            func = node.value.func
            called = func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else ""
            if called in getters:
                bound.update(ast.unparse(t) for t in node.targets)
    holders = bound | {f"self.{b}" for b in bound if "." not in b}
    return {node.attr for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and ast.unparse(node.value) in holders}


def wanted_names(room: str) -> tuple[dict[str, str], list[str]]:
    """``({name: module}, problems)``: what the rest of the project imports from the room."""
    prefix = f"zenform.runtime.{room}"
    modules = room_modules(room)
    face = current_face(room)
    defs = {m: defined_names(ROOT / "runtime" / room / f"{m}.py") for m in modules}
    found: dict[str, set[str]] = defaultdict(set)
    getters = face_getters(room)
    for path in importers():
        for n in getter_attributes(path, getters):       # the room's own modules count here too
            if not n.startswith("_") and n not in modules:
                found[n].update([face[n]] if n in face else [m for m in modules if n in defs[m]])
        if path.is_relative_to(ROOT / "runtime" / room):
            continue
        for n in attributes_used(path, prefix):
            if not n.startswith("_") and n not in modules:
                found[n].update([face[n]] if n in face else [m for m in modules if n in defs[m]])
        for module, names in imports_of(path):
            if not names or not (module == prefix or module.startswith(prefix + ".")):
                continue
            rest = module[len(prefix):].lstrip(".")
            for n in names:
                if n.startswith("_") or n == "*" or n in modules:
                    continue
                if rest:
                    found[n].add(rest.split(".")[0])
                elif n in face:
                    found[n].add(face[n])
                else:
                    found[n].update(m for m in modules if n in defs[m])
    result, problems = {}, []
    for name, where in sorted(found.items()):
        if len(where) == 1:
            result[name] = next(iter(where))
        else:
            problems.append(f"{name}: imported from {len(where)} modules ({', '.join(sorted(where)) or 'none'})")
    return result, problems


def heavy_imports(module: str, seen: set[str] | None = None) -> set[str]:
    """The HEAVY packages importing ``module`` brings in, through zenform's modules (module
    level only; a package's ``__init__`` counts for each of its modules)."""
    seen = set() if seen is None else seen
    if module in seen:
        return set()
    seen.add(module)
    found: set[str] = set()
    parts = module.split(".")
    for i in range(1, len(parts)):           # the packages above it run first
        parent = ".".join(parts[:i])
        if source_of(parent) is not None:
            found |= heavy_imports(parent, seen)
    path = source_of(module)
    if path is None:
        top = parts[0]
        return {top} if top in HEAVY else set()
    for target, names in imports_of(path, top_level_only=True):
        if target.split(".")[0] in HEAVY:
            found.add(target.split(".")[0])
        elif target.startswith("zenform"):
            found |= heavy_imports(target, seen)
            for n in names or []:           # ``from package import submodule``
                sub = f"{target}.{n}"
                if source_of(sub) is not None and source_of(sub) != source_of(target):
                    found |= heavy_imports(sub, seen)
    return found


def room_heavy(room: str, face: dict[str, str]) -> dict[str, set[str]]:
    """``{module: heavy packages}`` for the face's modules (the room's own face left out)."""
    return {m: heavy_imports(f"zenform.runtime.{room}.{m}", {f"zenform.runtime.{room}"})
            for m in sorted(set(face.values()))}


def type_order(name: str) -> tuple[int, str]:
    """isort's order by type: CONSTANTS, then Classes, then functions and variables."""
    kind = 0 if name.isupper() and len(name) > 1 else 1 if name[:1].isupper() else 2
    return kind, name


def face_lines(face: dict[str, str], lazy: bool) -> list[str]:
    """The face's source lines after the docstring."""
    imports = [f"from .{m} import {n} as {n}"
               for m, n in sorted(((m, n) for n, m in face.items()), key=lambda mn: (mn[0], type_order(mn[1])))]
    if not face:
        return [BEGIN, "# (nothing outside the room imports from it)"]
    if not lazy:
        return [BEGIN, "", *imports]
    names = sorted(face, key=type_order)
    table = "\n".join(f'    "{n}": "{face[n]}",' for n in sorted(face))
    return [
        BEGIN,
        "# Lazy (PEP 562): a name's module is imported on first use, so importing one module of",
        "# the room never imports another's heavy packages.",
        "from typing import TYPE_CHECKING",
        "",
        "from zenform.runtime.faces import lazy_face",
        "",
        "if TYPE_CHECKING:",
        *("    " + line for line in imports),
        "",
        "_MODULE_OF = {",
        table,
        "}",
        "__all__ = [" + ", ".join(f'"{n}"' for n in names) + "]",
        "__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)",
    ]


def wrap_all(line: str, width: int = 120) -> list[str]:
    """``__all__ = [...]`` wrapped at ``width``."""
    if len(line) <= width:
        return [line]
    items = line[len("__all__ = ["):-1].split(", ")
    out, cur = ["__all__ = ["], "    "
    for item in items:
        if len(cur) + len(item) + 2 > width:
            out.append(cur.rstrip())
            cur = "    "
        cur += item + ", "
    out.append(cur.rstrip())
    out.append("]")
    return out


def docstring_source(init: Path) -> str:
    """The ``__init__.py``'s docstring statement as written (or a placeholder)."""
    text = init.read_text() if init.exists() else ""
    tree = ast.parse(text)
    first = tree.body[0] if tree.body else None
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
        lines = text.splitlines()
        return "\n".join(lines[first.lineno - 1: first.end_lineno])
    return f'"""The {init.parent.name} room."""'


def render(room: str) -> tuple[str, list[str], bool]:
    """``(source of __init__.py, problems, lazy)``."""
    face, problems = wanted_names(room)
    clashes = [n for n in face if n in room_modules(room)]
    for n in clashes:
        problems.append(f"{n}: also a module of the room, left out")
        del face[n]
    heavy = room_heavy(room, face)
    lazy = any(heavy.values())
    lines = []
    for line in face_lines(face, lazy):
        lines.extend(wrap_all(line) if line.startswith("__all__") else [line])
    init = ROOT / "runtime" / room / "__init__.py"
    source = docstring_source(init) + "\n\n" + "\n".join(lines) + "\n"
    why = sorted({f"{m}: {', '.join(sorted(h))}" for m, h in heavy.items() if h})
    return source, problems + ([f"lazy because {'; '.join(why)}"] if why else []), lazy


def check_imports(names: list[str]) -> int:
    """In a fresh interpreter per room: import the room (and say which HEAVY packages that
    brought in: none, for any face), then every name of its face; 1 if one fails."""
    bad = 0
    for room in names:
        code = (f"import sys, zenform.runtime.{room} as r\n"
                f"print(' '.join(sorted(h for h in {HEAVY!r} if h in sys.modules)) or 'none')\n"
                "names = sorted({*getattr(r, '__all__', []), *(n for n in vars(r) if not n.startswith('_'))})\n"
                "missing = [n for n in names if not hasattr(r, n)]\n"
                "print(', '.join(missing) or 'none')")
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
        out = res.stdout.strip().splitlines()
        if res.returncode != 0 or len(out) != 2:
            print(f"import zenform.runtime.{room}: FAILED")
            print(res.stderr.strip().splitlines()[-1] if res.stderr.strip() else "", file=sys.stderr)
            bad = 1
            continue
        print(f"import zenform.runtime.{room}: ok; heavy packages it imports: {out[0]}; "
              f"face names that do not resolve: {out[1]}")
        bad |= out[0] != "none" or out[1] != "none"
    return int(bad)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="write the faces into runtime/<room>/__init__.py")
    parser.add_argument("--check", action="store_true", help="import every room afterwards")
    parser.add_argument("rooms", nargs="*", help="only these rooms (default: all)")
    args = parser.parse_args(argv)
    names = args.rooms or rooms()
    for room in names:
        source, problems, lazy = render(room)
        init = ROOT / "runtime" / room / "__init__.py"
        print(f"== runtime/{room}/__init__.py ({'lazy' if lazy else 'eager'})")
        for p in problems:
            print(f"   note: {p}")
        if args.write:
            if init.read_text() != source:
                init.write_text(source)
                print("   written")
            else:
                print("   unchanged")
        else:
            print(source.split(BEGIN, 1)[1].strip("\n") if BEGIN in source else source)
    return check_imports(names) if args.check else 0


if __name__ == "__main__":
    sys.exit(main())
