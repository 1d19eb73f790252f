"""The ``[graph]`` table: a written-out adjacency matrix or a generated graph, and the
leader links, validated against Assumption 2 (a spanning tree rooted at the leader).

Either ``adjacency = [[...]]`` with one leader weight per follower, or ``type = "ring" |
"k_nearest" | "random_geometric" | "complete"`` with ``n`` and the indices of the followers
that hear the leader; never both. ``leader`` is optional for a plug-in law, and without it
every ``b_i`` is 0. Every key: docs/scenarios.md, "Scenario files".
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from zenform.agents import graphs

if TYPE_CHECKING:
    from zenform.agents.scenario.reader import _Reader

#: what a form of the table reads: (adjacency, leader weights, whether both are usable)
Read = tuple[np.ndarray | None, np.ndarray | None, bool]

#: the generators build dense (n, n) matrices: a bound that keeps them to ~130 MB
MAX_N = 4096
GENERATED_KEYS = ("n", "k", "radius", "seed", "directed")
#: type -> the keys it uses, besides n
USES: dict[str, tuple[str, ...]] = {"ring": ("k", "directed"), "k_nearest": ("k", "seed"),
        "random_geometric": ("radius", "seed"), "complete": ()}


def read_graph(r: _Reader, leader_required: bool) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``(adjacency, leader_weights)`` from the ``[graph]`` table (None where unusable)."""
    read: Callable[[_Reader, bool], Read] = _generated if r.given("graph", "type") else _written
    adjacency, leader, ok = read(r, leader_required)
    if adjacency is None:
        return None, leader
    if leader is None:          # optional and absent, or already reported
        return adjacency, np.zeros(adjacency.shape[0])
    if ok:
        _check_leader_reach(r, adjacency, leader)
    return adjacency, leader


def _written(r: _Reader, leader_required: bool) -> Read:
    """The adjacency matrix and leader weights written out: (adjacency, leader, ok)."""
    r.not_used("graph", GENERATED_KEYS, "without graph.type (a generated graph)")
    adjacency = r.require("graph", "adjacency", "required (or a generated graph: graph.type = "
                                                "ring, k_nearest, random_geometric or complete)")
    leader = r.require("graph", "leader") if leader_required else r.get("graph", "leader")
    if adjacency is None:
        return None, leader, False
    n = adjacency.shape[0]
    ok = True
    if adjacency.shape != (n, n):
        r.bad("graph.adjacency", adjacency.tolist(), f"must be square, is {adjacency.shape[0]}x{adjacency.shape[1]}")
        ok = False
    elif np.any(adjacency < 0):
        r.bad("graph.adjacency", adjacency.tolist(), "weights must be non-negative")
        ok = False
    elif np.any(np.diag(adjacency) != 0):
        r.bad("graph.adjacency", adjacency.tolist(), "the diagonal must be zero (no self-loops)")
        ok = False
    if leader is not None and leader.shape != (n,):
        r.bad("graph.leader", leader.tolist(), f"must have one weight per follower ({n})")
        ok = False
    elif leader is not None and np.any(leader < 0):
        r.bad("graph.leader", leader.tolist(), "weights must be non-negative")
        ok = False
    return adjacency, leader, ok


def _check_leader_reach(r: _Reader, adjacency: np.ndarray, leader: np.ndarray) -> None:
    """Every follower has a neighbour or the leader (d_i + b_i > 0), and the leader reaches
    every follower along the edges j -> i (Assumption 2)."""
    degree = adjacency.sum(axis=1) + leader
    for i in np.flatnonzero(degree <= 0):
        r.bad(f"graph.adjacency[{i}]", adjacency[i].tolist(),
              f"follower {i} has no neighbour and no leader link (d_i + b_i = 0)")
    reached = graphs.reached_from(adjacency, np.flatnonzero(leader > 0))
    cut = np.flatnonzero(~reached).tolist()
    if cut and not np.any(degree <= 0):
        r.bad("graph", {"unreached": cut},
              f"followers {cut} receive no information from the leader (Assumption 2: "
              "the graph must contain a spanning tree rooted at the leader)")


