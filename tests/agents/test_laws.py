"""Shapes and signs of the formation error, virtual control, filter and control law."""

import numpy as np
import pytest

from zenform.agents.control_law import control_law, feedforward, formation_error, virtual_control
from zenform.agents.filter import filter_rate
from zenform.agents.sign import SGN, TANH, sgn, sig
from zenform.agents.trigger import inter_event_lower_bound, should_trigger

P, Q = 1 / 3, 3.0


def test_sig_is_odd_power_and_fast_paths_match_pow():
    z = np.linspace(-3, 3, 61)
    for r in (P, Q, 0.5, 1.7):
        np.testing.assert_allclose(sig(z, r), np.abs(z) ** r * np.sign(z), rtol=1e-14, atol=1e-300)
        np.testing.assert_allclose(sig(-z, r), -sig(z, r))


def test_tanh_is_smooth_sgn_limit():
    z = np.linspace(-1, 1, 2001)
    smooth = sgn(z, TANH, 0.01)
    assert np.max(np.abs(np.diff(smooth))) <= 0.1 + 1e-9   # slope <= 1/width: step 1e-3 moves it <= 0.1
    assert np.max(np.abs(np.diff(sgn(z, SGN, 0.01)))) >= 1.0  # sgn jumps at 0
    far = np.abs(z) > 0.1
    np.testing.assert_allclose(smooth[far], np.sign(z[far]), atol=1e-8)


def test_formation_error_eq9():
    x_i, s_i, x0 = np.array([1.0, 2, 3]), np.array([0.5, 0, 0]), np.array([0.1, 0.1, 0.1])
    a = np.array([1.0, 2.0])
    x_j = np.array([[0.0, 1, 1], [1, 1, 1]])
    s_j = np.array([[0.0, 0.5, 0], [0, 0, 0.5]])
    want = 1.5 * (x_i - s_i - x0) + sum(a[r] * (x_i - s_i - x_j[r] + s_j[r]) for r in range(2))
    np.testing.assert_allclose(formation_error(x_i, s_i, x0, 1.5, a, x_j, s_j), want)
    # the scalar per-axis form (the kernel's) gives the same as the vector form
    for c in range(3):
        assert formation_error(x_i[c], s_i[c], x0[c], 1.5, a, x_j[:, c], s_j[:, c]) == pytest.approx(want[c])


def test_virtual_control_opposes_error_and_q_term_dominates_far():
    e = np.array([-2.0, 0.05, 3.0])
    alpha = virtual_control(e, 0.0, 2.0, 40.0, 2.5, 2.5, 0.1, P, Q, 1.0, SGN, 0.01)
    assert np.all(np.sign(alpha) == -np.sign(e))
    finite = virtual_control(e, 0.0, 2.0, 40.0, 2.5, 2.5, 0.1, P, Q, 0.0, SGN, 0.01)
    assert abs(alpha[2]) > abs(finite[2])               # the sig^q term adds pull far away
    ff = feedforward(np.array([1.0]), np.array([[0.2, 0, 0]]), np.zeros((1, 3)), 1.0, np.zeros(3), 2.0, np.zeros(3))
    np.testing.assert_allclose(virtual_control(np.zeros(3), ff, 2.0, 40, 2.5, 2.5, 0.1, P, Q, 1.0, SGN, 0.01),
                               [0.1, 0, 0])             # zero error: alpha is the feed-forward / (d+b)


def test_filter_tracks_its_input():
    alpha = np.array([1.0, -1.0, 0.0])
    af = np.zeros(3)
    rate = filter_rate(af, alpha, 0.2, 0.1, P, Q, 1.0, SGN, 0.01)
    assert rate[0] > 0 and rate[1] < 0 and rate[2] == 0
    for _ in range(20000):                               # 0.2 s at 1e-5: several T_f
        af = af + 1e-5 * filter_rate(af, alpha, 0.2, 0.1, P, Q, 1.0, SGN, 0.01)
    np.testing.assert_allclose(af, alpha, atol=1e-3)


def test_control_law_signs():
    u = control_law(np.array([1.0, -1.0, 0.0]), np.zeros(3), np.zeros(3), 10, 0.5, 0.5, P, Q, 1.0, 0.5)
    assert u[0] < 0 < u[1] and u[2] == 0
    # it cancels the estimated disturbance: W_hat = g (0, 0, -9.8) asks for u_z = 9.8 / M
    u = control_law(np.zeros(3), np.array([0, 0, -9.8]), np.zeros(3), 10, 0.5, 0.5, P, Q, 1.0, 0.5)
    np.testing.assert_allclose(u, [0, 0, 19.6])


def test_trigger_eq11():
    x_c, v_c = np.zeros(3), np.zeros(3)
    assert not should_trigger(np.array([0.005, 0, 0]), np.zeros(3), x_c, v_c, 0.01, 0.01)
    assert should_trigger(np.array([0.006, 0.008, 0]), np.zeros(3), x_c, v_c, 0.01, 0.01)   # norm = 0.01
    assert should_trigger(np.zeros(3), np.array([0, 0, 0.02]), x_c, v_c, 0.01, 0.01)
    assert inter_event_lower_bound(0.01, 0.01, 0.5, 0.1) == pytest.approx(0.01)
