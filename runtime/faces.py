"""The lazy faces of the rooms (PEP 562): a room's ``__init__.py`` names its public face, and
a name's module is imported on the name's first use, so importing one module of a room never
imports the heavy packages of another (docs/architecture.md, "The rooms")."""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from importlib import import_module


def lazy_face(package: str, module_of: Mapping[str, str],
              names: Sequence[str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of the room ``package``: ``module_of`` maps
    each public name to the module of the room that defines it; a name once imported is kept
    in the room's namespace."""
    namespace = sys.modules[package].__dict__

    def __getattr__(name: str) -> object:
        if name not in module_of:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(import_module(f"{package}.{module_of[name]}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted([*namespace, *names])

    return __getattr__, __dir__
