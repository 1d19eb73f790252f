"""The paper's a-priori bounds and gain conditions for a scenario's gains.

Lemma 1 (observer settling), Theorem 1 (T_max), Theorem 2 (no Zeno), and the gain
conditions (23), (27), (29) and ``lmin(k3) > Omega``. ``l_i = lmin(P_i) = 1`` (Section 5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from zenform.agents.formation import formation_trajectory
from zenform.agents.leader import leader_trajectory
from zenform.agents.observer import observer_settling_bound
from zenform.agents.scenario import Scenario


@dataclass(frozen=True)
class Condition:
    name: str          # e.g. "(23) follower 0"
    holds: bool | None  # None: cannot be decided before a run
    detail: str


def lmin(gain: np.ndarray) -> float:
    return float(np.min(gain))


def theorem1_bound(sc: Scenario, n_factor: str = "paper") -> float:
    """Theorem 1: ``T_max = 2/(muV1 (1-p)) + 2/(muV2 (q-1))``.

    ``n_factor = "paper"`` reads muV2's factor as ``N^((1-q)/2) 2^((1-q)/2)`` (the
    extracted text); ``"none"`` drops it (a reading that makes the bound smaller).
    """
    c, n, N = sc.paper_tables.controller, 3, sc.n_followers
    p, q = c.p, c.q
    k2 = 0.0 if c.observer == "finite_time" else lmin(c.k2)
    mu1 = lmin(c.k1) * 2 ** ((p + 1) / 2)
    mu2 = k2 * n ** ((1 - q) / 2) * 2 ** ((q + 1) / 2)
    mu3 = 2 ** ((p + 1) / 2) * min(lmin(c.k5), lmin(c.k8), 1 / c.tf)
    mu4 = n ** ((1 - q) / 2) * 2 ** ((q + 1) / 2) * min(lmin(c.k6), lmin(c.k9), 1 / c.tf)
    factor = (N ** ((1 - q) / 2) * 2 ** ((1 - q) / 2)) if n_factor == "paper" else 1.0
    mu_v1 = min(mu1, mu3)
    mu_v2 = factor * min(mu2, mu4)
    if mu_v2 <= 0:
        return float("inf")
    return 2 / (mu_v1 * (1 - p)) + 2 / (mu_v2 * (q - 1))


def desired_motion_bounds(sc: Scenario, samples: int = 20001) -> tuple[float, float]:
    """``L_x >= ||x_j'||`` and ``L_v >= ||x_j''||`` of the desired motion ``x_0 + sigma_j``
    over the run (the motion the followers hold after convergence)."""
    t = np.linspace(0.0, sc.time.duration, samples)
    _, v0 = leader_trajectory(sc.paper_tables.leader, t)
    _, sv = formation_trajectory(sc.paper_tables.formation, t)
    vel = v0[:, None, :] + sv
    acc = np.gradient(vel, t, axis=0)
    return float(np.linalg.norm(vel, axis=2).max()), float(np.linalg.norm(acc, axis=2).max())


def check(sc: Scenario) -> dict[str, Any]:
    """Bounds and conditions for the scenario's gains, as plain data."""
    tables = sc.paper_tables
    c, tr, followers = tables.controller, tables.trigger, tables.followers
    p, q = c.p, c.q
    k2 = 0.0 if c.observer == "finite_time" else lmin(c.k2)
    t_do = observer_settling_bound(lmin(c.k1), k2, p, q) if k2 > 0 else float("inf")
    t_do_printed = observer_settling_bound(lmin(c.k1), k2, p, q, as_printed=True) if k2 > 0 else float("inf")
    l_x, l_v = desired_motion_bounds(sc)
    zeno = min(tr.eps_x / (2 * l_x) if l_x > 0 else float("inf"),
               tr.eps_v / (2 * l_v) if l_v > 0 else float("inf"))
    conditions: list[Condition] = []
    omega = float(np.linalg.norm(followers.gravity)) + 3 * float(np.linalg.norm(followers.disturbance_std))
    conditions.append(Condition(
        "lmin(k3) > Omega", lmin(c.k3) > omega,
        f"lmin(k3) = {lmin(c.k3):g} against Omega >= ||g|| + 3 sigma_d = {omega:.3g} (Sec. 3.1; drag adds more)"))
    for i in range(sc.n_followers):
        a = sc.adjacency[i]
        db = float(a.sum() + sc.leader_weights[i])
        s1 = float(a.sum() * tr.eps_x)
        s2 = float(a.sum() * tr.eps_v)
        k4 = lmin(c.k4)
        rhs = db + (s1 + s2) / (2 * k4)
        conditions.append(Condition(f"(23) follower {i}", k4 >= rhs, f"lmin(k4) = {k4:g} >= {rhs:.4g}"))
        v27a = lmin(c.k7) - db / 2 - 0.5
        conditions.append(Condition(f"(27a) follower {i}", v27a > 0, f"lmin(k7) - l(d+b)/2 - 1/2 = {v27a:.4g} > 0"))
        v27b = 1 / c.tf - db / 2
        conditions.append(Condition(f"(27b) follower {i}", v27b > 0, f"1/T_f - l(d+b)/2 = {v27b:.4g} > 0"))
        conditions.append(Condition(f"(27c) follower {i}", None,
                                    f"a/T_f - ||alpha'|| > 0 needs ||alpha'|| < {c.a / c.tf:.4g} along the run"))
        v29 = lmin(c.gamma) - lmin(c.k5) * s1 ** p - (lmin(c.k6) * s1 ** q if c.law == "fixed_time" else 0.0)
        conditions.append(Condition(f"(29) follower {i}", v29 > 0,
                                    f"lmin(Gamma) - lmin(k5)(sum a eps1)^p - lmin(k6)(sum a eps1)^q = {v29:.4g} > 0"))
    # Section 6: with a delay bounded by tau_max, convergence within T + tau_max and the
    # inter-event bound h - tau_max > 0 (h: Theorem 2's bound, with the thresholds each
    # follower really uses: tightened by the loss-aware trigger)
    from zenform.agents.predictor import agent_thresholds
    tau_max = sc.faults.max_delay(sc.time.tick)
    eps = [agent_thresholds(sc, i) for i in range(sc.n_followers)]
    h_comp = min(min(ex / (2 * l_x) if l_x > 0 else float("inf"), ev / (2 * l_v) if l_v > 0 else float("inf"))
                 for ex, ev in eps)
    t_max = theorem1_bound(sc, "paper")
    return {
        "tau_max": tau_max,
        "T_plus_tau_max": t_max + tau_max,
        "zeno_bound_compensated": h_comp,
        "h_minus_tau_max": h_comp - tau_max,
        "T_do": t_do,
        "T_do_as_printed": t_do_printed,
        "T_max": theorem1_bound(sc, "paper"),
        "T_max_without_N_factor": theorem1_bound(sc, "none"),
        "T_max_paper_quotes": 2.0,
        "zeno_bound": zeno,
        "L_x": l_x,
        "L_v": l_v,
        "ultimate_error_bound": [3 * float(sc.adjacency[i].sum() * tr.eps_x) for i in range(sc.n_followers)],
        "conditions": conditions,
    }
