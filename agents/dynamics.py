"""Follower dynamics, eqs. (1) and (3), with the Section 5 drift ``f_i = g - C v_i``."""

from __future__ import annotations

from numba.extending import register_jitable


@register_jitable
def lumped_disturbance(v, gravity, drag, d):
    """Eq. (3): ``W_i = f_i + d_i`` with ``f_i = g - C v_i`` (Section 5)."""
    return gravity - drag * v + d


@register_jitable
def acceleration(w, input_gain, u):
    """Eq. (1) with ``P_i = I``, ``Q_i = 0``: ``v_i' = M_i u_i + W_i``, ``M_i = I / m_i``."""
    return input_gain * u + w
