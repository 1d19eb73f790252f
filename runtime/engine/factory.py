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
from typing import Any

import numpy as np

from zenform.agents import contract, jit
from zenform.agents.contract import LawInfo


def resolve_factory(factory: Callable | str) -> Callable:
    """A callable ``factory(scenario, index) -> agent``, given itself or as ``"module:attr"``."""
    if callable(factory):
        return factory
    if not isinstance(factory, str) or ":" not in factory:
        raise ValueError(f"agent factory {factory!r} is neither callable nor 'module:attr'")
    mod, _, attr = factory.partition(":")
    obj: Any = importlib.import_module(mod)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def agent_factory_for(agent_factory: Callable | str | None, scenario) -> Callable:
    """The factory a run uses: ``agent_factory`` resolved, or (None) the scenario's law."""
    if agent_factory is not None:
        return resolve_factory(agent_factory)
    return contract.checked_agent_class(scenario)     # a bad plug-in fails here, before any spawn


def law_info(factory: Callable, scenario, agent=None) -> LawInfo:
    """What the runtime needs to know of the law, read once (``contract.LawInfo``): its
    broadcast length B, measured on ``agent`` (one of its followers; default a follower 0
    built for it), and the capabilities it declares. Without followers: B = 0 (nothing is
    broadcast) and the capabilities of ``factory`` itself."""
    if agent is None:
        if int(scenario.n_followers) == 0:
            return LawInfo(0, **contract.capabilities(factory))
        agent = factory(scenario, 0)
    return LawInfo.of(agent)


def broadcast_length(factory: Callable, scenario) -> int:
    """B, the law's broadcast length (follower 0's; the contract keeps it the same for all)."""
    return law_info(factory, scenario).broadcast_length


def neighbours_of(agent, scenario, index: int) -> tuple[int, ...]:
    """The followers ``index`` hears, in the order of its held rows."""
    nbrs = getattr(agent, "neighbours", None)
    if nbrs is None:
        nbrs = scenario.neighbours(int(index))
    return tuple(int(j) for j in nbrs)


def initial_broadcasts(factory: Callable, scenario, indices) -> dict[int, np.ndarray]:
    """The t = 0 broadcasts of ``indices``: known to every listener without a message."""
    return {int(j): np.asarray(factory(scenario, int(j)).initial_broadcast(), dtype=np.float64).ravel()
            for j in indices}


def held_rows(nbrs, init: dict[int, np.ndarray], b: int) -> np.ndarray:
    """(K, B): the neighbours' initial broadcasts in neighbour order (``b``: the law's B)."""
    held = np.zeros((len(nbrs), int(b)), dtype=np.float64)
    for r, j in enumerate(nbrs):
        held[r] = init[j]
    return held


def warm_up(factory: Callable, scenario, index: int, held: np.ndarray) -> None:
    """Step a throwaway copy of the agent once, so any JIT compilation (numba) happens
    before the agent declares itself ready, not inside the lock-step wait of tick 0. What
    the throwaway step raises (a law failing, diverging at tick 0) is left to the real
    tick 0, where the run reports it as the agent's, at its tick, like ``zenform sim``."""
    warm = getattr(factory, "warm_up", None)
    if callable(warm):
        warm(scenario, index)
    elif int(scenario.n_ticks) > 0:
        try:
            factory(scenario, index).step(0, held.copy())
        except Exception:  # noqa: BLE001, S110 - raised again by the real tick 0, and reported there
            pass


def warm_kernel_cache(agent_factory, scenario, status: Callable[[str], None] | None = None) -> None:
    """Step a throwaway follower once in this process, so that a JIT-compiled kernel (numba,
    ``cache=True``) is in the on-disk cache before N agents start and load it, instead of
    compiling it N times at once (docs/performance.md, "Agent start-up"). The paper's kernel
    leaves ``jit.warm_marker()`` once compiled, and later runs skip the step; ``status`` is
    told only when the step is taken, for the paper's law or a law with ``warm_up``."""
    factory = agent_factory_for(agent_factory, scenario)
    if int(scenario.n_followers) == 0:
        return
    paper = factory is contract.paper_law_class()
    if paper and jit.warm_marker().exists():
        return                            # compiled by an earlier run: the agents load it
    if status is not None and (paper or callable(getattr(factory, "warm_up", None))):
        status("compiling the kernel (once)")    # a law without ``warm_up`` declares no kernel to compile
    agent = factory(scenario, 0)
    nbrs = neighbours_of(agent, scenario, 0)
    b = law_info(factory, scenario, agent).broadcast_length
    warm_up(factory, scenario, 0, held_rows(nbrs, initial_broadcasts(factory, scenario, nbrs), b))
    if paper:
        try:
            jit.warm_marker().touch()
        except OSError:                   # a read-only cache: warm up every time
            pass
