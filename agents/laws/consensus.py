"""Event-triggered average consensus of single integrators.

Agent i, ``x_i' = u_i``, broadcasts its state ``x_i`` only at its own events and holds the
last broadcast ``x_hat_i``; the control uses broadcast values only (Seyboth et al., eq. 5):

    u_i(t) = - sum_j a_ij (x_hat_i(t) - x_hat_j(t))

and agent i broadcasts when its measurement error ``e_i = x_hat_i - x_i`` leaves the threshold

    |e_i(t)| > c0 + c1 exp(-alpha t) + sigma |z_i(t)|,   z_i = sum_j a_ij (x_hat_i - x_hat_j)

``c0 + c1 exp(-alpha t)`` is the time-dependent threshold of Seyboth, Dimarogonas and
Johansson: on a connected undirected graph with 0 < alpha < lambda_2(L) the disagreement
from the average converges to the ball ``||delta|| <= ||L|| sqrt(N) c0 / lambda_2`` (to 0
if c0 = 0). ``sigma |z_i|`` is the state-dependent rule of Dimarogonas, Frazzoli and
Johansson (sigma < a (1 - a |N_i|) / |N_i| there, 0 < a < 1/|N_i|). The trigger is checked at
tick ends (the runtime's clock); u_i is constant over a tick, so ``x_i(t + h) = x_i + h u_i``
is exact.

- G. S. Seyboth, D. V. Dimarogonas, K. H. Johansson, "Event-based broadcasting for
  multi-agent average consensus", Automatica 49(1), 245-252, 2013.
- D. V. Dimarogonas, E. Frazzoli, K. H. Johansson, "Distributed event-triggered control for
  multi-agent systems", IEEE Trans. Automatic Control 57(5), 1291-1297, 2012.
"""

from __future__ import annotations

import numpy as np

from zenform.agents.laws.common import initial_values, read_params, require_undirected

DEFAULTS = {"c0": 0.0, "c1": 0.1, "alpha": 0.5, "sigma": 0.0, "dim": 1, "x0": None}


class EventConsensus:
    """Follower ``index``: ``[agent.params]`` c0, c1, alpha, sigma, dim, x0 (N rows)."""

    def __init__(self, scenario, index: int):
        p = read_params(scenario, DEFAULTS, "EventConsensus")
        a = require_undirected(scenario, "EventConsensus")
        x0 = initial_values(scenario, p["x0"], p["dim"], "x0", "EventConsensus")
        self.nbr = list(scenario.neighbours(index))
        self.a = a[index, self.nbr]                     # (K,) weights a_ij
        self.c0, self.c1, self.alpha, self.sigma = p["c0"], p["c1"], p["alpha"], p["sigma"]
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
