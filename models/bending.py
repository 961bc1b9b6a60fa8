"""The bending backbone: moment balance with the time-varying stiffness, and the tip
position of a constant-curvature arc (paper Eqs 10 and 12)."""

from __future__ import annotations

import sympy as sp

from .block import Block, Param, Port, State


class ConstantCurvatureBend(Block):
    """J beta'' + c beta' + (S_b / L) beta = M   (dynamic form of Eq 10; docs/reading.md)

    The quasi-static limit is Eq 10, F_d d = S_b beta / L. The tip position of the arc is
    x = (L/beta)(1 - cos beta) (Eq 12 without the extraction's 2 pi), in mm.
    """

    params = {
        "L": Param(0.1, "m", "length of the robot (Table 1)", min=1e-3, max=10.0),
        "J": Param(1.0e-5, "kg.m2", "effective rotational inertia", min=1e-9, max=1.0),
        "c": Param(2.1e-4, "N.m.s/rad", "effective rotational damping", min=0.0, max=1.0),
    }
    inputs = {"M": Port("N.m", "bending moment of the tendon"), "S_b": Port("N.m2", "bending stiffness")}
    outputs = {"beta": Port("rad", "bending angle"), "omega": Port("rad/s", "bending rate"),
               "x": Port("mm", "tip position of point B in the x direction")}
    states = {"beta": State(0.0, "rad", "bending angle"), "omega": State(0.0, "rad/s", "bending rate")}

    def deriv(self, t, x, u, p):
        return {"beta": x.omega, "omega": (u.M - p.c * x.omega - u.S_b / p.L * x.beta) / p.J}

    def output(self, t, x, u, p):
        b = x.beta
        # (L/b)(1 - cos b) = 2 L sin^2(b/2)/b, with its series near b = 0 (no 0/0)
        arc = sp.Piecewise((p.L * (b / 2 - b**3 / 24), sp.Abs(b) < 1e-4), (2 * p.L * sp.sin(b / 2)**2 / b, True))
        return {"beta": b, "omega": x.omega, "x": 1000 * arc}
