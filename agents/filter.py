"""Nonlinear first-order filter of the dynamic surface design, eq. (15)."""

from __future__ import annotations

from numba.extending import register_jitable

from zenform.agents.sign import sgn, sig


@register_jitable
def filter_rate(alpha_f, alpha, tf, a, p, q, use_q, mode, width):
    """Eq. (15): ``T_f alpha_f' = -at - sig(at)^p - sig(at)^q - a sgn(at)``, ``at = alpha_f - alpha``.

    ``alpha_f(0) = alpha(0)``; ``use_q = 0`` drops the ``sig^q`` term (Section 5.2).
    """
    at = alpha_f - alpha
    return (-at - sig(at, p) - use_q * sig(at, q) - a * sgn(at, mode, width)) / tf
