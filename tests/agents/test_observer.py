"""Lemma 1: the fixed-time observer settles within T_do, from near and far."""

import numpy as np
import pytest
from numba import njit

from zenform.agents.observer import observer_estimate, observer_settling_bound

K1, K2, K3, P, Q = 10.0, 10.0, 1.0, 1 / 3, 3.0
W = np.array([0.5, -0.3, 0.2])        # constant lumped disturbance, ||W|| < k3 as Lemma 1 needs


@njit
def _settle(pi0, k2, t_end):
    pi = pi0.copy()
    t = 0.0
    band = 1e-4   # sgn chatter at dt <= 1e-5 is k3 dt ~ 1e-5, the sig^p one (k1 dt)^1.5 ~ 1e-6
    while t < t_end:
        if np.all(np.abs(pi) < band):
            return t
        lam = K1 + 3 * k2 * np.max(pi ** 2)
        dt = min(1e-5, 0.2 / lam)
        for c in range(3):
            pi[c] += dt * (W[c] - observer_estimate(pi[c], K1, k2, K3, P, Q, 0, 0.01))
        t += dt
    return -1.0


def settle_time(pi0, k2=K2, t_end=2.0):
    """Integrate the observer error Pi' = W - W_hat(Pi) (v' = W + M u, delta' = W_hat + M u)
    with explicit Euler at a step bounded by the local stiffness; return the first time
    every |Pi| component is inside the chattering band (None if never)."""
    t = _settle(np.array(pi0, dtype=float), k2, t_end)
    return None if t < 0 else t


def test_lemma1_bound_value():
    # mu1 = 10 * 2^(2/3), mu2 = 10 * 3^-1 * 2^2 for the paper's k1 = k2 = 10, p = 1/3, q = 3
    mu1, mu2 = 10 * 2 ** (2 / 3), 10 / 3 * 4
    assert observer_settling_bound(K1, K2, P, Q, as_printed=True) == pytest.approx(1 / (mu1 * (2 / 3)) + 1 / (mu2 * 2))
    assert observer_settling_bound(K1, K2, P, Q) == pytest.approx(2 / (mu1 * (2 / 3)) + 2 / (mu2 * 2))


def test_printed_lemma1_bound_is_too_small():
    """Pi' = -k1 sig(Pi)^p from Pi = 1 takes exactly 1/(k1 (1-p)) = 0.15 s: above the bound
    as printed (0.132 s), below the corrected one (0.264 s)."""
    exact = 1 / (K1 * (1 - P))
    assert observer_settling_bound(K1, K2, P, Q, as_printed=True) < exact < observer_settling_bound(K1, K2, P, Q)


@pytest.mark.parametrize("pi0", [[0.05, -0.02, 0.01], [1e3, -5e2, 2e2]])
def test_observer_settles_within_t_do(pi0):
    t_do = observer_settling_bound(K1, K2, P, Q)
    t = settle_time(pi0)
    print(f"settled in {t:.4f} s, T_do = {t_do:.4f} s")
    assert t is not None and t <= t_do


def test_fixed_time_independent_of_initial_error_finite_time_not():
    """The sig^q term makes the settling time bounded whatever the start; without it
    (the finite-time observer of Remark 3) a far start takes much longer."""
    far = [1e3, -1e3, 1e3]
    fixed = settle_time(far)
    finite = settle_time(far, k2=0.0, t_end=60.0)
    assert fixed is not None and finite is not None
    assert finite > 5 * fixed


def test_estimate_equals_disturbance_after_settling():
    """After Pi slides on 0 the estimate's average equals W (the sgn term's equivalent value)."""
    pi = np.zeros(3)
    dt = 1e-5
    hist = []
    for n in range(20_000):
        w_hat = observer_estimate(pi, K1, K2, K3, P, Q, 0, 0.01)
        pi = pi + dt * (W - w_hat)
        if n > 10_000:
            hist.append(w_hat)
    # averaging 0.1 s of chattering estimate: the mean is W to the chatter's resolution
    np.testing.assert_allclose(np.mean(hist, axis=0), W, atol=2e-3)
