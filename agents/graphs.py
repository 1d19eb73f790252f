"""Communication graphs: generators and the few questions asked of an adjacency matrix.

The convention everywhere in zenform: ``adjacency`` is an (n, n) float64 array with
``a_ij > 0`` when follower i hears follower j (a directed edge j -> i) and a zero diagonal.
The leader weights ``b_i > 0`` mark the followers that hear the leader (Section 2, the
matrices A and B). ``GENERATORS`` are the ``[graph] type`` of a scenario (``ring``,
``k_nearest``, ``random_geometric``, ``complete``), all pure and seeded.
docs/scenarios.md, "Scenario files".
"""

from __future__ import annotations

import copy
import math

import numpy as np


def _check_n(n: int) -> int:
    n = int(n)
    if n < 1:
        raise ValueError(f"n = {n}: a graph needs at least one follower")
    return n


def ring(n: int, k: int = 1, *, directed: bool = False) -> np.ndarray:
    """A ring lattice: follower i hears the ``k`` followers on each side (``directed``: the
    ``k`` before it, i - 1 .. i - k). A ``k`` past half the ring saturates (complete)."""
    n = _check_n(n)
    k = int(k)
    if k < 1:
        raise ValueError(f"k = {k}: at least 1")
    adj = np.zeros((n, n), dtype=np.float64)
    for i in range(n):
        for d in range(1, k + 1):
            for j in (((i - d) % n,) if directed else ((i + d) % n, (i - d) % n)):
                if j != i:
                    adj[i, j] = 1.0
    return adj


def unit_square_points(n: int, seed: int) -> np.ndarray:
    """(n, 2) points uniform in the unit square, from ``default_rng(seed)``."""
    return np.random.default_rng(seed).random((n, 2))


def _distances(p: np.ndarray) -> np.ndarray:
    d = np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(axis=-1))
    np.fill_diagonal(d, np.inf)
    return d


def random_geometric(n: int, radius: float, seed: int = 0) -> np.ndarray:
    """A random geometric graph on n points uniform in the unit square (seeded): i and j
    hear each other when their distance is below ``radius``."""
    n = _check_n(n)
    if not radius > 0:
        raise ValueError(f"radius = {radius}: must be > 0")
    return (_distances(unit_square_points(n, seed)) < float(radius)).astype(np.float64)


def k_nearest(n: int, k: int, seed: int = 0) -> np.ndarray:
    """Each of n points uniform in the unit square (seeded) hears its ``k`` nearest others
    (ties broken by index)."""
    n = _check_n(n)
    k = int(k)
    if not 1 <= k <= n - 1:
        raise ValueError(f"k = {k}: between 1 and n - 1 = {n - 1}")
    d = _distances(unit_square_points(n, seed))
    adj = np.zeros((n, n), dtype=np.float64)
    nearest = np.argsort(d, axis=1, kind="stable")[:, :k]
    adj[np.repeat(np.arange(n), k), nearest.ravel()] = 1.0
    return adj


def complete(n: int) -> np.ndarray:
    """Every follower hears every other one."""
    n = _check_n(n)
    return np.ones((n, n), dtype=np.float64) - np.eye(n)


GENERATORS = {"ring": ring, "k_nearest": k_nearest, "random_geometric": random_geometric,
              "complete": complete}


# ----------------------------------------------------------------------------- questions

def neighbours(adjacency: np.ndarray, i: int) -> tuple[int, ...]:
    """The followers that follower ``i`` hears (row i, ``a_ij > 0``, j != i), in index order."""
    return tuple(int(j) for j in np.flatnonzero(np.asarray(adjacency)[i] > 0) if j != i)


def listeners(adjacency: np.ndarray, j: int) -> tuple[int, ...]:
    """The followers that hear follower ``j`` (column j, ``a_ij > 0``, i != j), in index order."""
    return tuple(int(i) for i in np.flatnonzero(np.asarray(adjacency)[:, j] > 0) if i != j)


def linked(adjacency: np.ndarray, i: int) -> tuple[int, ...]:
    """The followers that ``i`` hears or that hear ``i`` (direction ignored), in index order."""
    a = np.asarray(adjacency) > 0
    return tuple(int(j) for j in np.flatnonzero(a[i] | a[:, i]) if j != i)


