"""The shared SMA kinetics: branches, their slopes, and anchors through a reversal point."""

import numpy as np
import pytest
import sympy as sp

from smarobot.models import sma

th, xi = sp.symbols("theta xi", real=True)
A_s, A_f, M_s, M_f = 26.7, 45.0, 39.0, 25.5


def f(expr, **values):
    return float(expr.subs({sp.Symbol(k, real=True): v for k, v in values.items()}))


def test_major_branches_end_in_pure_phases():
    heat = sma.xi_heating(th, 1.0, A_s, A_f)
    cool = sma.xi_cooling(th, 0.0, M_s, M_f)
    assert f(heat, theta=A_s - 1) == 1.0 and f(heat, theta=A_f + 1) == pytest.approx(0.0, abs=1e-15)
    assert f(cool, theta=M_s + 1) == pytest.approx(0.0, abs=1e-15) and f(cool, theta=M_f - 1) == 1.0
    assert f(heat, theta=(A_s + A_f) / 2) == pytest.approx(0.5)


def test_eq6_coefficients():
    assert np.pi / (A_f - A_s) == pytest.approx(0.17, abs=0.005)      # paper: a_A = 0.17
    assert np.pi / (M_s - M_f) == pytest.approx(0.23, abs=0.005)      # paper: a_M = 0.23


@pytest.mark.parametrize("theta_r, xi_r", [(30.0, 0.9), (35.0, 0.6), (28.0, 0.99), (44.0, 0.05)])
def test_anchored_branches_pass_through_the_reversal(theta_r, xi_r):
    xi_M = f(sma.anchor_heating(th, xi, A_s, A_f), theta=theta_r, xi=xi_r)
    xi_A = f(sma.anchor_cooling(th, xi, M_s + 5, M_f), theta=theta_r, xi=xi_r)
    assert f(sma.xi_heating(th, xi_M, A_s, A_f), theta=theta_r) == pytest.approx(xi_r, rel=1e-12)
    assert f(sma.xi_cooling(th, xi_A, M_s + 5, M_f), theta=theta_r) == pytest.approx(xi_r, rel=1e-12)


def test_slopes_are_the_derivatives_of_the_branches():
    for theta in (27.0, 33.3, 40.0, 44.9):
        h = 1e-6
        num = (f(sma.xi_heating(th, 0.8, A_s, A_f), theta=theta + h)
               - f(sma.xi_heating(th, 0.8, A_s, A_f), theta=theta - h)) / (2 * h)
        assert f(sma.dxi_heating(th, 0.8, A_s, A_f), theta=theta) == pytest.approx(num, rel=1e-6)
        num = (f(sma.xi_cooling(th, 0.2, M_s, M_f), theta=theta + h)
               - f(sma.xi_cooling(th, 0.2, M_s, M_f), theta=theta - h)) / (2 * h)
        assert f(sma.dxi_cooling(th, 0.2, M_s, M_f), theta=theta) == pytest.approx(num, rel=1e-6, abs=1e-12)


def test_shapes_and_slopes():
    """H and K run from one pure phase to the other; the slopes are their derivatives."""
    H, K = sma.heating_shape(th, A_s, A_f), sma.cooling_shape(th, M_s, M_f)
    assert f(H, theta=A_s - 1) == 1.0 and f(H, theta=A_f + 1) == pytest.approx(0.0, abs=1e-15)
    assert f(K, theta=M_s + 1) == pytest.approx(0.0, abs=1e-15) and f(K, theta=M_f - 1) == 1.0
    h = 1e-6
    for theta in (27.0, 30.0, 36.0, 44.0):
        assert f(sma.heating_slope(th, A_s, A_f), theta=theta) == pytest.approx(
            (f(H, theta=theta + h) - f(H, theta=theta - h)) / (2 * h), rel=1e-6)
        assert f(sma.cooling_slope(th, M_s, M_f), theta=theta) == pytest.approx(
            (f(K, theta=theta + h) - f(K, theta=theta - h)) / (2 * h), rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("theta_o, xi_o, theta_t, xi_t", [
    (30.0, 0.9, 40.0, 0.3),        # a heating minor branch to an interior return point
    (20.0, 1.0, 1000.0, 0.0),      # the major heating branch (the return point is pure austenite)
    (41.0, 0.6, 29.0, 0.95),       # a cooling minor branch
])
def test_branch_gain_joins_origin_and_return_point(theta_o, xi_o, theta_t, xi_t):
    heating = theta_t > theta_o
    shape = sma.heating_shape(th, A_s, A_f) if heating else sma.cooling_shape(th, M_s, M_f)
    s_o, s_t = f(shape, theta=theta_o), f(shape, theta=theta_t)
    g = float(sma.branch_gain(xi_o, s_o, xi_t, s_t))
    assert g >= 0
    assert xi_t + g * (s_o - s_t) == pytest.approx(xi_o, rel=1e-12)


def test_branch_gain_of_an_unreachable_return_point_is_flat():
    """Both points on a flat part of the shape (no transformation between them): g = 0, not 0/0."""
    assert float(sma.branch_gain(0.8, 1.0, 0.3, 1.0)) == 0.0
    assert float(sma.branch_gain(0.3, 0.5, 0.8, 0.5 + 1e-12)) == 0.0
