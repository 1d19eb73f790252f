"""scenarios/paper-economical.toml is the paper's scenario with only the trigger (and the
receivers' predictor it needs) changed: it loads, and no other key differs from paper.toml."""

import tomllib
from pathlib import Path

from zenform.agents.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "paper.toml"
ECONOMICAL = ROOT / "scenarios" / "paper-economical.toml"
#: what the economical scenario may change: its name, the trigger, the receivers' predictor
MAY_DIFFER = {("name",), ("trigger",), ("controller", "predictor"), ("controller", "predictor_horizon")}


def _flat(table: dict, prefix: tuple = ()) -> dict:
    out = {}
    for key, value in table.items():
        path = prefix + (key,)
        if isinstance(value, dict) and path != ("trigger",):
            out.update(_flat(value, path))
        else:
            out[path] = value
    return out


def test_economical_differs_from_the_paper_only_in_trigger_and_predictor():
    paper = _flat(tomllib.loads(PAPER.read_text()))
    econ = _flat(tomllib.loads(ECONOMICAL.read_text()))
    changed = {k for k in paper.keys() | econ.keys() if paper.get(k) != econ.get(k)}
    assert changed, "the economical scenario is the paper's"
    assert changed <= MAY_DIFFER, sorted(changed - MAY_DIFFER)
    assert ("trigger",) in changed


def test_economical_loads_with_a_non_paper_trigger():
    paper, econ = load_scenario(PAPER), load_scenario(ECONOMICAL)
    assert econ.n_ticks == paper.n_ticks and econ.seed == paper.seed == 0
    assert econ.predictor != "off"           # the model basis needs the receivers' first-order hold
    assert not econ.plain and paper.plain
    assert econ.resolved["trigger"] != paper.resolved["trigger"]
