"""The ``[agent]`` table: a plug-in law named by class, with a free ``[agent.params]`` table."""

import json

import numpy as np
import pytest

from zenform.agents.errors import ScenarioError
from zenform.agents.scenario import AgentSpec, apply_overrides, load_scenario, scenario_from_dict


def minimal(**agent) -> dict:
    """Only what a plug-in law needs: name, seed, [time], [graph] adjacency, [agent]."""
    return {"name": "consensus", "seed": 3, "time": {"duration": 0.5, "tick": 0.01},
            "graph": {"adjacency": [[0, 1, 0], [0, 0, 1], [1, 0, 0]]},
            "agent": agent or {"class": "mylaws.consensus:EventConsensus", "params": {"c0": 0.01}}}


def problems(data):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    return {p.key: p.reason for p in info.value.problems}


def test_minimal_agent_scenario_loads():
    sc = scenario_from_dict(minimal())
    assert sc.agent == AgentSpec("mylaws.consensus:EventConsensus", {"c0": 0.01})
    assert sc.agent_params == {"c0": 0.01}
    assert (sc.leader, sc.formation, sc.followers, sc.controller, sc.trigger) == (None,) * 5
    assert sc.n_followers == 3 and sc.n_ticks == 50 and sc.neighbours(0) == (1,) and sc.neighbours(2) == (0,)
    assert sc.plain and sc.predictor == "off"
    assert not sc.leader_weights.any() and sc.leader_weights.shape == (3,)      # no leader row given


def test_agent_resolved_has_only_what_was_given_and_reloads():
    sc = scenario_from_dict(minimal(**{"class": "consensus", "params": {"c0": 0.01, "decay": {"rate": [1, 2]}}}))
    res = json.loads(json.dumps(sc.resolved))                       # a manifest's round trip
    assert set(res) == {"name", "seed", "compare_with_paper", "time", "graph", "faults", "agent"}
    assert res["agent"] == {"class": "consensus", "params": {"c0": 0.01, "decay": {"rate": [1, 2]}}}
    again = scenario_from_dict(res)
    assert again.agent == sc.agent and again.resolved == res


def test_agent_params_are_a_fresh_copy_for_each_agent():
    sc = scenario_from_dict(minimal(**{"class": "a:B", "params": {"gains": [1.0, 2.0]}}))
    mine = sc.agent_params
    mine["gains"].append(3.0)
    assert sc.agent_params == {"gains": [1.0, 2.0]}


def test_params_default_to_empty():
    sc = scenario_from_dict(minimal(**{"class": "consensus"}))
    assert sc.agent_params == {} and sc.agent.params == {}


def test_no_agent_table_means_the_paper_law(paper_path):
    sc = load_scenario(paper_path)
    assert sc.agent is None and sc.agent_params == {}


def test_paper_tables_given_with_an_agent_are_still_validated(paper_path):
    data = minimal()
    data["trigger"] = {"eps_x": 0.05}
    sc = scenario_from_dict(data)
    assert sc.trigger.eps_x == 0.05 and sc.formation is None
    data["trigger"] = {"eps_x": -1.0}
    assert "positive" in problems(data)["trigger.eps_x"]


def test_agent_with_generated_graph_leader_optional_faults_allowed():
    data = minimal()
    data["graph"] = {"type": "ring", "n": 5, "k": 2}
    data["faults"] = {"loss": 0.2}
    sc = scenario_from_dict(data)
    assert sc.n_followers == 5 and not sc.leader_weights.any() and not sc.plain
    data["graph"]["leader"] = [1]                                       # a law that uses one
    assert np.flatnonzero(scenario_from_dict(data).leader_weights).tolist() == [1]


def test_agent_leader_row_still_checked_when_given():
    data = minimal()
    data["graph"]["leader"] = [1, 0]
    assert "one weight per follower (3)" in problems(data)["graph.leader"]


@pytest.mark.parametrize("agent, words", [
    ({"params": {}}, "required: 'module:attr'"),
    ({"class": ""}, "non-empty string"),
    ({"class": "   "}, "non-empty string"),
    ({"class": 3}, "must be a string"),
    ({"class": ["a:B"]}, "must be a string"),
    ({"class": "mylaws:"}, "both sides of ':'"),
    ({"class": ":Law"}, "both sides of ':'"),
])
def test_bad_class_is_a_clear_error(agent, words):
    found = problems(minimal(**agent))
    assert words in found["agent.class"], found


def test_bad_agent_table_shapes():
    data = minimal(**{"class": "a:B", "params": 3, "parms": {}})
    found = problems(data)
    assert "must be a table" in found["agent.params"]
    assert "did you mean 'agent.params'" in found["agent.parms"]
    data["agent"] = "a:B"
    assert "must be a table" in problems(data)["agent"]


def test_naming_the_paper_law_keeps_its_tables_required():
    found = problems(minimal(**{"class": "zenform.agents.agent:FollowerAgent"}))
    assert {"graph.leader", "leader.trajectory", "formation.shape", "followers.positions"} <= set(found)


def test_the_class_is_not_imported_at_load():
    sc = scenario_from_dict(minimal(**{"class": "no_such_module_anywhere:Law"}))
    assert sc.agent.cls == "no_such_module_anywhere:Law"


def test_agent_table_from_a_file(tmp_path):
    path = tmp_path / "law.toml"
    path.write_text('name = "c"\nseed = 1\n[time]\nduration = 0.1\ntick = 0.01\n'
                    '[graph]\nadjacency = [[0, 1], [1, 0]]\n'
                    '[agent]\nclass = "mylaws.consensus:EventConsensus"\n[agent.params]\nc0 = 0.01\nalpha = 0.5\n')
    sc = load_scenario(path, ["agent.params.alpha=0.9"])                # --set reaches the params
    assert sc.agent_params == {"c0": 0.01, "alpha": 0.9}


def test_overrides_into_params_leave_the_data_alone():
    data = minimal(**{"class": "a:B", "params": {"alpha": 0.5}})
    changed = apply_overrides(data, ["agent.params.alpha=0.9", "agent.params.beta.x=1"])
    assert changed["agent"]["params"] == {"alpha": 0.9, "beta": {"x": 1}}
    assert data["agent"]["params"] == {"alpha": 0.5}
