"""The graph checks hold for every scenario, a plug-in law's too: a follower with no
neighbour and no leader link, a law that needs a leader without one, and a leaderless law
(``needs_leader = False``) on a disconnected graph are refused with exit 2."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.conftest import PAPER
from zenform.agents.contract import checked_agent_class, graph_problems
from zenform.agents.errors import ScenarioError
from zenform.agents.graphs import spanning_root
from zenform.agents.scenario import load_scenario
from zenform.cli.main import app

CONSENSUS = PAPER.parent / "consensus.toml"
MODULE = "zf_graph_check_laws"
LAWS = '''
import numpy as np

class Leaderless:
    needs_leader = False
    def __init__(self, scenario, index):
        self.x = np.array([float(index)])
        self.rec = np.full((scenario.n_ticks + 1, 1), np.nan)
        self.rec[0] = self.x
    def initial_broadcast(self): return self.x.copy()
    def broadcast(self): return self.x.copy()
    def step(self, k, held):
        self.rec[k + 1] = self.x
        return False
    def history(self): return {"x": self.rec.copy()}

class Undeclared(Leaderless):
    needs_leader = True
'''
SCENARIO = '''
name = "graphs"
[time]
duration = 0.02
tick = 0.01
[graph]
adjacency = {adjacency}
{leader}
[agent]
class = "{module}:{cls}"
'''
TWO_PAIRS = "[[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]]"
RING = "[[0, 1, 1], [1, 0, 1], [1, 1, 0]]"


@pytest.fixture(scope="module")
def laws(tmp_path_factory):
    folder = tmp_path_factory.mktemp("graph_laws")
    (folder / f"{MODULE}.py").write_text(textwrap.dedent(LAWS))
    sys.path.insert(0, str(folder))
    yield folder
    sys.path.remove(str(folder))
    sys.modules.pop(MODULE, None)


def scenario(folder, cls: str, adjacency: str, leader: str = ""):
    path = folder / f"{cls}-{abs(hash((adjacency, leader)))}.toml"
    path.write_text(SCENARIO.format(adjacency=adjacency, leader=leader, module=MODULE, cls=cls))
    return path


def sim(path, out):
    return CliRunner().invoke(app, ["sim", str(path), "--out", str(out), "--no-figures"])


def test_spanning_root_directed_and_undirected():
    chain = np.zeros((4, 4))
    chain[1, 0] = chain[2, 1] = chain[3, 2] = 1.0               # 0 -> 1 -> 2 -> 3
    assert spanning_root(chain) == 0
    two_sources = np.zeros((3, 3))
    two_sources[0, 1] = two_sources[0, 2] = 1.0                # 0 hears 1 and 2, who hear no one
    assert spanning_root(two_sources) is None
    assert spanning_root(np.ones((3, 3)) - np.eye(3)) is not None


def test_a_zero_row_of_the_shipped_consensus_law_is_exit_2(tmp_path):
    r = CliRunner().invoke(app, ["sim", str(CONSENSUS), "--set", "graph.adjacency=[[0,1,0],[1,0,0],[0,0,0]]",
                                 "--out", str(tmp_path / "r"), "--no-figures"])
    assert r.exit_code == 2, r.output
    assert "graph.adjacency[2]" in r.output and "follower 2 has no neighbour and no leader link" in r.output
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("command", ["sim", "run"])
def test_a_two_component_graph_of_a_leaderless_law_is_exit_2(command, laws, tmp_path):
    path = scenario(laws, "Leaderless", TWO_PAIRS)
    r = CliRunner().invoke(app, [command, str(path), "--out", str(tmp_path / "r"), "--no-figures"])
    assert r.exit_code == 2, r.output
    assert "the graph is disconnected: 2 components (followers 0, 1; followers 2, 3)" in r.output
    assert not (tmp_path / "r").exists()


def test_a_law_that_needs_a_leader_is_refused_without_one_and_runs_with_one(laws, tmp_path):
    r = sim(scenario(laws, "Undeclared", RING), tmp_path / "a")
    assert r.exit_code == 2, r.output
    assert "needs a leader" in r.output and "needs_leader = False" in r.output
    assert sim(scenario(laws, "Undeclared", RING, "leader = [1, 0, 0]"), tmp_path / "b").exit_code == 0
    assert sim(scenario(laws, "Leaderless", RING), tmp_path / "c").exit_code == 0


def test_graph_problems_on_a_loaded_scenario(laws):
    sc = load_scenario(scenario(laws, "Leaderless", TWO_PAIRS))
    assert [p.key for p in graph_problems(sc, False, "law")] == ["graph"]
    assert [p.key for p in graph_problems(sc, True, "law")] == ["graph.leader"]
    with pytest.raises(ScenarioError, match="disconnected"):
        checked_agent_class(sc)
