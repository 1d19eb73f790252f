"""Scenarios without hand-written matrices: ``[graph] type = ...`` and ``[followers] layout``."""

import copy
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from zenform.agents import graphs, layouts
from zenform.agents.errors import ScenarioError
from zenform.agents.scenario import load_scenario, scenario_from_dict

RING8 = Path(__file__).resolve().parents[2] / "scenarios" / "ring8.toml"


@pytest.fixture
def paper(paper_path):
    return tomllib.loads(paper_path.read_text())


def swarm(paper, graph: dict, followers: dict | None = None) -> dict:
    """The paper scenario on another graph: phases from n, followers from a layout."""
    data = copy.deepcopy(paper)
    data["graph"] = graph
    data["formation"].pop("phases_deg")
    data["followers"] = {"layout": "circle", "scale": 1.5} if followers is None else followers
    return data


def problems(data):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    return {p.key: p.reason for p in info.value.problems}


@pytest.mark.parametrize("graph, expect", [
    ({"type": "ring", "n": 6, "leader": [0]}, lambda: graphs.ring(6, 1)),
    ({"type": "ring", "n": 6, "k": 2, "directed": True, "leader": [0]}, lambda: graphs.ring(6, 2, directed=True)),
    ({"type": "k_nearest", "n": 10, "k": 4, "seed": 3, "leader": [0, 5]}, lambda: graphs.k_nearest(10, 4, 3)),
    ({"type": "random_geometric", "n": 12, "radius": 0.6, "seed": 1, "leader": [2]},
     lambda: graphs.random_geometric(12, 0.6, 1)),
    ({"type": "complete", "n": 5, "leader": [4]}, lambda: graphs.complete(5)),
])
def test_generated_graph_loads(paper, graph, expect):
    sc = scenario_from_dict(swarm(paper, graph))
    n = graph["n"]
    assert sc.n_followers == n and sc.followers.positions.shape == (n, 3)
    assert np.array_equal(sc.adjacency, expect())
    assert np.flatnonzero(sc.leader_weights).tolist() == graph["leader"]      # indices -> b_i = 1
    assert sc.neighbours(1) == graphs.neighbours(expect(), 1)
    np.testing.assert_allclose(np.rad2deg(sc.formation.phases), np.arange(n) * 360.0 / n)


def test_resolved_keeps_the_generator_and_reloads_to_the_same_scenario(paper):
    sc = scenario_from_dict(swarm(paper, {"type": "k_nearest", "n": 9, "k": 3, "leader": [0, 1, 2]},
                                  {"layout": "random", "scale": 2.0, "seed": 4}))
    res = json.loads(json.dumps(sc.resolved))                  # what a manifest keeps
    assert res["graph"] == {"type": "k_nearest", "n": 9, "k": 3, "seed": 0, "leader": [0, 1, 2]}
    layout = {k: res["followers"][k] for k in ("layout", "scale", "seed")}
    assert layout == {"layout": "random", "scale": 2.0, "seed": 4}
    again = scenario_from_dict(res)
    assert np.array_equal(again.adjacency, sc.adjacency)
    assert np.array_equal(again.followers.positions, sc.followers.positions)
    assert again.resolved == res


def test_written_scenarios_resolve_as_before(paper_path):
    sc = load_scenario(paper_path)
    assert set(sc.resolved["graph"]) == {"adjacency", "leader"}
    assert not {"layout", "scale", "seed"} & set(sc.resolved["followers"])
    assert sc.resolved["compare_with_paper"] is True and sc.compare_with_paper
    assert load_scenario(paper_path.parent / "ring6.toml").compare_with_paper is False


def test_ring8_example(paper_path):
    sc = load_scenario(RING8)
    assert sc.n_followers == 8 and np.array_equal(sc.adjacency, graphs.ring(8, 1))
    assert np.flatnonzero(sc.leader_weights).tolist() == [0, 4]
    np.testing.assert_allclose(np.linalg.norm(sc.followers.positions, axis=1), 1.5)
    assert not sc.followers.velocities.any() and sc.plain


def test_fault_links_checked_against_the_generated_graph(paper):
    data = swarm(paper, {"type": "ring", "n": 6, "directed": True, "leader": [0]})
    data["faults"] = {"links": [{"from": 0, "to": 1, "loss": 0.5}]}        # 1 hears 0: a link
    assert scenario_from_dict(data).faults.link(0, 1).loss == 0.5
    data["faults"] = {"links": [{"from": 1, "to": 0, "loss": 0.5}]}        # 0 does not hear 1
    assert "no such link" in problems(data)["faults.links[0]"]


