"""The engine's results do not move: short runs against arrays stored in
tests/data/kernel_reference.npz (made with the kernel before its speed-up), the compiled
trigger check against agents/trigger.py, the compiled engine against the numpy reference,
and the engine benchmark's smoke mode."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zenform.agents import kernel
from zenform.agents.scenario import load_scenario
from zenform.agents.trigger import should_trigger
from zenform.runtime.engine.reference import run_reference

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "paper.toml"
CASES = {
    "euler": ["time.duration=0.3"],
    "rk4": ["time.duration=0.1", "time.integrator=rk4"],
    "tanh": ["time.duration=0.2", "controller.sign=tanh", "controller.law=finite_time"],
    "adaptive": ["time.duration=0.2", "time.adaptive=true", "followers.position_scale=10"],
}


@pytest.fixture(scope="module")
def reference():
    return np.load(ROOT / "tests" / "data" / "kernel_reference.npz")


@pytest.mark.parametrize("case", sorted(CASES))
def test_matches_stored_reference(case, reference):
    arrays = run_reference(load_scenario(PAPER, CASES[case])).arrays()
    for name, got in arrays.items():
        want = reference[f"{case}_{name}"]
        assert got.shape == want.shape, name
        if name.startswith("trigger"):
            np.testing.assert_array_equal(got, want, err_msg=name)
        else:
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=0, err_msg=name)


def test_agent_step_matches_group_engine(reference):
    """FollowerAgent.step (the distributed runtime's path) gives the same run."""
    from zenform.agents.agent import FollowerAgent
    sc = load_scenario(PAPER, ["time.duration=0.05"])
    agents = [FollowerAgent(sc, i) for i in range(sc.n_followers)]
    held = np.array([a.initial_broadcast() for a in agents])
    for k in range(sc.n_ticks):
        fired = [i for i, a in enumerate(agents) if a.step(k, held[list(a.neighbours)])]
        for i in fired:
            held[i] = agents[i].broadcast()
    n = sc.n_ticks + 1
    for i, a in enumerate(agents):
        for name, arr in a.history().items():
            np.testing.assert_array_equal(arr, reference[f"euler_{name}"][:n, i], err_msg=name)
        want = reference["euler_trigger_tick"][reference["euler_trigger_agent"] == i]
        assert a.trigger_ticks == [t for t in want if t < sc.n_ticks]


def test_compiled_trigger_matches_definition():
    from numba import njit
    check = njit(lambda state, last, eps_x, eps_v: kernel._should_trigger(state, last, eps_x, eps_v))
    rng = np.random.default_rng(3)
    state = np.zeros((4, 3))
    for _ in range(20000):
        scale = 10.0 ** rng.uniform(-4, 0)
        state[kernel.X], state[kernel.V] = rng.standard_normal(3), rng.standard_normal(3)
        last = np.concatenate([state[kernel.X], state[kernel.V]]) + rng.standard_normal(6) * scale
        eps_x = np.linalg.norm(state[kernel.X] - last[:3]) * rng.choice([1.0, 1.0 + 1e-16, 1 - 1e-16])
        eps_v = 0.01
        want = should_trigger(state[kernel.X], state[kernel.V], last[:3], last[3:], eps_x, eps_v)
        assert check(state, last, eps_x, eps_v) == want


def test_compiled_matches_numpy_reference():
    sc = ["time.duration=0.01"]
    fast = run_reference(load_scenario(PAPER, sc)).arrays()
    slow = run_reference(load_scenario(PAPER, sc), compiled=False).arrays()
    for name in fast:
        np.testing.assert_allclose(fast[name], slow[name], rtol=1e-9, atol=1e-12, err_msg=name)


def test_bench_engine_smoke(tmp_path):
    out = tmp_path / "engine.json"
    subprocess.run([sys.executable, str(ROOT / "bench" / "bench_engine.py"), "--smoke",
                    "--out", str(out)], check=True, capture_output=True, timeout=300)
    assert out.exists()
