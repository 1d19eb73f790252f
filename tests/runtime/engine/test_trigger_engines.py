"""Every trigger family (agents/triggers.py) is bit-identical across engines: the reference
engine, the real node and coordinator code in process, and (one case) over Zenoh; also under
20% loss."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.launch.in_process import run_in_process
from zenform.runtime.launch.outcome import assemble_run

PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"
MODEL = ["controller.predictor=true"]

FAMILIES = {
    "petc": ["trigger.check_every=5"],
    "relative": ["trigger.eps_rel=0.05"],
    "model": ["trigger.rule=model", *MODEL],
    "dynamic": ["trigger.rule=dynamic", "trigger.sigma=5.0", "trigger.theta=0.5"],
    "dynamic-model-tanh-petc": ["trigger.rule=dynamic", "trigger.basis=model", "trigger.boundary=tanh",
                                "trigger.boundary_width=0.5", "trigger.check_every=3",
                                "trigger.eps_rel=0.02", *MODEL],
    # the broadcast's slope: low-passed velocity; filtered virtual control with a late grid
    "filtered-slope": ["trigger.rule=dynamic", "trigger.basis=model", "trigger.slope=filtered",
                       "trigger.slope_tau=0.05", "trigger.eps_x=0.002", *MODEL],
    "smoothed-broadcast": ["trigger.rule=model", "trigger.slope=smoothed", "trigger.slope_tau=0.02",
                           "trigger.loss_compensation=\"silence\"", "trigger.silence_ticks=15", *MODEL],
    "virtual-slope-check-from": ["trigger.rule=model", "trigger.slope=virtual", "trigger.check_every=4",
                                 "trigger.check_from=0.1", *MODEL],
    # the loss-aware silence re-broadcast forced on top of a family (Trigger.reset)
    "model-silence": ["trigger.rule=model", "trigger.loss_compensation=\"silence\"",
                      "trigger.silence_ticks=15", *MODEL],
}
LOSS = ["faults.loss=0.2"]


def _scenario(sets, duration=0.2):
    return load_scenario(PAPER, [f"time.duration={duration}", *sets])


def _assert_same(run, ref, scenario):
    for name in ("x", "v", "u", "error"):
        # bit-identical: the same agent code on the same float64 inputs in the same order
        assert np.array_equal(getattr(run, name), getattr(ref, name), equal_nan=True), name
    for i in range(scenario.n_followers):
        assert np.array_equal(run.trigger_ticks[i], ref.trigger_ticks[i]), i


@pytest.mark.parametrize("loss", [False, True], ids=["clean", "loss0.2"])
@pytest.mark.parametrize("family", list(FAMILIES))
def test_family_in_process_equals_the_reference(family, loss):
    scenario = _scenario(FAMILIES[family] + (LOSS if loss else []))
    assert not scenario.plain                 # never the grouped fast path of eq. (11)
    ref = run_reference(scenario)
    report = run_in_process(scenario)
    run = assemble_run(scenario, report, endpoint="inproc", processes=[], wall_s=0.0).sim_result(scenario)
    _assert_same(run, ref, scenario)
    assert sum(len(t) for t in ref.trigger_ticks) > 0
    if "check_every=5" in " ".join(FAMILIES[family]):
        assert all(k % 5 == 0 for t in ref.trigger_ticks for k in t)


def test_the_static_rule_decided_in_python_is_the_kernels_eq_11(monkeypatch):
    """The paper's (11) through agents/triggers.py (the stepwise path) gives the compiled
    kernel's decisions and states on the paper's scenario."""
    from zenform.agents.scenario.spec import TriggerSpec

    scenario = _scenario([])
    paper = run_reference(scenario)
    monkeypatch.setattr(TriggerSpec, "paper", property(lambda self: False))
    assert not scenario.plain
    python = run_reference(scenario)
    _assert_same(python, paper, scenario)
    petc = run_reference(_scenario(FAMILIES["petc"]))
    assert sum(map(len, petc.trigger_ticks)) < sum(map(len, paper.trigger_ticks))


@pytest.mark.zenoh
def test_one_family_over_zenoh_equals_the_reference(tmp_path):
    from zenform.runtime.launch.launcher import run_distributed
    from zenform.runtime.launch.options import Output, Topology

    scenario = _scenario(FAMILIES["dynamic-model-tanh-petc"] + LOSS, duration=0.3)
    ref = run_reference(scenario)
    run = run_distributed(scenario, topology=Topology(mode="peer"), output=Output(tmp_path / "run", figures=False))
    _assert_same(run.sim_result(scenario), ref, scenario)
    assert run.traffic["state_messages_sent"] == sum(len(k) for k in ref.trigger_ticks)
