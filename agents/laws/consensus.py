"""Event-triggered average consensus of single integrators (Seyboth et al. 2013).

Agent i, ``x_i' = u_i``, broadcasts its state only at its own events. Its control uses
broadcast values only, ``u_i = - sum_j a_ij (x_hat_i - x_hat_j)``, and it broadcasts when
``|x_hat_i - x_i| > c0 + c1 exp(-alpha t) + sigma |z_i|``. ``u_i`` is constant over a tick, so
the tick is integrated exactly. The law, its convergence and its sources:
docs/write-your-own-law.md, "The example laws that ship".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zenform.agents.law_params import param
from zenform.agents.laws.common import initial_values, params_of, require_undirected


@dataclass(frozen=True)
class ConsensusParams:
    """The ``[agent.params]`` of ``EventConsensus``: the threshold c0 + c1 exp(-alpha t) + sigma |z_i|."""

    c0: float = param(0.0, ge=0, doc="the threshold's floor")
    c1: float = param(0.1, ge=0, doc="the decaying part of the threshold at t = 0")
    alpha: float = param(0.5, ge=0, doc="its decay rate (1/s), below lambda_2(L) for convergence")
    sigma: float = param(0.0, ge=0, doc="the state-dependent part, times |z_i|")
    dim: int = param(1, ge=1, doc="the state's dimension")
    x0: list | None = param(None, doc="N rows of dim numbers; absent: uniform in [-1, 1] from the seed")


class EventConsensus:
    """Follower ``index``: ``[agent.params]`` c0, c1, alpha, sigma, dim, x0 (``ConsensusParams``)."""

    Params = ConsensusParams
    needs_leader = False

    def __init__(self, scenario, index: int):
        p = params_of(scenario, EventConsensus)
        a = require_undirected(scenario, "EventConsensus")
        x0 = initial_values(scenario, p.x0, p.dim, "x0", "EventConsensus")
        self.nbr = list(scenario.neighbours(index))
        self.a = a[index, self.nbr]                     # (K,) weights a_ij
        self.c0, self.c1, self.alpha, self.sigma = p.c0, p.c1, p.alpha, p.sigma
        self.h = scenario.time.tick
        self.x = x0[index].copy()
        self.x_hat = self.x.copy()                      # the last broadcast
        self.average = x0.mean(axis=0)                  # preserved by u (1'L = 0): a record only
        n = scenario.n_ticks + 1
        self.rec = {name: np.full((n, len(self.x)), np.nan) for name in ("x", "u", "error")}
        self.rec["x"][0] = self.x
        self.rec["error"][0] = self.x - self.average

    def initial_broadcast(self) -> np.ndarray:
        return self.x.copy()

    def broadcast(self) -> np.ndarray:
        return self.x_hat.copy()

    def step(self, k: int, held: np.ndarray) -> bool:
        z = self.a @ (self.x_hat - held)                # sum_j a_ij (x_hat_i - x_hat_j), (d,)
        u = -z
        self.x = self.x + self.h * u                    # exact over the tick: u is constant
        if k == 0:
            self.rec["u"][0] = u
        self.rec["x"][k + 1] = self.x
        self.rec["u"][k + 1] = u
        self.rec["error"][k + 1] = self.x - self.average
        t = (k + 1) * self.h
        threshold = self.c0 + self.c1 * np.exp(-self.alpha * t) + self.sigma * np.linalg.norm(z)
        if np.linalg.norm(self.x_hat - self.x) > threshold:
            self.x_hat = self.x.copy()
            return True
        return False

    def history(self) -> dict[str, np.ndarray]:
        return {name: arr.copy() for name, arr in self.rec.items()}
