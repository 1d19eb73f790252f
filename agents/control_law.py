"""Formation error (9)/(14), virtual control (13), surface error (16) and control law (18).

Element-wise in the agent's own quantities: floats (compiled kernel, one axis) or (3,)
arrays (numpy reference); neighbour quantities carry one more leading axis (K neighbours).
Section 5 has ``P_i = I`` and ``Q_i = 0``, so ``x_i' = v_i`` and ``P_i^-1`` drops out.
``use_q`` is 1 for the fixed-time law and 0 for the Section 5.2 finite-time comparator,
which drops every ``sig(.)^q`` term.
"""

from __future__ import annotations

from numba.extending import register_jitable

from zenform.agents.sign import sgn, sig


@register_jitable
def leader_error(x_i, s_i, x0, b_i):
    """The leader's term of eq. (9): ``b_i (x_i - s_i - x_0)``."""
    return b_i * (x_i - s_i - x0)


@register_jitable
def neighbour_error(x_i, s_i, a_ij, x_j, s_j):
    """Neighbour j's term of eq. (9): ``a_ij (x_i - s_i - x_j + s_j)``."""
    return a_ij * (x_i - s_i - x_j + s_j)


@register_jitable
def formation_error(x_i, s_i, x0, b_i, a, x_j, s_j):
    """Eq. (9): ``e1_i = sum_j a_ij (x_i - s_i - x_j + s_j) + b_i (x_i - s_i - x_0)``,
    summed from the leader's term on, neighbours in order (the lane kernel, agents/lanes.py,
    adds the same terms in the same order).

    With the neighbours' last broadcasts ``x_j^c`` as ``x_j`` this is eq. (14).
    """
    e = leader_error(x_i, s_i, x0, b_i)
    for r in range(a.shape[0]):
        e = e + neighbour_error(x_i, s_i, a[r], x_j[r], s_j[r])
    return e


@register_jitable
def leader_rates(b_i, x0dot, degree, sdot_i):
    """The agent's own terms of ``feedforward``: ``b_i x_0' + (d_i + b_i) sigma_i,2``."""
    return b_i * x0dot + degree * sdot_i


@register_jitable
def neighbour_rates(a_ij, xdot_j, sdot_j):
    """Neighbour j's term of ``feedforward``: ``a_ij (x_j'^c - sigma_j,2)``."""
    return a_ij * (xdot_j - sdot_j)


@register_jitable
def feedforward(a, xdot_j, sdot_j, b_i, x0dot, degree, sdot_i):
    """The known rates in eq. (13):
    ``sum_j a_ij x_j'^c + b_i x_0' + (d_i + b_i) sigma_i,2 - sum_j a_ij sigma_j,2``,
    in the same order as ``formation_error``."""
    f = leader_rates(b_i, x0dot, degree, sdot_i)
    for r in range(a.shape[0]):
        f = f + neighbour_rates(a[r], xdot_j[r], sdot_j[r])
    return f


@register_jitable
def virtual_control(e1, ff, degree, k4, k5, k6, gamma, p, q, use_q, mode, width):
    """Eq. (13) with ``P_i = I``, ``Q_i = 0``:
    ``alpha = (-k4 E - k5 sig(E)^p - k6 sig(E)^q - Gamma sgn(E) + ff) / (d_i + b_i)``."""
    return (-k4 * e1 - k5 * sig(e1, p) - use_q * k6 * sig(e1, q)
            - gamma * sgn(e1, mode, width) + ff) / degree


@register_jitable
def control_law(e2, w_hat, alpha_f_dot, k7, k8, k9, p, q, use_q, input_gain):
    """Eq. (18): ``u = M^-1 (-k7 e2 - k8 sig(e2)^p - k9 sig(e2)^q - W_hat + alpha_f')``,
    with ``e2 = v - alpha_f`` (16)."""
    return (-k7 * e2 - k8 * sig(e2, p) - use_q * k9 * sig(e2, q) - w_hat + alpha_f_dot) / input_gain