def _generated(r: _Reader, leader_required: bool) -> Read:
    """A generated graph: (adjacency, leader weights from the listed indices, ok)."""
    kind = r.choice("graph", "type", tuple(graphs.GENERATORS))
    if r.given("graph", "adjacency"):
        r.bad("graph.adjacency", r.table("graph")["adjacency"],
              "give either graph.type (a generated graph) or graph.adjacency, not both")
    n = r.require("graph", "n", "required with graph.type (the number of followers)")
    if n is not None and n > MAX_N:
        r.bad("graph.n", n, f"must be at most {MAX_N} (the generators build dense n x n matrices)")
        n = None
    if kind is None:
        return None, None, False
    r.not_used("graph", [k for k in GENERATED_KEYS[1:] if k not in USES[kind]], f'by type = "{kind}"')
    args = _generator_args(r, kind, n)
    leader = _leader_indices(r, n, leader_required)
    if n is None or args is None:
        return None, leader, False
    generate = cast(Callable[..., np.ndarray], graphs.GENERATORS[kind])
    adjacency = generate(n, **args)
    if kind == "random_geometric":
        parts = graphs.components(adjacency)
        if len(parts) > 1:
            apart = [p for p in parts if 0 not in p][0]
            r.bad("graph.radius", args["radius"],
                  f"the random geometric graph (n = {n}, seed = {args['seed']}) is disconnected: "
                  f"{len(parts)} components (followers {apart[:6]}{'...' if len(apart) > 6 else ''} "
                  "cut off from follower 0); raise graph.radius or choose another graph.seed")
            return None, leader, False
    return adjacency, leader, leader is not None


def _generator_args(r: _Reader, kind: str, n: int | None) -> dict[str, Any] | None:
    """The keyword arguments of the ``kind`` generator, validated (None when unusable)."""
    if kind == "complete":
        return {}
    if kind == "random_geometric":
        radius = r.require("graph", "radius", 'required for type = "random_geometric" (in the unit square)')
        seed = r.get("graph", "seed")
        return None if radius is None or seed is None else {"radius": radius, "seed": seed}
    if kind == "k_nearest" and not r.given("graph", "k"):
        r.bad("graph.k", None, 'required for type = "k_nearest" (each follower hears its k nearest)')
        return None
    k = r.get("graph", "k")
    extra = r.get("graph", "directed" if kind == "ring" else "seed")
    if k is None or extra is None or n is None:
        return None
    if kind == "ring" and not extra:
        top, what = n // 2, f"n // 2 = {n // 2}: k neighbours on each side of a symmetric ring"
    else:
        top, what = n - 1, f"n - 1 = {n - 1}"
    if k > top:
        r.bad("graph.k", k, f"must be at most {what} (n = {n})")
        return None
    return {"k": k, "directed": extra} if kind == "ring" else {"k": k, "seed": extra}


def _leader_indices(r: _Reader, n: int | None, leader_required: bool) -> np.ndarray | None:
    """Leader weights from ``graph.leader = [i, ...]`` (indices of followers hearing it)."""
    if not r.given("graph", "leader"):
        if leader_required:
            r.bad("graph.leader", None, "required: the followers that hear the leader, as indices (e.g. [0])")
        return None
    raw = r.table("graph")["leader"]
    if r.get("graph", "leader") is None:
        return None
    top = f"0..{n - 1}" if n is not None else "of followers"
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in raw) or len(set(raw)) != len(raw):
        r.bad("graph.leader", raw, f"with graph.type, lists the followers that hear the leader: "
                                   f"distinct whole numbers {top}")
        return None
    if n is None:
        return None
    outside = [v for v in raw if not 0 <= v < n]
    if outside:
        r.bad("graph.leader", raw, f"indices {outside} are not followers ({top})")
        return None
    weights = np.zeros(n)
    weights[raw] = 1.0
    return weights
