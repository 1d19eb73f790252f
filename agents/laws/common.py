"""What the example laws share: reading their declared ``[agent.params]``, initial values, graph checks."""

from __future__ import annotations

import numpy as np

from zenform.agents.contract import agent_params_for
from zenform.agents.errors import Problem, ScenarioError
from zenform.agents.law_params import read_params


def params_of(scenario, law):
    """``[agent.params]`` as ``law``'s declared ``Params`` (``law_params.read_params``: an unknown
    key, a wrong type or a value out of range is a ScenarioError)."""
    return read_params(law.Params, agent_params_for(scenario), law.__name__)


def initial_values(scenario, value, dim: int, key: str, law: str, *, stream: int = 0,
                   spread: float = 1.0) -> np.ndarray:
    """(N, dim): ``value`` as given in ``[agent.params]`` (a list of N rows), or, when absent,
    uniform in [-spread, spread] from the scenario's seed (``stream`` tells the draws of
    different quantities apart): the same array in every agent."""
    n = scenario.n_followers
    if dim < 1 or dim != int(dim):
        raise ScenarioError([Problem("agent.params.dim", dim, "must be an integer >= 1")], source=law)
    if value is None:
        seq = np.random.SeedSequence(scenario.seed, spawn_key=(stream,))
        return np.random.default_rng(seq).uniform(-spread, spread, (n, int(dim)))
    try:
        arr = np.asarray(value, dtype=float).reshape(n, dim)
    except (TypeError, ValueError):
        raise ScenarioError([Problem(f"agent.params.{key}", value,
                                     f"must be {n} rows of {dim} number(s)")], source=law) from None
    return arr


def require_undirected(scenario, law: str) -> np.ndarray:
    """The (N, N) adjacency, which must be symmetric: average consensus needs 1'L = 0."""
    a = np.asarray(scenario.adjacency, dtype=float)
    if not np.array_equal(a, a.T):
        raise ScenarioError([Problem("graph.adjacency", a.tolist(),
                                     f"{law} needs an undirected graph (a symmetric adjacency)")], source=law)
    return a
