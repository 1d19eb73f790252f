"""The example law ``zenform.agents.laws.consensus:EventConsensus`` (event-triggered average
consensus of single integrators): it converges as its papers say, and the distributed
runtime runs it bit for bit as the reference engine does, also under loss and delay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from zenform.agents.contract import check_agent, load_agent_class
from zenform.agents.errors import ScenarioError
from zenform.agents.laws.consensus import EventConsensus
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.results.metrics import compute_metrics

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "consensus.toml"
FAULTS = ["faults.loss=0.3", "faults.tau_max=0.03"]     # loss, and random delays up to 3 ticks


def test_the_scenario_names_the_law_and_the_entry_point_resolves():
    sc = load_scenario(SCENARIO)
    assert load_agent_class(sc.agent.cls) is EventConsensus
    assert load_agent_class("consensus") is EventConsensus     # pyproject's entry point
    check_agent(EventConsensus, sc)


def test_converges_to_the_average_within_the_papers_bound():
    sc = load_scenario(SCENARIO)
    p = sc.agent_params
    r = run_reference(sc)
    x = r.x[:, :, 0]                                     # (K, N), dim = 1
    lap = np.diag(sc.adjacency.sum(1)) - sc.adjacency
    lam = np.linalg.eigvalsh(lap)
    lam2, norm_l, n, t_end = lam[1], lam[-1], sc.n_followers, r.t[-1]
    assert p["c0"] == 0 and 0 < p["alpha"] < lam2        # the exponentially decaying threshold
    # Seyboth et al. (2013): with |e_i| <= c0 + c1 exp(-alpha t), delta' = -L delta - L e gives
    # ||delta(t)|| <= exp(-lam2 t) ||delta(0)|| + ||L|| sqrt(N) c1 (exp(-alpha t) - exp(-lam2 t)) / (lam2 - alpha)
    # (c0 = 0). Checked at tick ends, e_i may pass the threshold by h |u_i| before it resets,
    # and a tick contracts by (1 - h lam2) instead of exp(-h lam2): a factor 2 covers both.
    delta = r.error[:, :, 0]
    bound = (np.exp(-lam2 * t_end) * np.linalg.norm(delta[0]) + norm_l * np.sqrt(n) * p["c1"]
             * (np.exp(-p["alpha"] * t_end) - np.exp(-lam2 * t_end)) / (lam2 - p["alpha"]))
    assert np.linalg.norm(delta[-1]) <= 2 * bound < 1e-3 * np.linalg.norm(delta[0])
    # 1'L = 0 on an undirected graph: the average is kept (to rounding)
    assert abs(x[-1].mean() - x[0].mean()) < 1e-12
    m = compute_metrics(r, sc.time.tick)
    assert m["convergence_time"] is not None and m["convergence_time"] < t_end / 2
    assert m["triggers_total"] < 0.05 * m["periodic_broadcasts"]       # events, not periodic
    assert m["late_window"] == [t_end / 2, t_end] and m["mean_abs_error_late"] < m["tol"]


def test_a_state_dependent_threshold_also_converges():
    # Dimarogonas et al. (2012): |e_i| <= sigma |z_i|, sigma < a (1 - a |N_i|) / |N_i| = 1/16 at a = 1/4
    sc = load_scenario(SCENARIO, ["agent.params.c1=0.0", "agent.params.sigma=0.06"])
    r = run_reference(sc)
    assert np.abs(r.error[-1]).max() < 1e-4 * np.abs(r.error[0]).max()


def test_a_directed_graph_is_refused():
    sc = load_scenario(SCENARIO, ["graph.adjacency=[[0,1,0],[0,0,1],[1,0,0]]"])
    with pytest.raises(ScenarioError, match="undirected"):
        run_reference(sc)


def test_an_unknown_parameter_is_refused():
    sc = load_scenario(SCENARIO, ["agent.params.gain=2.0"])
    with pytest.raises(ScenarioError, match="gain"):
        run_reference(sc)


def test_under_loss_and_delay_the_group_still_agrees():
    sc = load_scenario(SCENARIO, FAULTS)
    r = run_reference(sc)
    assert r.info["faults"]["state_messages_dropped"] > 0 and r.info["faults"]["state_messages_delayed"] > 0
    # a lost broadcast leaves a stale copy, so the average drifts: agreement, not the average
    x = r.x[:, :, 0]
    spread = x.max(axis=1) - x.min(axis=1)
    assert spread[-1] < 1e-3 * spread[0]


@pytest.mark.zenoh
@pytest.mark.parametrize("sets", [[], FAULTS], ids=["plain", "loss-delay"])
def test_run_equals_sim_bit_for_bit(sets, tmp_path):
    from tests.conftest import assert_same_run
    from zenform.runtime.launch.launcher import run_distributed
    from zenform.runtime.launch.options import Output

    sc = load_scenario(SCENARIO, ["time.duration=1.0", *sets])     # the transient: many events
    ref = run_reference(sc)
    run = run_distributed(sc, output=Output(tmp_path / "run", figures=False))
    dist = run.sim_result(sc)
    assert_same_run(dist, ref, ["x", "u", "error"])
    assert sum(len(k) for k in ref.trigger_ticks) > 20
    if sets:
        assert np.array_equal(run.fault_events, ref.fault_events)
