"""Scenario validation: every problem reported at once, naming the key and why."""

import tomllib

import numpy as np
import pytest

from zenform.agents.errors import ScenarioError
from zenform.agents.scenario import load_scenario, parse_override, scenario_from_dict


@pytest.fixture
def paper(paper_path):
    return tomllib.loads(paper_path.read_text())


def problems(data):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    return {p.key: p.reason for p in info.value.problems}


def test_paper_scenario_loads(paper_path):
    sc = load_scenario(paper_path)
    assert sc.n_followers == 4 and sc.n_ticks == 30_000
    assert sc.neighbours(0) == (1, 2) and sc.neighbours(3) == (1,)
    np.testing.assert_allclose(sc.controller.k4, [40, 40, 40])     # scalar gain -> diagonal
    np.testing.assert_allclose(np.rad2deg(sc.formation.phases), [0, 90, 180, 270])


def test_gain_may_be_a_vector(paper_path):
    sc = load_scenario(paper_path, ["controller.k7=[10, 11, 12]"])
    np.testing.assert_allclose(sc.controller.k7, [10, 11, 12])


@pytest.mark.parametrize("text, key, value", [
    ('controller.law="finite_time"', ["controller", "law"], "finite_time"),
    ("controller.law=finite_time", ["controller", "law"], "finite_time"),     # not TOML: a string
    ("followers.disturbance_std=[0,0,0]", ["followers", "disturbance_std"], [0, 0, 0]),
    ("time.duration=2", ["time", "duration"], 2),
    ("time.adaptive=true", ["time", "adaptive"], True),
])
def test_override_parsing(text, key, value):
    assert parse_override(text) == (key, value)


def test_every_problem_at_once(paper):
    paper["controller"].update(p=1.5, q=0.9, k4=-1.0, lwa="x")
    paper["time"]["tick"] = 0.0
    found = problems(paper)
    assert "must lie in (0, 1)" in found["controller.p"]
    assert "must be > 1" in found["controller.q"]
    assert "positive" in found["controller.k4"]
    assert "positive" in found["time.tick"]
    assert "did you mean 'controller.law'" in found["controller.lwa"]


def test_unknown_section_did_you_mean(paper):
    paper["trigerr"] = {"eps_x": 0.1}
    assert "did you mean 'trigger'" in problems(paper)["trigerr"]


def test_non_square_adjacency(paper):
    paper["graph"]["adjacency"] = [[0, 1, 1], [1, 0, 0], [1, 0, 0], [0, 1, 0]]
    assert "square" in problems(paper)["graph.adjacency"]


def test_wrong_position_shape(paper):
    paper["followers"]["positions"] = [[1, 1, 0], [-1, 1, 0], [-1, -1, 0]]
    assert "one position per follower" in problems(paper)["followers.positions"]
    paper["followers"]["positions"] = [[1, 1], [-1, 1], [-1, -1], [1, -1]]
    assert "3 columns" in problems(paper)["followers.positions"]


def test_follower_without_neighbour_or_leader(paper):
    paper["graph"]["adjacency"] = [[0, 1, 1, 0], [1, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0]]
    found = problems(paper)
    assert "no neighbour and no leader link" in found["graph.adjacency[3]"]


def test_leader_disconnected_graph(paper):
    # followers 2 and 3 only hear each other: nothing from the leader reaches them
    paper["graph"]["adjacency"] = [[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]]
    assert "[2, 3]" in problems(paper)["graph"]


def test_duration_not_whole_ticks(paper):
    paper["time"]["duration"] = 1.0005
    paper["time"]["tick"] = 0.001
    assert "whole number of ticks" in problems(paper)["time.duration"]


def test_wrong_types(paper):
    paper["time"]["substeps"] = 10.5
    paper["controller"]["sign"] = "sign"
    paper["trigger"]["eps_x"] = "small"
    found = problems(paper)
    assert "whole number" in found["time.substeps"]
    assert "did you mean 'sgn'" in found["controller.sign"]
    assert "finite number" in found["trigger.eps_x"]


def test_missing_required(paper):
    del paper["followers"]["positions"]
    del paper["leader"]["trajectory"]
    found = problems(paper)
    assert "followers.positions" in found and "leader.trajectory" in found


def test_offsets_shape_and_other_trajectories(paper):
    paper["formation"] = {"shape": "offsets", "offsets": [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]]}
    for traj in ("line", "circle", "spiral"):
        paper["leader"] = {"trajectory": traj, "r": 1.0, "omega": 0.1, "vz": 0.0, "velocity": [0.1, 0, 0]}
        sc = scenario_from_dict(paper)
        assert sc.formation.shape == "offsets" and sc.leader.trajectory == traj


def test_bad_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n[time")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="file"):
        load_scenario(tmp_path / "nope.toml")
