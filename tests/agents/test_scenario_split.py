"""agents/scenario/ is a façade over its parts: every name imported from it anywhere in the
repository still resolves, to the very object its part defines; the parts stay small."""

import ast
import importlib
from pathlib import Path

import pytest

import zenform.agents.scenario as facade

ROOT = Path(__file__).resolve().parents[2]
PARTS = ("spec", "load", "reader", "graph", "faults", "deploy")
SKIP = {".venv", ".git", "node_modules"}


def _imported_names() -> set[str]:
    """Every X in ``from zenform.agents.scenario import X`` in the repository's Python files."""
    names = set()
    for path in ROOT.rglob("*.py"):
        if SKIP & set(path.relative_to(ROOT).parts):
            continue
        try:
            tree = ast.parse(path.read_text())
        except (SyntaxError, UnicodeDecodeError):
            continue                                   # another helper's half-written file
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "zenform.agents.scenario":
                names |= {a.name for a in node.names}
    return names


def test_every_imported_name_resolves():
    names = _imported_names()
    assert {"Scenario", "load_scenario", "scenario_from_dict", "parse_override", "SCHEMA"} <= names
    missing = sorted(n for n in names if not hasattr(facade, n))
    assert not missing


@pytest.mark.parametrize("name", sorted(facade.__all__))
def test_reexports_are_the_parts_objects(name):
    homes = [getattr(importlib.import_module(f"zenform.agents.scenario.{p}"), name) for p in PARTS
             if hasattr(importlib.import_module(f"zenform.agents.scenario.{p}"), name)]
    assert all(obj is getattr(facade, name) for obj in homes)


def test_fault_schema_lives_with_the_faults():
    from zenform.agents.scenario import faults
    assert facade.SCHEMA["faults"] is faults.FAULT_KEYS
    assert facade.FaultsSpec.__module__ == "zenform.agents.scenario.faults"
    assert facade.Scenario.__module__ == "zenform.agents.scenario.spec"
    assert facade.load_scenario.__module__ == "zenform.agents.scenario.load"


@pytest.mark.parametrize("part", ("scenario/__init__",) + tuple(f"scenario/{p}" for p in PARTS) + ("graphs", "layouts"))
def test_parts_stay_small(part):
    # the style's bounds: a module under ~400 lines, no function over ~80
    path = ROOT / "agents" / f"{part}.py"
    text = path.read_text()
    assert len(text.splitlines()) <= 400
    long = [(n.name, n.end_lineno - n.lineno + 1) for n in ast.walk(ast.parse(text))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > 80]
    assert not long
