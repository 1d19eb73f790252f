"""The example law ``zenform.agents.laws.double_integrator:EventDoubleIntegrator``
(event-triggered consensus of double integrators with model-based estimates): it converges,
its exact tick integration matches the closed form, and the distributed runtime runs it bit
for bit as the reference engine does, also under loss and delay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from zenform.agents.contract import check_agent, load_agent_class
from zenform.agents.laws.double_integrator import EventDoubleIntegrator
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.results.metrics import compute_metrics

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "double_integrator.toml"
FAULTS = ["faults.loss=0.3", "faults.tau_max=0.03"]


def test_the_scenario_names_the_law_by_its_entry_point():
    sc = load_scenario(SCENARIO)
    assert sc.agent.cls == "double_integrator"
    assert load_agent_class(sc.agent.cls) is EventDoubleIntegrator
    check_agent(EventDoubleIntegrator, sc)
    assert EventDoubleIntegrator(sc, 0).initial_broadcast().shape == (2 * 2 + 1,)   # x, v, send time


def test_converges_to_the_average_motion():
    sc = load_scenario(SCENARIO)
    p = sc.agent_params
    r = run_reference(sc)
    lap = np.diag(sc.adjacency.sum(1)) - sc.adjacency
    lam = np.linalg.eigvalsh(lap)[1:]
    # each Laplacian mode obeys s^2 + gamma lam s + lam = 0; the slowest decays faster than
    # the threshold c1 exp(-alpha t), so the disagreement ends up following exp(-alpha t)
    slowest = min(-np.roots([1, p["gamma"] * mu, mu]).real.min() for mu in lam)
    assert slowest > p["alpha"] and p["c0"] == 0
    t_end = r.t[-1]
    worst = np.abs(r.error).reshape(len(r.t), -1).max(axis=1)
    # the forced response of that stable linear system to |e| <= c1 exp(-alpha t) is
    # exp(-alpha t) times a gain of order ||L||(1 + gamma) sqrt(N) / (slowest - alpha) ~ 100 here;
    # the initial disagreement decays faster still: 10 exp(-alpha T) worst(0) leaves room for both
    assert worst[-1] < 10 * np.exp(-p["alpha"] * t_end) * worst[0]
    v = r.v
    assert np.abs(v[-1].mean(axis=0) - v[0].mean(axis=0)).max() < 1e-12      # 1'L = 0 keeps v_bar
    m = compute_metrics(r, sc.time.tick)
    assert m["convergence_time"] is not None and m["triggers_total"] < 0.05 * m["periodic_broadcasts"]


def test_a_tick_is_the_exact_double_integrator_step():
    # one agent alone (no neighbours): u = 0, so x(t) = x0 + t v0 exactly, to rounding
    sc = load_scenario(SCENARIO, ["graph.adjacency=[[0]]", "time.duration=0.5"])
    a = EventDoubleIntegrator(sc, 0)
    x0, v0 = a.x.copy(), a.v.copy()
    for k in range(sc.n_ticks):
        assert a.step(k, np.zeros((0, 5))) is False      # the model-based estimate is exact
    assert np.allclose(a.history()["x"][-1], x0 + 0.5 * v0, rtol=0, atol=1e-12)


def test_under_loss_and_delay_the_group_still_agrees():
    sc = load_scenario(SCENARIO, FAULTS)
    r = run_reference(sc)
    assert r.info["faults"]["state_messages_dropped"] > 0 and r.info["faults"]["state_messages_delayed"] > 0
    # positions and velocities agree, though on a drifted average motion (stale copies)
    for s in (r.x, r.v):
        spread = np.abs(s - s.mean(axis=1, keepdims=True)).max(axis=(1, 2))
        assert spread[-1] < 1e-3 * spread[0]


@pytest.mark.zenoh
@pytest.mark.parametrize("sets", [[], FAULTS], ids=["plain", "loss-delay"])
def test_run_equals_sim_bit_for_bit(sets, tmp_path):
    from tests.conftest import assert_same_run
    from zenform.runtime.launch.launcher import run_distributed
    from zenform.runtime.launch.options import Output

    sc = load_scenario(SCENARIO, ["time.duration=1.0", *sets])
    ref = run_reference(sc)
    run = run_distributed(sc, output=Output(tmp_path / "run", figures=False))
    dist = run.sim_result(sc)
    assert_same_run(dist, ref, ["x", "v", "u", "error"])
    assert sum(len(k) for k in ref.trigger_ticks) > 20
    if sets:
        assert np.array_equal(run.fault_events, ref.fault_events)
