"""Fixed-time disturbance observer, eqs. (4)-(5), and its finite-time form (Remark 3).

Element-wise: floats (compiled kernel, one axis) or arrays (numpy reference).
"""

from __future__ import annotations

from numba.extending import register_jitable

from zenform.agents.sign import sgn, sig


@register_jitable
def observer_estimate(pi, k1, k2, k3, p, q, mode, width):
    """Eq. (5): ``W_hat = k1 sig(Pi)^p + k2 sig(Pi)^q + k3 sgn(Pi)``, ``Pi = v - delta``.

    The finite-time observer of Remark 3 is this with ``k2 = 0``.
    """
    return k1 * sig(pi, p) + k2 * sig(pi, q) + k3 * sgn(pi, mode, width)


@register_jitable
def observer_rate(w_hat, input_gain, u):
    """Eq. (4): ``delta' = W_hat + M u``."""
    return w_hat + input_gain * u


def observer_settling_bound(k1: float, k2: float, p: float, q: float, n: int = 3,
                            as_printed: bool = False) -> float:
    """Lemma 1 applied to ``V = Pi^T Pi / 2``: ``T_do <= 2/(mu1 (1-p)) + 2/(mu2 (q-1))``.

    ``mu1 = lmin(k1) 2^((p+1)/2)``, ``mu2 = lmin(k2) n^((1-q)/2) 2^((q+1)/2)``. The paper's
    proof reaches ``V' <= -mu1 V^((p+1)/2) - mu2 V^((q+1)/2)``, whose exponents make Lemma 1
    give the factor 2 (as Theorem 1 has it); the paper prints ``1/(mu1 (1-p)) + 1/(mu2 (q-1))``
    (``as_printed=True``), which a one-axis ``Pi' = -k1 sig(Pi)^p`` from ``|Pi| = 1`` already
    exceeds (it takes ``1/(k1 (1-p))``; see tests/agents/test_observer.py).
    """
    mu1 = k1 * 2.0 ** ((p + 1) / 2)
    mu2 = k2 * n ** ((1 - q) / 2) * 2.0 ** ((q + 1) / 2)
    factor = 1.0 if as_printed else 2.0
    return factor / (mu1 * (1 - p)) + factor / (mu2 * (q - 1))
