"""The trigger families of agents/triggers.py: their rules, their scenario keys, and a plug-in
law whose state moves exactly linearly (a perfect prediction)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from zenform.agents.errors import ScenarioError
from zenform.agents.predictor import predict_held
from zenform.agents.scenario import load_scenario
from zenform.agents.trigger import should_trigger
from zenform.agents.triggers import Trigger, TriggerConfig, eta_step, filtered_slope, slope_gain

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper.toml"


def _walk(seed=0, n=400, step=0.004):
    """A random walk of positions and velocities (n, 3) each."""
    rng = np.random.default_rng(seed)
    return (np.cumsum(rng.normal(0, step, (n, 3)), axis=0),
            np.cumsum(rng.normal(0, step, (n, 3)), axis=0))


def test_static_rule_is_eq_11():
    xs, vs = _walk()
    trig = Trigger(TriggerConfig(eps_x=0.01, eps_v=0.01), np.zeros(3), np.zeros(3))
    xc, vc, fired_any = np.zeros(3), np.zeros(3), 0
    for k, (x, v) in enumerate(zip(xs, vs)):
        want = should_trigger(x, v, xc, vc, 0.01, 0.01)
        assert trig.decide(k, x, v) == want, k
        if want:
            xc, vc = x.copy(), v.copy()
            fired_any += 1
            assert trig.last[2] == k
    assert fired_any > 10


@pytest.mark.parametrize("rule", ["static", "model", "dynamic"])
def test_periodic_checking_never_fires_off_its_grid(rule):
    xs, vs = _walk(seed=1)
    cfg = TriggerConfig(rule=rule, check_every=7, horizon=math.inf)
    trig = Trigger(cfg, np.zeros(3), np.zeros(3))
    fired = [k for k, (x, v) in enumerate(zip(xs, vs)) if trig.decide(k, x, v)]
    assert fired and all(k % 7 == 0 for k in fired)


@pytest.mark.parametrize("rule", ["static", "model", "dynamic"])
def test_the_checking_grid_starts_at_check_from(rule):
    """Every tick is checked before ``check_from`` (10 ticks here), only ``k % c == 0`` after."""
    cfg = TriggerConfig(rule=rule, check_every=7, check_from=0.01, horizon=math.inf)
    trig = Trigger(cfg, np.zeros(3), np.zeros(3))
    step = np.array([0.05, 0.0, 0.0])                  # 5 eps per tick: (11) wants every tick
    fired = [k for k in range(60) if trig.decide(k, step * (k + 1), np.zeros(3))]
    assert fired[:10] == list(range(10))
    assert fired[10:] and all(k % 7 == 0 for k in fired[10:])


def test_the_filtered_slope_is_a_first_order_low_pass():
    """``s_{k+1} = s_k + a (v - s_k)``, ``a = 1 - exp(-h / tau)``: a step of v reaches
    ``1 - exp(-t / tau)`` of its size after t, exactly at the ticks."""
    a = slope_gain(0.02, 0.001)
    s = np.zeros(3)
    v = np.array([1.0, -2.0, 0.5])
    for _ in range(20):
        s = filtered_slope(s, v, a)
    assert np.allclose(s, v * (1.0 - math.exp(-1.0)), rtol=1e-12)


@pytest.mark.parametrize("slope", ["filtered", "virtual", "smoothed"])
def test_the_broadcast_carries_the_chosen_slope(slope):
    """A broadcast's ``x'^c`` is the low-passed velocity (recomputed here from the recorded
    states) or the filtered virtual control ``alpha_f`` of (15), not the raw velocity; its
    ``x^c`` is the position, or with "smoothed" the low-passed position plus ``tau s``."""
    from zenform.agents.agent import FollowerAgent
    tau = 0.05
    sets = ["controller.predictor=true", "trigger.rule=model", "trigger.eps_x=0.002",
            "trigger.eps_v=1.0", f"trigger.slope={slope}"]
    sc = _load(*sets, *([f"trigger.slope_tau={tau}"] if slope != "virtual" else []))
    assert not sc.trigger.paper
    agents = [FollowerAgent(sc, i) for i in range(sc.n_followers)]
    me = agents[0]
    held = np.array([a.initial_broadcast() for a in agents])
    gain, checked = slope_gain(tau, sc.time.tick), 0
    s, xf = me.state.velocity.copy(), me.state.position.copy()
    for k in range(60):
        fired = [a.step(k, held[list(a.neighbours)]) for a in agents]
        s = filtered_slope(s, me.state.velocity, gain)
        xf = filtered_slope(xf, me.state.position, gain)
        if fired[0]:
            b = me.broadcast()
            want_v = me.state.filter if slope == "virtual" else s
            want_x = xf + tau * s if slope == "smoothed" else me.state.position
            assert np.allclose(b[:3], want_x, rtol=0, atol=1e-15), k
            assert np.allclose(b[3:], want_v, rtol=0, atol=1e-15), k
            assert not np.allclose(b[3:], me.state.velocity)
            checked += 1
        held = np.array([a.broadcast() for a in agents])
    assert checked > 3


def test_dynamic_fires_only_where_static_would_and_less_often():
    xs, vs = _walk(seed=2, n=2000)
    dyn = Trigger(TriggerConfig(rule="dynamic", sigma=5.0, theta=1.0, beta=1.0), np.zeros(3), np.zeros(3))
    n_dyn = 0
    for k, (x, v) in enumerate(zip(xs, vs)):
        xc, vc, _ = dyn.last
        would = should_trigger(x, v, xc, vc, 0.01, 0.01)     # (11) against the same broadcast
        fired = dyn.decide(k, x, v)
        assert not fired or would, k                         # eta >= 0: never before (11)
        assert dyn.eta >= 0.0
        n_dyn += fired
    ref = Trigger(TriggerConfig(), np.zeros(3), np.zeros(3))
    n_static = sum(ref.decide(k, x, v) for k, (x, v) in enumerate(zip(xs, vs)))
    assert 0 < n_dyn < n_static


def test_eta_is_girards_budget():
    cfg = TriggerConfig(rule="dynamic", beta=2.0, sigma=3.0, tick=0.01)
    assert eta_step(0.0, -1.0, cfg) == pytest.approx(0.03)      # quiet: the budget fills
    assert eta_step(1.0, 0.5, cfg) == pytest.approx(0.98 - 0.015)
    assert eta_step(0.0, 0.5, cfg) == 0.0                       # clamped at 0
    tanh = TriggerConfig(rule="dynamic", sigma=3.0, tick=0.01, boundary="tanh", boundary_width=0.5)
    assert eta_step(1.0, 100.0, tanh) == pytest.approx(0.99 - 0.01 * 3.0 * 0.5)   # drain capped


def test_relative_threshold_widens_with_the_local_error():
    trig = Trigger(TriggerConfig(eps_rel=0.5), np.zeros(3), np.zeros(3))
    x = np.array([0.02, 0.0, 0.0])
    assert not trig.decide(0, x, np.zeros(3), local=(0.1, 0.0))    # 0.02 < 0.01 + 0.05
    assert trig.decide(1, x, np.zeros(3), local=(0.01, 0.0))       # 0.02 >= 0.01 + 0.005


def test_model_rule_compares_with_the_receivers_hold():
    cfg = TriggerConfig(rule="model", horizon=0.05, tick=0.001)
    xc, vc = np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, -1.0])
    trig = Trigger(cfg, xc, vc)
    for k in (0, 10, 49, 80):
        # the value a receiver's "age" predictor holds in tick k + 1
        assert np.array_equal(trig.reference(k), predict_held(xc, vc, k + 1, -1, 0.001, 0.05))
    assert np.allclose(trig.reference(80), xc + vc * 0.05)       # capped by the horizon


class LinearAgent:
    """A plug-in law (agents/contract.py) whose state moves exactly linearly,
    ``x(t) = x0 + v0 t``, broadcasting (x, x') through a reusable trigger."""

    def __init__(self, cfg: TriggerConfig, x0, v0, n_ticks: int):
        self.x0, self.v0, self.tick = np.asarray(x0, float), np.asarray(v0, float), cfg.tick
        self.x, self.trigger = self.x0.copy(), Trigger(cfg, self.x0, self.v0)
        self.trigger_ticks: list[int] = []
        self._x = np.zeros((n_ticks + 1, 3))
        self._x[0] = self.x0

    def initial_broadcast(self):
        return np.concatenate([self.x0, self.v0])

    def step(self, k, held):
        self.x = self.x0 + self.v0 * ((k + 1) * self.tick)
        self._x[k + 1] = self.x
        fired = self.trigger.decide(k, self.x, self.v0)
        if fired:
            self.trigger_ticks.append(k)
        return fired

    def broadcast(self):
        xc, vc, _ = self.trigger.last
        return np.concatenate([xc, vc])

    def history(self):
        return {"x": self._x.copy()}


@pytest.mark.parametrize("rule, sends", [("model", False), ("static", True)])
def test_perfect_prediction_sends_nothing_after_the_first(rule, sends):
    cfg = TriggerConfig(rule=rule, eps_x=0.01, eps_v=0.01, horizon=math.inf, tick=0.001)
    agent = LinearAgent(cfg, [1.0, -2.0, 0.5], [0.3, 0.2, -0.4], 3000)
    for k in range(3000):
        agent.step(k, np.zeros((0, 6)))
    if sends:       # the same law under (11): the zero-order hold goes stale every ~20 ticks
        assert len(agent.trigger_ticks) > 50
    else:
        assert len(agent.trigger_ticks) <= 1


def _load(*sets):
    return load_scenario(PAPER, ["time.duration=0.1", *sets])


def test_scenario_keys_build_the_trigger():
    sc = _load("trigger.rule=dynamic", "trigger.check_every=4", "trigger.sigma=2.0",
               "trigger.boundary=tanh", "trigger.basis=model", "controller.predictor=true")
    tr = sc.trigger
    assert (tr.rule, tr.check_every, tr.sigma, tr.boundary, tr.basis) == ("dynamic", 4, 2.0, "tanh", "model")
    assert not sc.plain and not tr.paper
    assert _load().plain and _load().trigger.paper
    assert "rule" not in _load().resolved["trigger"]      # old scenarios resolve as before


@pytest.mark.parametrize("sets, key, words", [
    (["trigger.rule=modle"], "trigger.rule", "did you mean 'model'"),
    (["trigger.rule=model"], "trigger.rule", "controller.predictor = true"),
    (["trigger.rule=model", "controller.predictor=\"delay\""], "trigger.rule", "predictor = true"),
    (["trigger.check_every=0"], "trigger.check_every", ">= 1"),
    (["trigger.eps_rel=-1"], "trigger.eps_rel", ">= 0"),
    (["trigger.boundary=tanh"], "trigger.boundary", "rule = \"dynamic\""),
    (["trigger.sigma=2.0"], "trigger.sigma", "dynamic-rule key"),
    (["trigger.rule=dynamic", "trigger.theta=0"], "trigger.theta", "positive"),
    (["trigger.period_ticks=5", "trigger.check_every=2"], "trigger.period_ticks", "baseline"),
    (["trigger.period_ticks=-1", "trigger.check_every=2"], "trigger.period_ticks", ">= 0"),
    (["trigger.rule=3"], "trigger.rule", "string"),
    (["trigger.slope=filterd"], "trigger.slope", "did you mean 'filtered'"),
    (["trigger.slope_tau=0.1"], "trigger.slope_tau", "slope = \"filtered\" or \"smoothed\""),
    (["trigger.slope=filtered", "trigger.slope_tau=0"], "trigger.slope_tau", "positive"),
    (["trigger.check_from=1.0"], "trigger.check_from", "check_every > 1"),
    (["trigger.check_every=4", "trigger.check_from=-1"], "trigger.check_from", ">= 0"),
    (["trigger.period_ticks=5", "trigger.slope=virtual"], "trigger.period_ticks", "baseline"),
])
def test_bad_trigger_keys_are_named(sets, key, words):
    with pytest.raises(ScenarioError) as exc:
        _load(*sets)
    problems = [p for p in exc.value.problems if p.key == key]
    assert problems, exc.value.problems
    assert any(words in p.reason for p in problems), problems


class LinearLaw(LinearAgent):
    """The same law as a plug-in named in a scenario's ``[agent]`` table, its trigger built
    from the scenario's ``[trigger]`` table (``triggers.scenario_trigger``)."""

    needs_leader = False

    def __init__(self, scenario, index):
        from zenform.agents.triggers import scenario_trigger
        self.neighbours = scenario.neighbours(index)
        x0, v0 = np.array([1.0, -2.0, 0.5]) * (index + 1), np.array([0.3, 0.2, -0.4]) * (index - 0.5)
        super().__init__(TriggerConfig(tick=scenario.time.tick), x0, v0, scenario.n_ticks)
        self.trigger = scenario_trigger(scenario, index, x0, v0)


PLUGIN = """
name = "linear"
[time]
duration = 0.5
tick = 0.001
substeps = 1
[graph]
adjacency = [[0, 1], [1, 0]]
[agent]
class = "tests.agents.test_triggers:LinearLaw"
[controller]
predictor_horizon = 100.0
[trigger]
rule = "{rule}"
"""


@pytest.mark.parametrize("rule, sends", [("model", False), ("static", True)])
def test_perfect_prediction_through_both_engines(tmp_path, rule, sends):
    from zenform.runtime.engine.reference import run_reference
    from zenform.runtime.launch.in_process import run_in_process
    from zenform.runtime.launch.outcome import assemble_run

    path = tmp_path / "linear.toml"
    path.write_text(PLUGIN.format(rule=rule))
    scenario = load_scenario(path)
    ref = run_reference(scenario)
    report = run_in_process(scenario)
    run = assemble_run(scenario, report, endpoint="inproc", processes=[], wall_s=0.0).sim_result(scenario)
    for a, b in zip(run.trigger_ticks, ref.trigger_ticks, strict=True):
        assert np.array_equal(a, b)
    total = sum(len(t) for t in ref.trigger_ticks)
    assert total > 20 if sends else total <= 1


def test_a_plugin_without_a_trigger_table_gets_eq_11(tmp_path):
    from zenform.agents.triggers import scenario_trigger

    path = tmp_path / "linear.toml"
    path.write_text(PLUGIN.split("[trigger]")[0])
    scenario = load_scenario(path)
    assert scenario.trigger is None
    cfg = scenario_trigger(scenario, 0, np.zeros(3), np.zeros(3)).cfg
    assert (cfg.rule, cfg.eps_x, cfg.eps_v, cfg.check_every) == ("static", 0.01, 0.01, 1)
