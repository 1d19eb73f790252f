"""The agent contract at load: a bad plug-in law is refused with exit 2 and a message naming
the class and what is wrong, by ``zenform sim`` and ``zenform run`` alike, before any step
of the run (never a hang); a good one runs with only name, seed, [time], [graph], [agent]."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest
from typer.testing import CliRunner

from zenform.agents.contract import Agent, AgentContractError, check_agent, load_agent_class
from zenform.cli.main import app

MODULE = "zenform_test_badlaws"
LAWS = '''
import numpy as np

class Good:
    """Each agent moves halfway to its neighbours' mean every tick and always broadcasts."""
    needs_leader = False
    def __init__(self, scenario, index):
        self.x = np.array([float(index)])
        self.rec = np.full((scenario.n_ticks + 1, 1), np.nan)
        self.rec[0] = self.x
    def initial_broadcast(self): return self.x.copy()
    def broadcast(self): return self.x.copy()
    def step(self, k, held):
        self.x = 0.5 * (self.x + held.mean(axis=0))
        self.rec[k + 1] = self.x
        return True
    def history(self): return {"x": self.rec.copy()}

class NoHistory(Good):
    history = None

class ChangesB(Good):
    def broadcast(self): return np.zeros(3)

class ShortHistory(Good):
    def history(self): return {"x": self.rec[:-1].copy()}

class NotBool(Good):
    def step(self, k, held):
        super().step(k, held)
        return 1

class Explodes(Good):
    def __init__(self, scenario, index):
        raise RuntimeError("no such gain")

not_a_class = 42
'''
SCENARIO = '''
name = "plugin"
seed = 0
[time]
duration = 0.05
tick = 0.01
[graph]
adjacency = [[0, 1, 1], [1, 0, 1], [1, 1, 0]]
[agent]
class = "{cls}"
'''


@pytest.fixture(scope="module")
def laws(tmp_path_factory):
    folder = tmp_path_factory.mktemp("laws")
    (folder / f"{MODULE}.py").write_text(textwrap.dedent(LAWS))
    sys.path.insert(0, str(folder))
    yield folder
    sys.path.remove(str(folder))
    sys.modules.pop(MODULE, None)


def scenario_file(folder, cls: str):
    path = folder / f"{cls.replace(':', '_').replace('.', '_')}.toml"
    path.write_text(SCENARIO.format(cls=cls))
    return path


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


BAD = {   # class -> what the message must say
    "zenform_no_such_module:Law": "module 'zenform_no_such_module' is not importable",
    f"{MODULE}:Missing": f"module '{MODULE}' has no attribute 'Missing'",
    "no_such_registered_law": "no entry point 'no_such_registered_law' in group 'zenform.agents'",
    f"{MODULE}:NoHistory": "missing method(s) history",
    f"{MODULE}:ChangesB": "broadcast() has length 3, initial_broadcast() has 1",
    f"{MODULE}:ShortHistory": "history()['x'] has shape (5, 1), expected (n_ticks + 1 = 6, ...)",
    f"{MODULE}:NotBool": "step() must return a bool, got int",
    f"{MODULE}:Explodes": "RuntimeError: no such gain",
    f"{MODULE}:not_a_class": "is not a class",
}


@pytest.mark.parametrize("cls", list(BAD))
def test_sim_refuses_a_bad_plugin_with_exit_2(cls, laws, tmp_path):
    res = invoke("sim", scenario_file(laws, cls), "--out", tmp_path / "run", "--no-figures")
    assert res.exit_code == 2, res.output
    assert BAD[cls] in res.output and "agent.class" in res.output
    name = cls.split(":")[-1]
    assert name in res.output or cls in res.output             # the class is named
    assert not (tmp_path / "run").exists()                     # refused before anything is written


def test_the_paper_law_by_name_needs_the_papers_tables(laws, tmp_path):
    res = invoke("sim", scenario_file(laws, "paper"), "--out", tmp_path / "run", "--no-figures")
    assert res.exit_code == 2, res.output
    assert "'paper'" in res.output and "[controller]" in res.output


@pytest.mark.parametrize("cls", [f"{MODULE}:NoHistory", f"{MODULE}:ChangesB"])
def test_run_refuses_a_bad_plugin_before_any_process_starts(cls, laws, tmp_path):
    res = invoke("run", scenario_file(laws, cls), "--out", tmp_path / "run", "--no-figures")
    assert res.exit_code == 2, res.output
    assert BAD[cls] in res.output


def test_a_good_plugin_runs_from_the_short_scenario(laws, tmp_path):
    res = invoke("sim", scenario_file(laws, f"{MODULE}:Good"), "--out", tmp_path / "run", "--no-figures")
    assert res.exit_code == 0, res.output
    with np.load(tmp_path / "run" / "timeseries.npz") as data:
        assert sorted(data.files) == ["t", "trigger_agent", "trigger_tick", "x"]
        x = data["x"]
        assert x.shape == (6, 3, 1) and np.all(np.bincount(data["trigger_agent"]) == 5)
    # on the complete graph the others' mean is 1 - (x_i - 1)/2, so x_i - 1 shrinks 4-fold a tick
    assert np.allclose(x[-1, :, 0], 1 + 0.25 ** 5 * (np.arange(3) - 1.0), rtol=0, atol=1e-15)


def test_the_protocol_and_the_checker_agree(laws):
    good = load_agent_class(f"{MODULE}:Good")
    assert isinstance(good.__new__(good), Agent)               # runtime_checkable Protocol
    with pytest.raises(AgentContractError, match="NoHistory") as err:
        check_agent(load_agent_class(f"{MODULE}:NoHistory"), None)
    assert err.value.spec.endswith("NoHistory")
