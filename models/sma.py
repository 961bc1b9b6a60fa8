"""Shape-memory-alloy relations shared by the SMA-3 stiffness wires and the SMA-2 tendon.

The cosine phase kinetics of Liang and Rogers (paper Eqs 4-6) on a temperature-like
argument theta (the wire temperature for SMA-3, the stress-shifted temperature
theta = T - sigma/C for SMA-2), with the branch passing through the last reversal
point so that the martensite fraction is continuous across reversals (the rule of
Elahinia and Gilardi; docs/reading.md 1.2):

    heating:  xi = 1/2 xi_M (k_A(theta) + 1),               k_A = cos(a_A clip(theta - A_s, 0, A_f - A_s))
    cooling:  xi = 1/2 (1 - xi_A) k_M(theta) + 1/2 (1 + xi_A), k_M = cos(a_M clip(theta - M_f, 0, M_s - M_f))
    a_A = pi/(A_f - A_s),  a_M = pi/(M_s - M_f)                                           (Eq 6)

At a reversal (theta_r, xi_r) the new branch's anchor is chosen so that it passes
through that point:  xi_M = 2 xi_r/(k_A(theta_r) + 1),
xi_A = (2 xi_r - 1 - k_M(theta_r))/(1 - k_M(theta_r)). SMA-3 uses these anchors.

SMA-2 (actuator.TendonPhase) uses the shapes H = (k_A + 1)/2 and K = (k_M + 1)/2 with a branch
through two points, its origin and the return point it aims at: xi = xi_t + g (S(theta) - S(theta_t)),
g = branch_gain(...). Through a pure phase as the return point that is the anchored branch above.
"""

from __future__ import annotations

import sympy as sp

from .functions import maximum, minimum

TINY = 1e-12      # guards the anchor formulas where the curve is flat (xi is 0 or 1 there)
SHAPE_TINY = 1e-9   # two points closer than this in H or K span no transformation


def clip(v, lo, hi):
    return minimum(maximum(v, lo), hi)


def k_austenite(theta, A_s, A_f):
    """k_A(theta) of the heating (martensite -> austenite) branch, 1 below A_s, -1 above A_f."""
    return sp.cos(sp.pi / (A_f - A_s) * clip(theta - A_s, 0, A_f - A_s))


def k_martensite(theta, M_s, M_f):
    """k_M(theta) of the cooling (austenite -> martensite) branch, 1 below M_f, -1 above M_s."""
    return sp.cos(sp.pi / (M_s - M_f) * clip(theta - M_f, 0, M_s - M_f))


def xi_heating(theta, xi_M, A_s, A_f):
    """Eq 4 (with b_A sigma carried in theta): martensite fraction on a heating branch."""
    return xi_M * (k_austenite(theta, A_s, A_f) + 1) / 2


def xi_cooling(theta, xi_A, M_s, M_f):
    """Eq 5: martensite fraction on a cooling branch."""
    return (1 - xi_A) * k_martensite(theta, M_s, M_f) / 2 + (1 + xi_A) / 2


def dxi_heating(theta, xi_M, A_s, A_f):
    """d xi / d theta on a heating branch (zero outside [A_s, A_f], continuous at its ends)."""
    a = sp.pi / (A_f - A_s)
    return -xi_M * a * sp.sin(a * clip(theta - A_s, 0, A_f - A_s)) / 2


def dxi_cooling(theta, xi_A, M_s, M_f):
    """d xi / d theta on a cooling branch (zero outside [M_f, M_s])."""
    a = sp.pi / (M_s - M_f)
    return -(1 - xi_A) * a * sp.sin(a * clip(theta - M_f, 0, M_s - M_f)) / 2


def anchor_heating(theta_r, xi_r, A_s, A_f):
    """xi_M of the heating branch through (theta_r, xi_r)."""
    return 2 * xi_r / maximum(k_austenite(theta_r, A_s, A_f) + 1, TINY)


def anchor_cooling(theta_r, xi_r, M_s, M_f):
    """xi_A of the cooling branch through (theta_r, xi_r)."""
    k = k_martensite(theta_r, M_s, M_f)
    return (2 * xi_r - 1 - k) / maximum(1 - k, TINY)


def heating_shape(theta, A_s, A_f):
    """H(theta) = (k_A + 1)/2 of the heating branches: 1 below A_s, 0 above A_f."""
    return (k_austenite(theta, A_s, A_f) + 1) / 2


def cooling_shape(theta, M_s, M_f):
    """K(theta) = (k_M + 1)/2 of the cooling branches: 0 above M_s, 1 below M_f."""
    return (k_martensite(theta, M_s, M_f) + 1) / 2


def heating_slope(theta, A_s, A_f):
    """dH/d theta (zero outside [A_s, A_f], continuous at its ends)."""
    return dxi_heating(theta, 1, A_s, A_f)


def cooling_slope(theta, M_s, M_f):
    """dK/d theta (zero outside [M_f, M_s])."""
    return dxi_cooling(theta, 0, M_s, M_f)


def shape_inverse(xi, theta_1, theta_0):
    """theta at which a major branch has fraction xi, from theta_1 (xi = 1) to theta_0 (xi = 0): the
    inverse of the cosine shape of either kind, heating (A_s, A_f) or cooling (M_f, M_s)."""
    return theta_1 + (theta_0 - theta_1) * sp.acos(clip(2 * xi - 1, -1, 1)) / sp.pi


def branch_gain(xi_o, shape_o, xi_t, shape_t):
    """Gain g of the branch xi = xi_t + g (S(theta) - S(theta_t)) through an origin and a target.

    S is H for a heating branch, K for a cooling one; (xi_o, S_o) is where the branch starts,
    (xi_t, S_t) the return point it aims at. A target the shape cannot reach (S_o = S_t: both
    points on the same flat part of S) gives a flat branch, g = 0. g >= 0 on both kinds.
    """
    ds = shape_o - shape_t
    spans = maximum(ds, -ds) > SHAPE_TINY          # |ds| (Abs of an acos-bearing ds prints as conjugate)
    return sp.Piecewise((maximum((xi_o - xi_t) / sp.Piecewise((ds, spans), (1, True)), 0), spans), (0, True))
