"""Declared law parameters (``agents/law_params.py``): a law's ``Params`` dataclass names its
``[agent.params]`` keys, types, defaults and ranges, and a table that does not fit is refused
as the scenario's own keys are: exit 2, the key, a did-you-mean, before anything is written."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
from typer.testing import CliRunner

from zenform.agents.errors import ScenarioError
from zenform.agents.law_params import declared, param, params_problems, read_params
from zenform.agents.laws.consensus import ConsensusParams, EventConsensus
from zenform.agents.laws.double_integrator import DoubleIntegratorParams, EventDoubleIntegrator
from zenform.cli.main import app

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@dataclass(frozen=True)
class Params:
    needed: float = param()
    gain: float = param(1.0, gt=0, le=10)
    steps: int = param(3, ge=1)
    mode: str = param("fast", choices=("fast", "exact"))
    flag: bool = False
    rows: list | None = None


def reasons(given: dict) -> dict[str, str]:
    return {p.key: p.reason for p in params_problems(Params, given, "Law")}


def test_unknown_keys_get_a_did_you_mean_and_the_known_list():
    found = reasons({"needed": 1.0, "gian": 2.0, "zzz": 1})
    assert found["agent.params.gian"] == "not a parameter of Law; did you mean 'agent.params.gain'?"
    assert found["agent.params.zzz"].startswith("not a parameter of Law; known: flag, gain, mode, needed")


def test_types_ranges_choices_and_required_keys():
    found = reasons({"gain": 0.0, "steps": 2.5, "mode": "fsat", "flag": 1, "rows": 3})
    assert found == {"agent.params.gain": "must be > 0", "agent.params.steps": "must be a whole number",
                     "agent.params.mode": "must be one of fast, exact; did you mean 'fast'?",
                     "agent.params.flag": "must be true or false", "agent.params.rows": "must be a list",
                     "agent.params.needed": "required by Law"}
    assert reasons({"needed": 1, "gain": 11}) == {"agent.params.gain": "must be <= 10"}
    assert reasons({"needed": True}) == {"agent.params.needed": "must be a number, not a boolean"}
    assert reasons({"needed": float("nan")}) == {"agent.params.needed": "must be a finite number"}
    assert reasons({"needed": 2, "rows": [[1, 2]]}) == {}


def test_read_params_fills_defaults_and_raises_every_problem():
    p = read_params(Params, {"needed": 2, "steps": 5}, "Law")
    assert p == Params(needed=2.0, gain=1.0, steps=5, mode="fast", flag=False, rows=None)
    assert isinstance(p.needed, float)                  # a whole number for a float: a float
    with pytest.raises(ScenarioError) as e:
        read_params(Params, {"gain": -1, "stpes": 2}, "Law")
    assert {p.key for p in e.value.problems} == {"agent.params.gain", "agent.params.stpes", "agent.params.needed"}


def test_the_shipped_laws_declare_theirs():
    assert declared(EventConsensus) is ConsensusParams and declared(EventDoubleIntegrator) is DoubleIntegratorParams
    assert ConsensusParams() == ConsensusParams(c0=0.0, c1=0.1, alpha=0.5, sigma=0.0, dim=1, x0=None)
    assert DoubleIntegratorParams().gamma == 1.5
    assert declared(object) is None


@pytest.mark.parametrize("command", ["sim", "run"])
def test_a_typo_in_a_shipped_laws_parameter_is_exit_2_naming_the_key(command, tmp_path):
    out = tmp_path / "run"
    r = CliRunner().invoke(app, [command, str(SCENARIOS / "double_integrator.toml"), "--set", "agent.params.gama=3",
                                 "--out", str(out), "--no-figures"])
    assert r.exit_code == 2, r.output
    assert "agent.params.gama = 3: not a parameter of EventDoubleIntegrator; did you mean 'agent.params.gamma'?" \
        in r.output
    assert not out.exists()                              # refused before anything is written


def test_a_value_out_of_range_is_exit_2(tmp_path):
    r = CliRunner().invoke(app, ["sim", str(SCENARIOS / "consensus.toml"), "--set", "agent.params.c1=-0.1",
                                 "--set", "agent.params.dim=0", "--out", str(tmp_path / "r"), "--no-figures"])
    assert r.exit_code == 2, r.output
    assert "agent.params.c1 = -0.1: must be >= 0" in r.output and "agent.params.dim = 0: must be >= 1" in r.output