@pytest.mark.parametrize("graph, key, words", [
    ({"type": "ring", "n": 1, "leader": [0]}, "graph.n", "must be >= 2"),
    ({"type": "ring", "n": 9000, "leader": [0]}, "graph.n", "at most 4096"),
    ({"type": "ring", "leader": [0]}, "graph.n", "required with graph.type"),
    ({"type": "rnig", "n": 6, "leader": [0]}, "graph.type", "did you mean 'ring'"),
    ({"type": "ring", "n": 6, "k": 4, "leader": [0]}, "graph.k", "at most n // 2 = 3"),
    ({"type": "ring", "n": 6, "k": 6, "directed": True, "leader": [0]}, "graph.k", "at most n - 1 = 5"),
    ({"type": "ring", "n": 6, "k": 0, "leader": [0]}, "graph.k", "must be >= 1"),
    ({"type": "k_nearest", "n": 6, "leader": [0]}, "graph.k", "required for type = \"k_nearest\""),
    ({"type": "k_nearest", "n": 6, "k": 6, "leader": [0]}, "graph.k", "at most n - 1 = 5"),
    ({"type": "random_geometric", "n": 6, "leader": [0]}, "graph.radius", "required"),
    ({"type": "random_geometric", "n": 20, "radius": 0.05, "leader": [0]}, "graph.radius", "is disconnected"),
    ({"type": "random_geometric", "n": 6, "radius": -1.0, "leader": [0]}, "graph.radius", "positive"),
    ({"type": "ring", "n": 6, "radius": 0.3, "leader": [0]}, "graph.radius", "not used by type = \"ring\""),
    ({"type": "complete", "n": 6, "seed": 2, "leader": [0]}, "graph.seed", "not used by type = \"complete\""),
    ({"type": "ring", "n": 6, "leader": [0], "adjacency": [[0, 1], [1, 0]]}, "graph.adjacency", "not both"),
    ({"type": "ring", "n": 6}, "graph.leader", "required"),
    ({"type": "ring", "n": 6, "leader": [0, 0]}, "graph.leader", "distinct whole numbers 0..5"),
    ({"type": "ring", "n": 6, "leader": [0.5]}, "graph.leader", "distinct whole numbers"),
    ({"type": "ring", "n": 6, "leader": [6]}, "graph.leader", "[6] are not followers"),
    # each of 6 points hears only its nearest (seed 0): from the leader at 0 the information
    # reaches 1 and 5 only, never 2, 3, 4 (Assumption 2 fails)
    ({"type": "k_nearest", "n": 6, "k": 1, "leader": [0]}, "graph", "receive no information from the leader"),
])
def test_generated_graph_errors_name_the_key(paper, graph, key, words):
    found = problems(swarm(paper, graph))
    assert key in found, found
    assert words in found[key]


def test_generator_keys_without_type(paper):
    paper["graph"]["k"] = 2
    assert "not used without graph.type" in problems(paper)["graph.k"]


def test_missing_graph_mentions_both_forms(paper):
    del paper["graph"]
    assert "graph.type" in problems(paper)["graph.adjacency"]


# ----------------------------------------------------------------------------- layouts

@pytest.mark.parametrize("n", [1, 4, 7, 9])
def test_layout_shapes(n):
    for name, make in layouts.LAYOUTS.items():
        p = make(n, 2.0)
        assert p.shape == (n, 3) and not p[:, 2].any(), name
        assert len({tuple(r) for r in p.round(9)}) == n, name          # distinct positions


def test_circle_grid_random_geometry():
    np.testing.assert_allclose(np.linalg.norm(layouts.circle(6, 1.5), axis=1), 1.5)
    g = layouts.grid(6, 0.5)                          # 3 columns, 2 rows, centred
    np.testing.assert_allclose(sorted(set(g[:, 0].round(9))), [-0.5, 0.0, 0.5])
    np.testing.assert_allclose(sorted(set(g[:, 1].round(9))), [-0.25, 0.25])
    np.testing.assert_allclose(g.mean(axis=0)[:2], [0.0, 0.0])
    r = layouts.random(50, 3.0, seed=1)
    assert np.abs(r[:, :2]).max() <= 3.0
    assert np.array_equal(r, layouts.random(50, 3.0, seed=1)) and not np.array_equal(r, layouts.random(50, 3.0, 2))


def test_layout_in_a_scenario(paper):
    data = swarm(paper, {"type": "ring", "n": 5, "leader": [0]}, {"layout": "grid", "scale": 0.8,
                                                                  "velocities": [[0.1, 0, 0]] * 5})
    sc = scenario_from_dict(data)
    np.testing.assert_allclose(sc.followers.positions, layouts.grid(5, 0.8))
    np.testing.assert_allclose(sc.followers.velocities[:, 0], 0.1)             # given velocities kept
    data["followers"]["position_scale"] = 2.0                                   # the distance study still scales
    np.testing.assert_allclose(scenario_from_dict(data).followers.positions, 2.0 * layouts.grid(5, 0.8))


@pytest.mark.parametrize("followers, key, words", [
    ({"layout": "cricle"}, "followers.layout", "did you mean 'circle'"),
    ({"layout": "circle", "positions": [[0, 0, 0]] * 6}, "followers.positions", "not both"),
    ({"layout": "circle", "seed": 2}, "followers.seed", "not used by layout = \"circle\""),
    ({"layout": "random", "scale": 0.0}, "followers.scale", "positive"),
    ({"layout": "random", "seed": -1}, "followers.seed", ">= 0"),
    ({"positions": [[0, 0, 0]] * 6, "scale": 2.0}, "followers.scale", "not used without followers.layout"),
    ({"velocities": [[0, 0, 0]] * 6}, "followers.positions", "followers.layout"),
])
def test_layout_errors_name_the_key(paper, followers, key, words):
    found = problems(swarm(paper, {"type": "ring", "n": 6, "leader": [0]}, followers))
    assert key in found, found
    assert words in found[key]
