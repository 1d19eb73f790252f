"""A third-party law registered by name: a tiny package made here, pip-installed into the
running venv, registers ``zenform.agents`` entry points; a scenario with ``class = "<name>"``
runs it through ``zenform sim``, and a broken entry point is refused with exit 2."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

DIST = "zenform-test-plugin"
PYPROJECT = f'''
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "{DIST}"
version = "0.0.1"

[project.entry-points."zenform.agents"]
zf_test_halfway = "zenform_test_plugin:Halfway"
zf_test_broken = "zenform_test_plugin:NoSuchLaw"

[tool.setuptools]
py-modules = ["zenform_test_plugin"]
'''
MODULE = '''
import numpy as np

class Halfway:
    """x_i <- x_i + rate (mean of the neighbours' broadcasts - x_i); broadcasts every tick."""
    needs_leader = False
    def __init__(self, scenario, index):
        self.rate = float(scenario.agent_params.get("rate", 0.5))
        self.x = np.array([1.0 - 2 * index, 0.0])     # two agents: +1 and -1, mean 0
        self.rec = np.full((scenario.n_ticks + 1, 2), np.nan)
        self.rec[0] = self.x
    def initial_broadcast(self): return self.x.copy()
    def broadcast(self): return self.x.copy()
    def step(self, k, held):
        self.x = self.x + self.rate * (held.mean(axis=0) - self.x)
        self.rec[k + 1] = self.x
        return True
    def history(self): return {"x": self.rec.copy(), "error": self.rec.copy()}   # from the mean, 0
'''
SCENARIO = '''
name = "entry-point"
seed = 0
[time]
duration = 0.1
tick = 0.01
[graph]
adjacency = [[0, 1], [1, 0]]
[agent]
class = "{cls}"
[agent.params]
rate = 0.25
'''


def pip(*args):
    return subprocess.run([sys.executable, "-m", "pip", "--disable-pip-version-check", *args],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    src = tmp_path_factory.mktemp("plugin")
    (src / "pyproject.toml").write_text(textwrap.dedent(PYPROJECT))
    (src / "zenform_test_plugin.py").write_text(textwrap.dedent(MODULE))
    done = pip("install", "--no-deps", "--no-index", "--find-links", "/opt/wheels", str(src))
    if done.returncode != 0:      # no local setuptools wheel: use the configured index
        done = pip("install", "--no-deps", str(src))
    assert done.returncode == 0, done.stdout + done.stderr
    try:
        yield src
    finally:
        pip("uninstall", "-y", DIST)


def zenform(*args, cwd):
    return subprocess.run([sys.executable, "-m", "zenform", *map(str, args)], capture_output=True,
                          text=True, timeout=300, cwd=cwd)


def test_an_installed_plugin_runs_by_its_entry_point_name(installed, tmp_path):
    (tmp_path / "s.toml").write_text(SCENARIO.format(cls="zf_test_halfway"))
    res = zenform("sim", "s.toml", "--out", "run", "--no-figures", cwd=tmp_path)   # not on sys.path: installed
    assert res.returncode == 0, res.stdout + res.stderr
    with np.load(tmp_path / "run" / "timeseries.npz") as data:
        x, error = data["x"], data["error"]
    # two agents, each a quarter of the way to the other per tick: the gap shrinks by 1/2 a tick
    gap = x[:, 1] - x[:, 0]
    assert np.allclose(gap[1:], 0.5 * gap[:-1], rtol=0, atol=1e-15) and x.shape == (11, 2, 2)
    assert np.array_equal(error, x)
    import json
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    # |x_i| = 0.5^k: below the 0.01 tolerance from tick 7 (0.0078) on
    assert metrics["triggers_total"] == 20 and metrics["convergence_time"] == pytest.approx(0.07)


def test_a_broken_entry_point_is_refused_with_exit_2(installed, tmp_path):
    (tmp_path / "s.toml").write_text(SCENARIO.format(cls="zf_test_broken"))
    res = zenform("sim", "s.toml", "--out", "run", "--no-figures", cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "zf_test_broken" in res.stderr and "zenform_test_plugin:NoSuchLaw" in res.stderr
    assert "not importable" in res.stderr
