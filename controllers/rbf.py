"""The RBF network of Eqs 16-19 and 24 in equations, shared by the position and the stiffness
controller (controllers/estimated_force.py, controllers/stiffness.py).

    u_RBF = W^T H                                           (Eq 16)
    h_n   = exp(-||X - D_n||^2 / (2 sigma^2))               (Eq 17, the squared norm)
    X     = [e, de/dt]                                      (Eq 18)
    W    <- W + alpha s H                                   (Eq 24, per sample)

The printed Eq 17 has the unsquared norm; the squared norm is the Gaussian RBF meant
(docs/reading.md). Learning, Eq 24: W <- W + alpha s H per sample (`rbf_continuous` = 0, what
makes the loop act within seconds) or W <- W + alpha s H period (1, the continuous-time law
integrated over a sample). `rbf_limit` > 0 bounds |u_RBF| (Eq 15 assumes |psi u_RBF| <= aleph_1)
by scaling W back at every sample; 0 leaves it unbounded. Learning is suspended where `learning`
is 0 (anti-windup).
"""

from __future__ import annotations

import sympy as sp

from smarobot.models import Memory, Param, vector
from smarobot.models.functions import maximum, unit_step

# Table 3: nine centres D_1..D_9 on the diagonal of the (e, de/dt) plane, width 35.
CENTRES = ((-5.0, -5.0), (-2.5, -2.5), (-1.0, -1.0), (-0.5, -0.5), (0.0, 0.0),
           (0.5, 0.5), (1.0, 1.0), (2.5, 2.5), (5.0, 5.0))
N_CENTRES = len(CENTRES)


def rbf_params(e_unit: str, de_unit: str) -> dict:
    """The centres D_n (two vectors: D_e, D_de) and the width sigma, Table 3."""
    return {**vector("D_e", N_CENTRES, Param([c[0] for c in CENTRES], e_unit,
                                             "RBF centre D_n, error coordinate (Table 3)")),
            **vector("D_de", N_CENTRES, Param([c[1] for c in CENTRES], de_unit,
                                              "RBF centre D_n, error-rate coordinate (Table 3)")),
            "sigma": Param(35.0, "1", "RBF width sigma (Table 3)", min=1e-9),
            "rbf_continuous": Param(0.0, "1", "Eq 24 learning: 0 per sample, 1 multiplied by the period "
                                    "(continuous-time law)", min=0.0, max=1.0),
            "rbf_limit": Param(0.0, "1", "bound on abs(u_RBF) by scaling W back (Eq 15); 0: unbounded", min=0.0)}


def rbf_memories() -> dict:
    """The weights W (Eq 16), zero at the start."""
    return vector("w", N_CENTRES, Memory(0.0, "1", "RBF weight W_n (Eq 16)"))


def hidden(e, de, D_e, D_de, sigma) -> list:
    """H = [h_1 .. h_9], Eq 17 with X = [e, de/dt] (Eq 18)."""
    k = 1 / (2 * sigma * sigma)
    return [sp.exp(-((e - a) ** 2 + (de - b) ** 2) * k) for a, b in zip(D_e, D_de)]


def output(W, H):
    """u_RBF = W^T H (Eq 16)."""
    return sp.Add(*[w * h for w, h in zip(W, H)])


def learn(W, H, s, rate, period, continuous, limit, learning) -> list:
    """W after Eq 24: W + alpha s H (times the period if `continuous` = 1), where `learning` = 1
    (0 holds W); then, when limit > 0, scaled back so that |W^T H| <= limit.

    Flags are 0/1 numbers multiplying terms (1 x = x and x + 0 = x exactly), not conditions:
    a condition on an expression that holds a Piecewise makes SymPy fold and simplify it."""
    gain = rate * s * (continuous * period + (1 - continuous))
    new = [w + learning * (gain * h) for w, h in zip(W, H)]
    u = output(new, H)
    size = maximum(maximum(u, -u), limit)        # |u| without sp.Abs, which expands its argument
    scale = sp.Piecewise((limit / size, limit > 0), (1, True))
    return [w * scale for w in new]


def is_positive(value):
    """1 if value > 0 else 0, as a number (models/functions.py unit_step)."""
    return 1 - unit_step(-value)


def at_least(value, bound):
    """1 if value >= bound else 0, as a number."""
    return unit_step(value - bound)
