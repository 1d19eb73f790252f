"""The in-process reference engine: every follower in one process, the same agent code.

Delivery semantics (the README's time scheme): a broadcast made at the end of tick k is
what its neighbours hold during tick k+1; at t = 0 the initial states count as known.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from zenform.agents.agent import FollowerAgent
from zenform.agents.scenario import Scenario
from zenform.runtime.result import SimResult

#: progress(ticks_done, n_ticks, broadcasts_so_far) is called about this often (s)
PROGRESS_PERIOD = 0.5


def run_reference(scenario: Scenario, *, compiled: bool = True,
                  progress: Callable[[int, int, int], None] | None = None) -> SimResult:
    """Simulate the scenario in-process and return the result (raises DivergenceError)."""
    agents = [FollowerAgent(scenario, i, compiled=compiled) for i in range(scenario.n_followers)]
    held = np.array([a.initial_broadcast() for a in agents])      # (N, 6) last broadcasts
    rows = [np.array(a.neighbours, dtype=np.int64) for a in agents]
    n_ticks = scenario.n_ticks
    sent = 0
    t_last = time.perf_counter()
    for k in range(n_ticks):
        fired = [i for i, a in enumerate(agents) if a.step(k, held[rows[i]])]
        for i in fired:                   # delivered for tick k+1, after every agent stepped
            held[i] = agents[i].broadcast()
        sent += len(fired)
        if progress is not None and (time.perf_counter() - t_last > PROGRESS_PERIOD or k + 1 == n_ticks):
            t_last = time.perf_counter()
            progress(k + 1, n_ticks, sent)
    info = {"max_refine": int(max(a.max_refine_seen for a in agents))}
    return SimResult.from_histories(scenario, [a.history() for a in agents],
                                    [a.trigger_ticks for a in agents], info=info)