def links(adjacency: np.ndarray) -> list[tuple[int, int]]:
    """Directed links ``(sender j, receiver i)`` for every ``a_ij > 0``, ``i != j``, row by row."""
    a = np.asarray(adjacency)
    return [(int(j), int(i)) for i in range(a.shape[0]) for j in range(a.shape[1])
            if i != j and a[i, j] > 0]


def reached_from(adjacency: np.ndarray, sources) -> np.ndarray:
    """(n,) bool: the followers that information from ``sources`` reaches along the edges
    ``j -> i`` (i hears j); the sources themselves included."""
    hears = np.asarray(adjacency) > 0
    reached = np.zeros(hears.shape[0], dtype=bool)
    frontier = [int(s) for s in sources]
    reached[frontier] = True
    while frontier:
        j = frontier.pop()
        for i in np.flatnonzero(hears[:, j] & ~reached):
            reached[i] = True
            frontier.append(int(i))
    return reached


def components(adjacency: np.ndarray) -> list[list[int]]:
    """The weakly connected components (edge direction ignored), each sorted, in order of
    their smallest member."""
    a = np.asarray(adjacency) > 0
    both = a | a.T
    left = np.ones(a.shape[0], dtype=bool)
    out = []
    while left.any():
        part = reached_from(both, [int(np.flatnonzero(left)[0])])
        out.append(np.flatnonzero(part).tolist())
        left &= ~part
    return out


def spanning_root(adjacency: np.ndarray) -> int | None:
    """A follower whose information reaches every follower along the edges ``j -> i`` (the
    root of a directed spanning tree; for an undirected graph, any follower of a connected
    one), or None when there is none. The last follower a depth-first search finishes lies
    in a source component, so it is a root whenever one exists (Kosaraju's first pass)."""
    hears = np.asarray(adjacency) > 0
    n = hears.shape[0]
    if n == 0:
        return None
    tells = [np.flatnonzero(hears[:, j]).tolist() for j in range(n)]     # j -> the followers hearing j
    seen = np.zeros(n, dtype=bool)
    last = 0
    for start in range(n):
        if seen[start]:
            continue
        seen[start] = True
        stack = [(start, iter(tells[start]))]
        while stack:
            j, rest = stack[-1]
            nxt = next((i for i in rest if not seen[i]), None)
            if nxt is None:
                stack.pop()
                last = j                    # finished; the last one of all is returned
            else:
                seen[nxt] = True
                stack.append((nxt, iter(tells[nxt])))
    return last if reached_from(adjacency, [last]).all() else None


# ----------------------------------------------------------------------------- swarms built in code

#: the generators a swarm built in code takes its graph from (``bench/scale.py --graph``)
SWARM_GRAPHS = ("ring", "random_geometric", "k_nearest")


def with_leader(adjacency: np.ndarray, leader_every: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(adjacency, leader)``: the leader weights ``b_i`` (weight 1) chosen so that the
    graph holds a spanning tree rooted at the leader (what ``load_scenario`` requires):
    every ``leader_every``-th follower (default: follower 0), then the lowest follower the
    leader does not reach yet along ``j -> i`` edges, until it reaches every one."""
    n = np.asarray(adjacency).shape[0]
    leader = np.zeros(n, dtype=np.float64)
    if n:
        leader[:: max(1, int(leader_every or n))] = 1.0
    while True:
        reached = reached_from(adjacency, np.flatnonzero(leader > 0))
        if reached.all():
            return adjacency, leader
        leader[int(np.flatnonzero(~reached)[0])] = 1.0


def swarm_data(base: dict, n: int, adjacency, leader, *, radius: float = 0.5,
               spacing: float | None = None) -> dict:
    """A copy of scenario dict ``base`` (e.g. ``tomllib`` of ``scenarios/paper.toml``) for
    n followers: the graph, a rotating polygon of n phases (``radius``), followers at rest
    on a circle of radius ``spacing`` (default ``2 * radius``). Build it with
    ``zenform.agents.scenario.scenario_from_dict``."""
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
