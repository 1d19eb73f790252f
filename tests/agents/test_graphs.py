"""Graph generators and adjacency helpers (agents/graphs.py), and the leader links of a swarm built in code."""

import numpy as np
import pytest

from zenform.agents import graphs


def _well_formed(adj: np.ndarray, n: int) -> None:
    assert adj.shape == (n, n) and adj.dtype == np.float64
    assert not np.diag(adj).any()
    assert set(np.unique(adj)) <= {0.0, 1.0}


@pytest.mark.parametrize("n, k", [(2, 1), (5, 1), (8, 2), (9, 4)])
def test_symmetric_ring(n, k):
    adj = graphs.ring(n, k)
    _well_formed(adj, n)
    assert np.array_equal(adj, adj.T)
    assert (adj.sum(axis=1) == min(2 * k, n - 1)).all()
    assert adj[0, 1] == adj[0, n - 1] == 1.0


def test_directed_ring_hears_the_k_before():
    adj = graphs.ring(6, 2, directed=True)
    _well_formed(adj, 6)
    assert graphs.neighbours(adj, 0) == (4, 5) and graphs.neighbours(adj, 3) == (1, 2)
    assert (adj.sum(axis=1) == 2).all() and not np.array_equal(adj, adj.T)


def test_ring_past_half_saturates_to_complete():
    assert np.array_equal(graphs.ring(5, 4), graphs.complete(5))


def test_complete():
    adj = graphs.complete(4)
    _well_formed(adj, 4)
    assert adj.sum() == 12


def test_k_nearest_is_directed_with_k_each():
    adj = graphs.k_nearest(30, 3, seed=1)
    _well_formed(adj, 30)
    assert (adj.sum(axis=1) == 3).all()
    assert not np.array_equal(adj, adj.T)        # 30 random points: some j not among i's nearest


def test_k_nearest_are_the_nearest():
    n, k, seed = 12, 2, 5
    pts = graphs.unit_square_points(n, seed)
    adj = graphs.k_nearest(n, k, seed)
    for i in range(n):
        d = np.linalg.norm(pts - pts[i], axis=1)
        d[i] = np.inf
        assert set(graphs.neighbours(adj, i)) == set(np.argsort(d)[:k].tolist())


def test_random_geometric_is_the_distance_rule():
    n, radius, seed = 25, 0.3, 7
    pts = graphs.unit_square_points(n, seed)
    adj = graphs.random_geometric(n, radius, seed)
    _well_formed(adj, n)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    expect = (d < radius) & ~np.eye(n, dtype=bool)
    assert np.array_equal(adj > 0, expect) and np.array_equal(adj, adj.T)


@pytest.mark.parametrize("make", [lambda s: graphs.k_nearest(20, 3, s), lambda s: graphs.random_geometric(20, 0.4, s)])
def test_seeded_generators_are_deterministic(make):
    assert np.array_equal(make(3), make(3))
    assert not np.array_equal(make(3), make(4))


@pytest.mark.parametrize("call", [lambda: graphs.ring(0), lambda: graphs.ring(4, 0), lambda: graphs.k_nearest(4, 4),
                                  lambda: graphs.k_nearest(4, 0), lambda: graphs.random_geometric(4, 0.0),
                                  lambda: graphs.complete(0)])
def test_bad_arguments_raise_value_error(call):
    with pytest.raises(ValueError):
        call()


def test_reached_from_follows_who_hears_whom():
    adj = graphs.ring(5, 1, directed=True)           # i hears i - 1: information flows 0 -> 1 -> 2 ...
    assert graphs.reached_from(adj, [0]).all()
    adj[3, 2] = 0.0                                   # 3 no longer hears 2: 3 and 4 are cut off
    assert graphs.reached_from(adj, [0]).tolist() == [True, True, True, False, False]
    assert graphs.reached_from(adj, [3]).tolist() == [True, True, True, True, True]


def test_components_ignore_direction():
    adj = np.zeros((5, 5))
    adj[1, 0] = adj[3, 4] = 1.0
    assert graphs.components(adj) == [[0, 1], [2], [3, 4]]
    assert graphs.components(graphs.ring(6, 1, directed=True)) == [list(range(6))]


def test_neighbours_listeners_links_agree():
    adj = graphs.k_nearest(10, 2, seed=0)
    lk = graphs.links(adj)
    assert len(lk) == int(adj.sum())
    for j, i in lk:
        assert j in graphs.neighbours(adj, i) and i in graphs.listeners(adj, j)
        assert j in graphs.linked(adj, i) and i in graphs.linked(adj, j)
    assert sum(len(graphs.neighbours(adj, i)) for i in range(10)) == len(lk)
    loop = np.eye(3)                                  # a self-loop is never a neighbour
    assert graphs.neighbours(loop, 0) == graphs.listeners(loop, 0) == graphs.linked(loop, 0) == ()


@pytest.mark.parametrize("name, call", [("ring", lambda: graphs.with_leader(graphs.ring(20, 2), leader_every=8)),
                                        ("k_nearest", lambda: graphs.with_leader(graphs.k_nearest(30, 2, 1))),
                                        ("random_geometric",
                                         lambda: graphs.with_leader(graphs.random_geometric(40, 0.15, 3)))])
def test_runtime_wrappers_add_leader_links_to_the_same_graphs(name, call):
    adj, b = call()
    expect = {"ring": lambda: graphs.ring(20, 2), "k_nearest": lambda: graphs.k_nearest(30, 2, 1),
              "random_geometric": lambda: graphs.random_geometric(40, 0.15, 3)}[name]()
    assert np.array_equal(adj, expect)
    assert graphs.reached_from(adj, np.flatnonzero(b > 0)).all()      # pinned: the leader reaches all
    assert sorted(graphs.SWARM_GRAPHS) == ["k_nearest", "random_geometric", "ring"]
