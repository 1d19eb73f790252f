"""Section 6 extensions: a state predictor for delayed or missing broadcasts, and a
loss-aware trigger. The paper names both as future work and gives no formula; these are ours.

Predictor (``controller.predictor``)
------------------------------------
A receiver holds neighbour j's newest delivered broadcast ``(x_j^c, x_j'^c)``, sent at the
broadcast instant ``t_j^c`` (the end of tick ``k_s``, ``t_j^c = (k_s + 1) h``, ``h`` the tick).
In tick k (start time ``t_k = k h``) it uses in (13)-(14), in place of ``x_j^c``::

    x_hat_j(t_k) = x_j^c + x_j'^c * min(age, H),      age = t_k - t_j^c >= 0

and keeps ``x_j'^c`` (no acceleration is broadcast). ``H = controller.predictor_horizon``
caps the extrapolation (a crashed or cut-off neighbour is not extrapolated for ever).

- ``"delay"``: ``age`` is the message's delivery delay only (frozen at the tick it is
  delivered): it bridges exactly the delay ``tau <= tau_max`` of Section 6. Without faults
  every broadcast is delivered in the tick right after it, ``age = 0``, and the run is the
  paper's, bit for bit.
- ``"age"`` (``predictor = true``): ``age`` grows with every tick the message is held: it
  bridges delays, lost messages and the silence between events. Without faults this is a
  model-based hold between events (first-order hold instead of zero-order hold); the
  sender's trigger (11) still compares against its own last broadcast, so it changes the
  receivers' view, not the number of broadcasts directly; ``trigger.rule = "model"``
  (``agents/triggers.py``) makes the sender compare against this same hold
  (``predict_held``, shared by both sides).

Why it helps: with a delay ``tau`` a zero-order hold is off by ``x_j(t) - x_j^c ~ x_j' tau``
on top of the trigger's ``eps_x``; extrapolating with the broadcast velocity leaves
``int (x_j' - x_j'^c) dt``, bounded by ``eps_v tau`` while the sender's velocity stays
within its own threshold: the delay term drops from ``L_x tau`` to ``eps_v tau``.

Loss-aware trigger (``trigger.loss_compensation``)
--------------------------------------------------
With Bernoulli drops of probability ``p`` on each of a sender's links, the n-th broadcast
after a delivered one is the first to get through with probability ``(1 - p) p^(n-1)``:
a receiver waits a geometric number ``G`` of inter-event intervals, ``E[G] = 1 / (1 - p)``.

- ``"linear"`` (``= true``): ``eps' = eps (1 - p)``. Between events the sender's deviation
  from its broadcast grows about linearly (drift at speed ``L``, one interval = ``eps / L``),
  so the receiver's deviation before a delivery is ``G eps'`` with mean ``eps' / (1 - p)``:
  tightening by ``(1 - p)`` restores the fault-free mean deviation ``eps`` at the price of
  about ``1 / (1 - p)`` times the broadcasts.
- ``"sqrt"``: ``eps' = eps sqrt(1 - p)``: the same argument for a diffusive deviation
  (the chattering velocity after settling behaves like a random walk: deviation
  ``~ sqrt(G)``; ``E[G]`` gives ``eps' = eps sqrt(1 - p)``). Cheaper, weaker.
- ``"silence"``: thresholds unchanged; a sender re-broadcasts its current state when it has
  not broadcast for ``trigger.silence_ticks = S`` ticks, so a receiver's staleness stays
  below ``S / (1 - p)`` ticks in mean even when the trigger itself goes quiet.

``p`` is the nominal loss of the sender's outgoing links (the largest over its listeners;
Gilbert-Elliott links count with their stationary loss rate): the sender knows its
channel's statistics, not which message is lost. Outages are not anticipated.

The inter-event bound with a delay (Section 6): ``h - tau_max > 0`` with ``h`` Theorem 2's
``min(eps1 / (2 L_x), eps2 / (2 L_v))``, and with compensation ``eps`` replaced by ``eps'``.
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
