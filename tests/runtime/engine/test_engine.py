"""The paper's claims, checked on the in-process reference engine."""

import numpy as np
import pytest

from zenform.agents.bounds import theorem1_bound
from zenform.agents.errors import DivergenceError
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.studies.jobs import simulate_in_memory


@pytest.fixture(scope="module")
def paper_runs():
    """Both laws on the paper scenario for 3 s (the comparator settles in about 2.2 s)."""
    from tests.conftest import PAPER

    out = {}
    for law in ("fixed_time", "finite_time"):
        sc = load_scenario(PAPER, ["time.duration=3.0", f"controller.law={law}"])
        out[law] = (sc, *simulate_in_memory(sc))
    return out


def test_both_laws_converge_fixed_time_faster(paper_runs):
    t_fixed = paper_runs["fixed_time"][2]["convergence_time"]
    t_finite = paper_runs["finite_time"][2]["convergence_time"]
    assert t_fixed is not None and t_finite is not None
    # the paper: 0.639 s against 1.262 s, a ratio of 1.97; we ask for a clear margin only
    assert t_fixed < 0.75 * t_finite
    assert t_fixed < theorem1_bound(paper_runs["fixed_time"][0])


def test_error_stays_in_band_after_convergence(paper_runs):
    for sc, result, metrics in paper_runs.values():
        assert metrics["max_abs_error_post"] < metrics["tol"]
        # ultimate bound of Theorem 1 on ||e1_i||: n sum_j a_ij eps1 (0.03 to 0.06 here)
        idx = int(round(metrics["convergence_time"] / sc.time.tick))
        assert np.linalg.norm(result.error[idx:], axis=2).max() < 3 * sc.trigger.eps_x


def test_no_zeno_and_fewer_messages_than_periodic(paper_runs):
    for sc, result, metrics in paper_runs.values():
        assert metrics["min_trigger_interval"] >= sc.time.tick - 1e-12    # at most one per tick
        # event triggering sends fewer messages than broadcasting every tick, clearly so
        # once settled (measured: 0.75 of periodic over these 3 s, 0.45 per tick after
        # settling). The paper's count (about 1% of periodic) does not reproduce: README,
        # "Table 4" explains the broadcast cascade behind it.
        assert metrics["triggers_total"] < 0.85 * metrics["periodic_broadcasts"]
        settled = int(round(metrics["convergence_time"] / sc.time.tick))
        late = sum(int(np.sum(k >= settled)) for k in result.trigger_ticks)
        assert late / (sc.n_followers * (sc.n_ticks - settled)) < 0.6
        assert metrics["triggers_total"] == sum(len(k) for k in result.trigger_ticks)


def test_tanh_mode_is_smoother(paper_path):
    """Remark 5: tanh(z/delta) for sgn suppresses chattering of the control input.

    Resolved at the substep (tick = one 10 us substep), in formation, no noise and no
    broadcasts (huge thresholds), so what moves u is the sgn terms' chatter alone.
    """
    rough = {}
    for sign in ("sgn", "tanh"):
        sc = load_scenario(paper_path, [
            "time.duration=0.05", "time.tick=1e-5", "time.substeps=1", f"controller.sign={sign}",
            "followers.disturbance_std=[0,0,0]", "trigger.eps_x=1000.0", "trigger.eps_v=1000.0",
            "followers.positions=[[0.5,0,0],[0,0.5,0],[-0.5,0,0],[0,-0.5,0]]"])
        u = run_reference(sc).u[2000:]
        rough[sign] = np.abs(np.diff(u, axis=0)).mean()
    assert rough["tanh"] < 0.5 * rough["sgn"]      # measured 0.19 against 0.55 per substep


def test_fixed_time_convergence_independent_of_initial_distance(paper_path):
    """Theorem 1: the settling time of the fixed-time law does not grow with the initial
    distance; the finite-time comparator's does. Adaptive substeps keep the far start
    stable (100 fixed substeps diverge at 3 times the paper's distance)."""
    conv = {}
    for law in ("fixed_time", "finite_time"):
        for scale in (1, 10):
            sc = load_scenario(paper_path, ["time.duration=4.0", "time.adaptive=true",
                                            f"followers.position_scale={scale}", f"controller.law={law}"])
            conv[law, scale] = simulate_in_memory(sc)[1]["convergence_time"]
    assert conv["fixed_time", 1] is not None and conv["fixed_time", 10] is not None
    assert conv["fixed_time", 10] < 1.25 * conv["fixed_time", 1]   # measured 1.07 -> 1.22 s
    assert conv["finite_time", 10] is None or conv["finite_time", 10] > 2 * conv["fixed_time", 10]


def test_divergence_is_detected_and_named(paper_path):
    sc = load_scenario(paper_path, ["time.duration=0.2", "followers.position_scale=3"])
    with pytest.raises(DivergenceError, match=r"tick \d+"):
        run_reference(sc)


def test_same_seed_same_run_other_seed_other_noise(paper_path):
    a = run_reference(load_scenario(paper_path, ["time.duration=0.05"]))
    b = run_reference(load_scenario(paper_path, ["time.duration=0.05"]))
    c = run_reference(load_scenario(paper_path, ["time.duration=0.05", "seed=1"]))
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.w, c.w)


@pytest.mark.parametrize("sets", [["time.duration=0.03"],
                                  ["time.duration=0.01", "time.integrator=rk4"],
                                  ["time.duration=0.02", "controller.sign=tanh", "controller.law=finite_time"]])
def test_compiled_kernel_equals_numpy_reference(paper_path, sets):
    sc = load_scenario(paper_path, sets)
    fast = run_reference(sc, compiled=True)
    slow = run_reference(sc, compiled=False)
    for name in ("x", "v", "u", "w_hat", "w"):
        # same operations in the same order; libm's cbrt/pow may differ in the last bit
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=1e-10, atol=1e-12)
    assert [list(k) for k in fast.trigger_ticks] == [list(k) for k in slow.trigger_ticks]
