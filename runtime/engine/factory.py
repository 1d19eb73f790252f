"""Which agent class a run constructs, and what every listener knows of it before tick 0.

``agent_factory_for(agent_factory, scenario)`` is the one place that turns the runtime's
``agent_factory`` argument (a callable, ``"module:attr"``, or None) into the callable
``factory(scenario, index) -> agent``: None means the scenario's own law
(``zenform.agents.contract.agent_class_for``: its ``[agent] class``, else the paper's
``FollowerAgent``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

import numpy as np

DEFAULT_FACTORY = "zenform.agents.agent:FollowerAgent"


def resolve_factory(factory: Callable | str) -> Callable:
    """A callable ``factory(scenario, index) -> agent``, given itself or as ``"module:attr"``."""
    if callable(factory):
        return factory
    if not isinstance(factory, str) or ":" not in factory:
        raise ValueError(f"agent factory {factory!r} is neither callable nor 'module:attr'")
    mod, _, attr = factory.partition(":")
    obj = importlib.import_module(mod)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def agent_factory_for(agent_factory: Callable | str | None, scenario) -> Callable:
    """The factory a run uses: ``agent_factory`` resolved, or (None) the scenario's law."""
    if agent_factory is not None:
        return resolve_factory(agent_factory)
    try:
        from zenform.agents import contract
    except ImportError:         # the contract module not there: the paper's law
        return resolve_factory(DEFAULT_FACTORY)
    return contract.checked_agent_class(scenario)     # a bad plug-in fails here, before any spawn


def neighbours_of(agent, scenario, index: int) -> tuple[int, ...]:
    """The followers ``index`` hears, in the order of its held rows."""
    nbrs = getattr(agent, "neighbours", None)
    if nbrs is None:
        nbrs = scenario.neighbours(int(index))
    return tuple(int(j) for j in nbrs)


def listeners_of(scenario, i: int) -> tuple[int, ...]:
    """The followers that hear follower ``i`` (``a_ji > 0``)."""
    from zenform.agents.graphs import listeners

    return listeners(scenario.adjacency, int(i))


def initial_broadcasts(factory: Callable, scenario, indices) -> dict[int, np.ndarray]:
    """The t = 0 broadcasts of ``indices``: known to every listener without a message."""
    return {int(j): np.asarray(factory(scenario, int(j)).initial_broadcast(), dtype=np.float64).ravel()
            for j in indices}


def broadcast_length(factory: Callable, scenario) -> int:
    """B, the law's broadcast length (follower 0's; the contract keeps it the same for all)."""
    if int(scenario.n_followers) == 0:
        return 6
    return int(np.size(factory(scenario, 0).initial_broadcast()))


def held_rows(nbrs, init: dict[int, np.ndarray]) -> np.ndarray:
    """(K, B): the neighbours' initial broadcasts in neighbour order (B = 6 with none)."""
    b = len(init[nbrs[0]]) if nbrs else 6
    held = np.zeros((len(nbrs), b), dtype=np.float64)
    for r, j in enumerate(nbrs):
        held[r] = init[j]
    return held


def warm_up(factory: Callable, scenario, index: int, held: np.ndarray) -> None:
    """Step a throwaway copy of the agent once, so any JIT compilation (numba) happens
    before the agent declares itself ready, not inside the lock-step wait of tick 0."""
    warm = getattr(factory, "warm_up", None)
    if callable(warm):
        warm(scenario, index)
    elif int(scenario.n_ticks) > 0:
        factory(scenario, index).step(0, held.copy())


def warm_kernel_cache(agent_factory, scenario, status: Callable[[str], None] | None = None) -> None:
    """Step a throwaway follower once in this process, so that a JIT-compiled kernel (numba,
    ``cache=True``) is in the on-disk cache before N agents start and load it, instead of
    compiling it N times at once (a fresh clone: ~64 s of start-up with 4 agents on 2 cores).
    The paper's kernel leaves ``jit.warm_marker()`` once compiled, and later runs skip the
    step (0.2 s of every start-up); ``status`` is told only when the step is taken."""
    from zenform.agents import jit
    from zenform.agents.agent import FollowerAgent

    factory = agent_factory_for(agent_factory, scenario)
    if int(scenario.n_followers) == 0:
        return
    paper = factory is FollowerAgent
    if paper and jit.warm_marker().exists():
        return                            # compiled by an earlier run: the agents load it
    if status is not None:
        status("compiling the kernel (once)")
    nbrs = neighbours_of(factory(scenario, 0), scenario, 0)
    warm_up(factory, scenario, 0, held_rows(nbrs, initial_broadcasts(factory, scenario, nbrs)))
    if paper:
        try:
            jit.warm_marker().touch()
        except OSError:                   # a read-only cache: warm up every time, as before
            pass
