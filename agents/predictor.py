"""Section 6 extensions: a state predictor for delayed or missing broadcasts, and a
loss-aware trigger. The paper names both as future work and gives no formula; these are ours.

``predict_held`` extrapolates a held broadcast, ``x_hat = x^c + x'^c min(age, H)``, for the
receivers (``controller.predictor``) and for the model-based trigger alike.
``compensated_thresholds`` tightens the thresholds for the link loss, and
``forced_broadcast`` is the ``silence`` re-broadcast (``trigger.loss_compensation``). The
formulas and why they help: docs/studies.md, "Section 6 extensions".
"""

from __future__ import annotations

import math

import numpy as np

#: mode codes (numba-free: the predictor runs once per tick and neighbour, in Python)
OFF, AGE, DELAY = "off", "age", "delay"


def predict(xc: np.ndarray, vc: np.ndarray, age: float, horizon: float) -> np.ndarray:
    """``x_hat = x^c + x'^c min(age, H)`` (first-order hold), element-wise; ``age >= 0``."""
    return xc + vc * min(max(age, 0.0), horizon)


def held_age(k: int, sent_tick: int, tick: float) -> float:
    """``t_k - t^c``: the age in tick ``k`` of a broadcast made at the end of tick
    ``sent_tick`` (``t^c = (sent_tick + 1) h``; ``sent_tick = -1`` for the t = 0 state)."""
    return (int(k) - (int(sent_tick) + 1)) * tick


def predict_held(xc: np.ndarray, vc: np.ndarray, k: int, sent_tick: int, tick: float,
                 horizon: float) -> np.ndarray:
    """The ``"age"`` predictor's ``x_hat`` in tick ``k``: the one function the receivers
    (``runtime/network/faults.py`` Inbox) and the model-based trigger's sender
    (``agents/triggers.py``) both call, so they cannot drift apart."""
    return predict(xc, vc, held_age(k, sent_tick, tick), horizon)


def compensated_thresholds(eps_x: float, eps_v: float, p: float, mode: str) -> tuple[float, float]:
    """The trigger thresholds (11) under the loss-aware modes (module docstring)."""
    if mode == "linear":
        f = 1.0 - p
    elif mode == "sqrt":
        f = math.sqrt(1.0 - p)
    else:
        f = 1.0
    return eps_x * f, eps_v * f


def nominal_loss(scenario, sender: int) -> float:
    """The loss probability the sender designs for: the largest nominal loss of its links."""
    a = np.asarray(scenario.adjacency)
    listeners = [int(i) for i in np.flatnonzero(a[:, sender] > 0) if i != sender]
    if not listeners:
        return 0.0
    return max(scenario.faults.link(sender, i).nominal_loss for i in listeners)


def agent_thresholds(scenario, index: int) -> tuple[float, float]:
    """Follower ``index``'s thresholds: the paper's, or compensated for its links' loss;
    infinite for the periodic baseline (``trigger.period_ticks > 0``)."""
    tr = scenario.trigger
    if tr.period_ticks > 0:
        return math.inf, math.inf
    return compensated_thresholds(float(tr.eps_x), float(tr.eps_v), nominal_loss(scenario, index),
                                  tr.loss_compensation)


def forced_broadcast(scenario, k: int, last_trigger: int) -> bool:
    """Whether a sender broadcasts at the end of tick ``k`` regardless of (11): the periodic
    baseline (every ``period_ticks``), or the silence rule (``silence_ticks`` without a
    broadcast; ``last_trigger = -1`` for the t = 0 state)."""
    tr = scenario.trigger
    if tr.period_ticks > 0:
        return (k + 1) % tr.period_ticks == 0
    if tr.loss_compensation == "silence":
        return k - last_trigger >= tr.silence_ticks
    return False


def adjusted_bounds(t_max: float, zeno: float, tau_max: float) -> dict:
    """Section 6: convergence within ``T + tau_max``; inter-event bound ``h - tau_max``."""
    return {"tau_max": tau_max, "T_plus_tau_max": t_max + tau_max,
            "h_minus_tau_max": zeno - tau_max, "h_minus_tau_max_positive": zeno - tau_max > 0}
