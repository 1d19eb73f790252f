"""The rooms' import layering (pyproject.toml [tool.importlinter]): agents/ imports neither
runtime/ nor cli/; runtime/ never imports cli/; the rooms of runtime/ import only the rooms
below them (docs/architecture.md). Lazy imports inside functions count too.

The installed package maps ``zenform.agents`` to ``agents/`` (setuptools package-dir), which
import-linter's scanner cannot follow, so the check runs on a copy laid out as installed."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROOMS = ("agents", "runtime", "cli")


def _installed_layout(dest: Path, extra: dict[str, str] | None = None) -> Path:
    """``dest/zenform/{agents,runtime,cli}`` copied from the checkout; ``extra`` adds files
    (path relative to ``dest/zenform`` -> text). Returns the config file to use."""
    pkg = dest / "zenform"
    shutil.copytree(ROOT / "zenform", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    for room in ROOMS:
        shutil.copytree(ROOT / room, pkg / room, ignore=shutil.ignore_patterns("__pycache__"))
    for rel, text in (extra or {}).items():
        (pkg / rel).write_text(text)
    text = (ROOT / "pyproject.toml").read_text()
    cfg = dest / "layers.toml"
    cfg.write_text(text[text.index("[tool.importlinter]"):])
    return cfg


def _lint(tmp_path: Path, extra: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.fail("lint-imports (import-linter, in the test extra) is not installed")
    cfg = _installed_layout(tmp_path, extra)
    env = {"PYTHONPATH": str(tmp_path), "PATH": str(Path(sys.executable).parent)}
    return subprocess.run([exe, str(cfg), "--no-cache"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120, env=env)


def test_rooms_keep_their_layering(tmp_path):
    proc = _lint(tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "3 kept, 0 broken" in proc.stdout, proc.stdout


def test_the_check_catches_a_broken_layer(tmp_path):
    """One forbidden import added to a copy makes the same contracts fail, so the check
    above can fail."""
    proc = _lint(tmp_path, {"agents/_bad.py": "def f():\n    from zenform.cli import main\n"})
    assert proc.returncode != 0
    assert "zenform.agents._bad -> zenform.cli" in proc.stdout, proc.stdout


def test_the_check_catches_a_room_importing_upwards(tmp_path):
    """A lower room of runtime/ (wire) importing a higher one (the launcher), even lazily,
    breaks the layers contract."""
    bad = "def f():\n    from zenform.runtime.launch.launcher import run_distributed\n"
    proc = _lint(tmp_path, {"runtime/wire/_bad.py": bad})
    assert proc.returncode != 0
    assert "zenform.runtime.wire._bad -> zenform.runtime.launch.launcher" in proc.stdout, proc.stdout
