"""Tests of the scripts under bench/: not a package, so each is loaded from its file."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench"


def load_bench(relpath: str, name: str):
    """``bench/<relpath>`` as the module ``name``, registered in ``sys.modules`` (spawned
    children find its functions by that name), with bench/ on ``sys.path`` while it loads
    (its imports of the other bench scripts)."""
    spec = importlib.util.spec_from_file_location(name, BENCH / relpath)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    sys.path.insert(0, str(BENCH))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCH))
    return module
