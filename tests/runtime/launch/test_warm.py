"""The launcher compiles the paper's kernel once, then trusts the marker the compile left."""

from __future__ import annotations

from tests.conftest import PAPER
from zenform.agents import jit, kernel
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.factory import warm_kernel_cache


def test_warm_up_runs_once_and_leaves_a_marker(tmp_path, monkeypatch):
    marker = tmp_path / "warm-agent_step"
    monkeypatch.setattr(jit, "warm_marker", lambda: marker)
    scenario = load_scenario(PAPER, ["time.duration=0.01"])
    stepped = []
    monkeypatch.setattr("zenform.runtime.engine.factory.warm_up", lambda *a: stepped.append(a[2]))
    said: list[str] = []
    warm_kernel_cache(None, scenario, status=said.append)
    assert said == ["compiling the kernel (once)"] and stepped == [0] and marker.exists()
    warm_kernel_cache(None, scenario, status=said.append)
    assert said == ["compiling the kernel (once)"] and stepped == [0]   # skipped: the marker is there


def test_the_marker_changes_with_the_kernel_file_stamp(tmp_path, monkeypatch):
    """numba's own index checks kernel.py's mtime: a touched file is not warm any more."""
    import os
    import shutil

    copy = tmp_path / "kernel.py"
    shutil.copy(kernel.__file__, copy)
    os.utime(copy, ns=(1_000_000_000, 1_000_000_000))
    first = jit.warm_marker("agent_step", str(copy)).name
    os.utime(copy, ns=(2_000_000_000, 2_000_000_000))
    assert jit.warm_marker("agent_step", str(copy)).name != first
    assert "numba" in first and "-py3" in first


def test_sim_says_compiling_until_its_kernel_is_marked(tmp_path, monkeypatch):
    """The reference engine tells ``status`` it compiles while its kernel has no marker, and
    leaves one after the run."""
    from zenform.runtime.engine.reference import run_reference

    asked = []

    def marker(name, source):
        asked.append(name)
        return tmp_path / f"warm-{name}"

    monkeypatch.setattr(jit, "warm_marker", marker)
    scenario = load_scenario(PAPER, ["time.duration=0.01"])
    said: list[str] = []
    run_reference(scenario, status=said.append)
    assert said == ["compiling the kernel (once)"] and (tmp_path / "warm-lane_ticks").exists()
    run_reference(scenario, status=said.append)
    assert said == ["compiling the kernel (once)"]            # marked: said once
    run_reference(load_scenario(PAPER, ["time.duration=0.01", "controller.sign=tanh"]), status=said.append)
    assert asked[-1] == "group_ticks" and said[-1] == "compiling the kernel (once)"   # another kernel


def test_the_lane_kernel_marker_is_left_in_the_cache():
    from zenform.agents import lanes
    from zenform.runtime.engine.reference import run_reference

    run_reference(load_scenario(PAPER, ["time.duration=0.01"]))
    assert jit.warm_marker("lane_ticks", lanes.__file__).exists()
