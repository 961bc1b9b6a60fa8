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


def test_branch_switch_indicator():
    heating, rate = sp.symbols("h r", real=True)
    z = sma.branch_switch(heating, rate, 0.1)
    assert f(z, h=1, r=-0.2) > 0 and f(z, h=1, r=-0.05) < 0 and f(z, h=1, r=0.5) < 0
    assert f(z, h=0, r=0.2) > 0 and f(z, h=0, r=0.05) < 0 and f(z, h=0, r=-0.5) < 0
