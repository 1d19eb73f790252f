"""Event-triggered consensus of double integrators with model-based broadcast estimates.

Agent i, ``x_i' = v_i, v_i' = u_i``, broadcasts ``(x_i, v_i)`` and its send time at its
events. Between events every agent estimates i by the open-loop model, and the control is
Ren and Beard's second-order consensus law on the estimates. Agent i broadcasts when its
estimation error leaves ``c0 + c1 exp(-alpha t)``. The tick is integrated exactly. The law,
its convergence and its sources: docs/write-your-own-law.md, "The example laws that ship".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zenform.agents.law_params import param
from zenform.agents.laws.common import initial_values, params_of, require_undirected


@dataclass(frozen=True)
class DoubleIntegratorParams:
    """The ``[agent.params]`` of ``EventDoubleIntegrator``: the gain and the threshold c0 + c1 exp(-alpha t)."""

    gamma: float = param(1.5, ge=0, doc="the velocity gain of u (> 0 for convergence)")
    c0: float = param(0.0, ge=0, doc="the threshold's floor")
    c1: float = param(0.1, ge=0, doc="the decaying part of the threshold at t = 0")
    alpha: float = param(0.4, ge=0, doc="its decay rate (1/s)")
    dim: int = param(2, ge=1, doc="the dimension of x and v")
    x0: list | None = param(None, doc="N rows of dim numbers; absent: uniform in [-1, 1] from the seed")
    v0: list | None = param(None, doc="N rows of dim numbers; absent: uniform in [-0.5, 0.5] from the seed")


class EventDoubleIntegrator:
    """Follower ``index``: ``[agent.params]`` gamma, c0, c1, alpha, dim, x0, v0 (``DoubleIntegratorParams``)."""

    Params = DoubleIntegratorParams
    needs_leader = False

    def __init__(self, scenario, index: int):
        p = params_of(scenario, EventDoubleIntegrator)
        a = require_undirected(scenario, "EventDoubleIntegrator")
        x0 = initial_values(scenario, p.x0, p.dim, "x0", "EventDoubleIntegrator")
        v0 = initial_values(scenario, p.v0, p.dim, "v0", "EventDoubleIntegrator", stream=1, spread=0.5)
        self.nbr = list(scenario.neighbours(index))
        self.a = a[index, self.nbr]
        self.gamma, self.c0, self.c1, self.alpha = p.gamma, p.c0, p.c1, p.alpha
        d = x0.shape[1]
        self.h, self.d = scenario.time.tick, d
        self.x, self.v = x0[index].copy(), v0[index].copy()
        self.sent = np.concatenate([self.x, self.v, [0.0]])      # (x, v, send time) last broadcast
        self.x_bar0, self.v_bar = x0.mean(axis=0), v0.mean(axis=0)  # the average motion: a record only
        n = scenario.n_ticks + 1
        self.rec = {"x": np.full((n, d), np.nan), "v": np.full((n, d), np.nan),
                    "u": np.full((n, d), np.nan), "error": np.full((n, 2 * d), np.nan)}
        self._record(0, np.full(d, np.nan))       # u(0) is set by the first step

    def initial_broadcast(self) -> np.ndarray:
        return self.sent.copy()

    def broadcast(self) -> np.ndarray:
        return self.sent.copy()

    def _estimate(self, vec: np.ndarray, t: float) -> np.ndarray:
        """(.., d) positions predicted at t from broadcasts (.., 2d + 1)."""
        d = self.d
        return vec[..., :d] + (t - vec[..., 2 * d:]) * vec[..., d:2 * d]

    def _record(self, k: int, u: np.ndarray) -> None:
        t = k * self.h
        self.rec["x"][k], self.rec["v"][k], self.rec["u"][k] = self.x, self.v, u
        self.rec["error"][k] = np.concatenate([self.x - self.x_bar0 - t * self.v_bar, self.v - self.v_bar])

    def step(self, k: int, held: np.ndarray) -> bool:
        d, h, t0 = self.d, self.h, k * self.h
        dp = self.a @ (self._estimate(self.sent, t0) - self._estimate(held, t0))   # sum a_ij (x_hat_i - x_hat_j)
        dv = self.a @ (self.sent[d:2 * d] - held[:, d:2 * d])                      # sum a_ij (v_hat_i - v_hat_j)
        u0, s = -(dp + self.gamma * dv), -dv                  # u_i(t0 + tau) = u0 + s tau
        self.x = self.x + self.v * h + u0 * h ** 2 / 2 + s * h ** 3 / 6
        self.v = self.v + u0 * h + s * h ** 2 / 2
        if k == 0:
            self.rec["u"][0] = u0
        self._record(k + 1, u0 + s * h)
        t = t0 + h
        gap = np.concatenate([self._estimate(self.sent, t) - self.x, self.sent[d:2 * d] - self.v])
        if np.linalg.norm(gap) > self.c0 + self.c1 * np.exp(-self.alpha * t):
            self.sent = np.concatenate([self.x, self.v, [t]])
            return True
        return False

    def history(self) -> dict[str, np.ndarray]:
        return {name: arr.copy() for name, arr in self.rec.items()}
