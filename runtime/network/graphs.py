"""Communication graphs for large swarms, with the leader links pinned.

The adjacency generators live in the maths room (``zenform.agents.graphs``; a scenario file
reaches them as ``[graph] type = "ring" | ...``); this module adds leader links for code
that builds scenarios by hand (``bench/scale.py``). Every function returns
``(adjacency, leader)``: ``adjacency`` an (n, n) float64 array with ``a_ij = 1`` when
follower i hears follower j (zero diagonal), ``leader`` an (n,) float64 array of leader
weights ``b_i``. The leader links are chosen so that the graph contains a spanning tree
rooted at the leader (what ``load_scenario`` requires): ``leader_every`` followers get a
link, plus the first follower of every part the leader would not reach. Put them into a
scenario dict with ``swarm_data(base, n, adjacency, leader)``.

- ``ring(n, k_nearest)``: follower i hears i +- 1 .. i +- k_nearest (mod n), symmetric.
- ``random_geometric(n, radius, seed)``: n points uniform in the unit square; i and j hear
  each other when they are closer than ``radius`` (symmetric).
- ``k_nearest(n, k, seed)``: n points uniform in the unit square; i hears its k nearest
  points (directed: j may not hear i).
"""

from __future__ import annotations

import numpy as np

from zenform.agents import graphs as _g


def _pin_leader(adj: np.ndarray, leader: np.ndarray) -> np.ndarray:
    """Add leader links (weight 1) until every follower is reached from the leader along
    ``j -> i`` (i hears j) edges; the lowest unreached index gets the next link."""
    while True:
        reached = _g.reached_from(adj, np.flatnonzero(leader > 0))
        if reached.all():
            return leader
        leader[int(np.flatnonzero(~reached)[0])] = 1.0


def _leader(n: int, leader_every: int | None) -> np.ndarray:
    b = np.zeros(n, dtype=np.float64)
    if n:
        b[:: max(1, int(leader_every or n))] = 1.0
    return b


def ring(n: int, k_nearest: int = 1, *, leader_every: int | None = None):
    """A symmetric ring lattice: follower i hears the ``k_nearest`` followers on each side."""
    adj = _g.ring(n, k_nearest)
    return adj, _pin_leader(adj, _leader(adj.shape[0], leader_every))


def random_geometric(n: int, radius: float, seed: int = 0, *, leader_every: int | None = None):
    """A random geometric graph on n points uniform in the unit square (seeded): i and j
    hear each other when their distance is below ``radius``."""
    adj = _g.random_geometric(n, radius, seed)
    return adj, _pin_leader(adj, _leader(adj.shape[0], leader_every))


def k_nearest(n: int, k: int, seed: int = 0, *, leader_every: int | None = None):
    """Each of n points uniform in the unit square (seeded) hears its ``k`` nearest others."""
    adj = _g.k_nearest(n, k, seed)
    return adj, _pin_leader(adj, _leader(adj.shape[0], leader_every))


GRAPHS = {"ring": ring, "random_geometric": random_geometric, "k_nearest": k_nearest}


def swarm_data(base: dict, n: int, adjacency, leader, *, radius: float = 0.5,
               spacing: float | None = None) -> dict:
    """A copy of scenario dict ``base`` (e.g. ``tomllib`` of ``scenarios/paper.toml``) for
    n followers: the graph, a rotating polygon of n phases (``radius``), followers at rest
    on a circle of radius ``spacing`` (default ``2 * radius``). Build it with
    ``zenform.agents.scenario.scenario_from_dict``."""
    import copy
    import math

    data = copy.deepcopy(base)
    data["graph"] = {"adjacency": np.asarray(adjacency).tolist(), "leader": np.asarray(leader).tolist()}
    form = data.setdefault("formation", {})
    form["shape"] = "rotating_polygon"
    form["radius"] = float(radius)
    form["phases_deg"] = [360.0 * i / n for i in range(n)]
    r0 = 2.0 * radius if spacing is None else float(spacing)
    fol = data.setdefault("followers", {})
    fol["positions"] = [[r0 * math.cos(2 * math.pi * i / n), r0 * math.sin(2 * math.pi * i / n), 0.0]
                        for i in range(n)]
    fol["velocities"] = [[0.0, 0.0, 0.0] for _ in range(n)]
    data["name"] = f"{data.get('name', 'swarm')}-n{n}"
    return data
