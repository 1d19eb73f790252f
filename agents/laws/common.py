"""What the example laws share: reading ``[agent.params]``, initial values, graph checks."""

from __future__ import annotations

import numpy as np

from zenform.agents.contract import agent_params_for
from zenform.agents.errors import Problem, ScenarioError


def read_params(scenario, defaults: dict, law: str) -> dict:
    """``[agent.params]`` over ``defaults``; an unknown key or a non-number is a ScenarioError."""
    given = agent_params_for(scenario)
    problems = [Problem(f"agent.params.{k}", v, f"not a parameter of {law} "
                        f"(known: {', '.join(sorted(defaults))})") for k, v in given.items() if k not in defaults]
    out = dict(defaults)
    for k, v in given.items():
        if k in defaults and defaults[k] is not None and not isinstance(defaults[k], list):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                problems.append(Problem(f"agent.params.{k}", v, "must be a finite number >= 0"))
                continue
        out[k] = v
    if problems:
        raise ScenarioError(problems, source=law)
    return out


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
