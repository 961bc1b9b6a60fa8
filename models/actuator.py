"""The SMA-2 tendon actuator: the forward model the paper does not give (it only gives
its inverse, Eq 14). READING.md section 1 proposes it; this is that model.

    V ─► TendonHeat ─► T, dT/dt ─► TendonPhase ─► xi, sigma ─► Tendon ─► moment on the backbone
                 ▲          R(xi) ◄──┘    ▲  strain, strain rate ◄──┘ ◄── beta, d beta/dt

The stress and the martensite fraction depend on each other instantaneously (Liang-Rogers:
xi depends on theta = T - sigma/C, sigma on xi). That is resolved exactly in the rate
form of Eq 7: xi is a state, sigma is the algebraic constitutive law of xi, strain and T,
and d xi/dt is solved from the linear relation between the rates (never by lagging sigma,
whose loop gain of about 2 would make an explicit lag diverge; READING.md 1.5).
"""

from __future__ import annotations

import sympy as sp

from .block import RISING, Block, Memory, Param, Port, State, When
from .functions import maximum
from .sma import anchor_cooling, anchor_heating, branch_switch, clip, dxi_cooling, dxi_heating


class TendonHeat(Block):
    """Lumped temperature of the SMA-2 wire under a voltage (READING.md 1.3).

    m c dT/dt = V^2/R(xi) - h A (T - T_amb),  m = rho pi d^2 L/4,  A = pi d L

    One convection coefficient h for heating and cooling. (READING.md proposes h_heat and
    h_cool switched by the sign of dT/dt; that makes the steady temperature at a held
    voltage depend on the sign of an arbitrarily small dT/dt: the resistance change of a
    load-driven transformation flips it and the wire jumps by about 18 K. The inflection
    voltage of the cooling branch is matched with the transformation temperatures instead.)
    Latent heat is neglected.
    """

    params = {
        "d": Param(0.15e-3, "m", "SMA-2 wire diameter d_2 (Table 1)", min=1e-6),
        "L": Param(0.6, "m", "SMA-2 wire length L_2 (Table 1)", min=1e-4),
        "rho": Param(6450.0, "kg/m3", "SMA-2 density (Dynalloy Flexinol)", min=1.0),
        "c": Param(837.0, "J/(kg.K)", "SMA-2 specific heat (Dynalloy: 0.2 cal/(g K))", min=1.0),
        "h": Param(45.5, "W/(m2.K)", "convection coefficient of the wire in its guides", min=0.0),
    }
    inputs = {"V": Port("V", "voltage across the wire"), "R": Port("Ohm", "wire resistance"),
              "T_amb": Port("degC", "ambient temperature")}
    outputs = {"T": Port("degC", "SMA-2 temperature"), "T_dot": Port("K/s", "dT/dt of SMA-2"),
               "A_c": Port("m2", "cross-section of the wire"), "length": Port("m", "length of the wire")}
    states = {"T": State(25.0, "degC", "SMA-2 temperature", min=-50.0)}

    def rate(self, x, u, p):
        mass = p.rho * sp.pi * p.d**2 * p.L / 4
        area = sp.pi * p.d * p.L
        return (u.V**2 / u.R - p.h * area * (x.T - u.T_amb)) / (mass * p.c)

    def deriv(self, t, x, u, p):
        return {"T": self.rate(x, u, p)}

    def output(self, t, x, u, p):
        return {"T": x.T, "T_dot": self.rate(x, u, p), "A_c": sp.pi * p.d**2 / 4, "length": p.L}


class TendonPhase(Block):
    """Stress-dependent phase kinetics and constitutive law of SMA-2 (Eqs 4-7 for the tendon).

    theta = T - sigma/C                                       (the b sigma terms of Eqs 4-5)
    sigma = max(0, E(xi)(eps - eps_L xi) + Theta (T - T_amb)),  E(xi) = xi E_M + (1 - xi) E_A
    xi on the cosine branch through the last reversal (models/sma.py), so with
    F = d xi/d theta on that branch and s = 1 while the tendon is taut (0 slack):

        d sigma/dt = A_xi dxi/dt + E deps/dt + Theta dT/dt,   A_xi = (E_M - E_A)(eps - eps_L xi) - E eps_L
        d xi/dt    = F (dT/dt - s (Theta dT/dt + E deps/dt)/C) / (1 + s A_xi F / C)

    The denominator is >= 1 (A_xi <= 0, F <= 0). s is a memory switched by an event when
    the elastic stress crosses zero. As in the paper (Eqs 4-5) the branch is
    chosen by the sign of dT/dt (heating while dT/dt >= 0), with a band `rate_band`. So at
    a constant temperature a change of load moves xi along the current branch: the wire
    acts partly as a force source (READING.md 1.11), and a stiffer backbone lowers x.
    The anchors are kept in [0, 1], which keeps xi in [0, 1] inside the major loop.
    """

    params = {
        "A_s": Param(68.0, "degC", "SMA-2 austenite start (Flexinol LT)"),
        "A_f": Param(78.0, "degC", "SMA-2 austenite finish (Flexinol LT)"),
        "M_s": Param(66.2, "degC", "SMA-2 martensite start (calibrated: Eq 14 cooling inflection m1 = 3.7 V)"),
        "M_f": Param(56.2, "degC", "SMA-2 martensite finish (calibrated with M_s, Flexinol LT width 10 K)"),
        "C": Param(10.3e6, "Pa/K", "stress influence coefficient C_A = C_M", min=1.0),
        "E_M": Param(28e9, "Pa", "SMA-2 Young's modulus in martensite", min=1.0),
        "E_A": Param(75e9, "Pa", "SMA-2 Young's modulus in austenite", min=1.0),
        "eps_L": Param(0.05, "1", "maximum recoverable strain", min=0.0, max=0.2),
        "Theta": Param(0.0, "Pa/K", "thermal expansion factor of Eq 7"),
        "R_M": Param(30.7, "Ohm", "SMA-2 resistance in martensite (Flexinol 0.006 in: 1.3 Ohm/in x 0.6 m)",
                     min=1e-6),
        "R_A": Param(27.2, "Ohm", "SMA-2 resistance in austenite", min=1e-6),
        "rate_band": Param(0.05, "K/s", "dT/dt band of the heating/cooling branch switch", min=0.0),
    }
    inputs = {"T": Port("degC", "SMA-2 temperature"), "T_dot": Port("K/s", "dT/dt of SMA-2"),
              "eps": Port("1", "tendon strain"), "eps_dot": Port("1/s", "tendon strain rate"),
              "T_amb": Port("degC", "ambient (stress-free reference) temperature")}
    outputs = {"xi": Port("1", "martensite fraction of SMA-2"), "sigma": Port("Pa", "tendon stress"),
               "R": Port("Ohm", "SMA-2 resistance"), "theta": Port("degC", "stress-shifted temperature")}
    states = {"xi": State(1.0, "1", "martensite fraction of SMA-2", min=0.0, max=1.0)}
    memories = {"branch": Memory(1.0, "1", "1 on a heating branch, 0 on a cooling branch"),
                "xi_M": Memory(1.0, "1", "heating-branch anchor"),
                "xi_A": Memory(0.0, "1", "cooling-branch anchor"),
                "taut": Memory(0.0, "1", "1 while the tendon is taut (switched by an event)")}

    def modulus(self, x, p):
        return x.xi * p.E_M + (1 - x.xi) * p.E_A

    def elastic(self, x, u, p):
        return self.modulus(x, p) * (u.eps - p.eps_L * x.xi) + p.Theta * (u.T - u.T_amb)

    def stress(self, x, u, p):
        return x.taut * maximum(self.elastic(x, u, p), 0)

    def theta(self, x, u, p):
        return u.T - self.stress(x, u, p) / p.C

    def deriv(self, t, x, u, p):
        th = self.theta(x, u, p)
        F = (x.branch * dxi_heating(th, x.xi_M, p.A_s, p.A_f)
             + (1 - x.branch) * dxi_cooling(th, x.xi_A, p.M_s, p.M_f))
        s = x.taut
        a_xi = (p.E_M - p.E_A) * (u.eps - p.eps_L * x.xi) - self.modulus(x, p) * p.eps_L
        theta_rate = u.T_dot - s * (p.Theta * u.T_dot + self.modulus(x, p) * u.eps_dot) / p.C
        rate = F * theta_rate / (1 + s * a_xi * F / p.C)
        # xi stays in [0, 1] also between integrator error and the branch's end
        return {"xi": sp.Piecewise((0, sp.And(x.xi >= 1, rate > 0)), (0, sp.And(x.xi <= 0, rate < 0)), (rate, True))}

    def output(self, t, x, u, p):
        return {"xi": x.xi, "sigma": self.stress(x, u, p), "R": x.xi * p.R_M + (1 - x.xi) * p.R_A,
                "theta": self.theta(x, u, p)}

    def events(self, t, x, u, p):
        th = self.theta(x, u, p)
        to_heat = 1 - x.branch
        return [When(branch_switch(x.branch, u.T_dot, p.rate_band), RISING, {
            "branch": to_heat,
            "xi_M": to_heat * clip(anchor_heating(th, x.xi, p.A_s, p.A_f), 0, 1) + (1 - to_heat) * x.xi_M,
            "xi_A": (1 - to_heat) * clip(anchor_cooling(th, x.xi, p.M_s, p.M_f), 0, 1) + to_heat * x.xi_A,
        }, name="reversal"),
            # taut <-> slack: the rate law changes form, so the switch is an event (not a kink)
            When(self.elastic(x, u, p), 0, {"taut": 1 - x.taut}, name="taut")]


class Tendon(Block):
    """The U-shaped SMA-2 tendon at lever d (READING.md 1.6).

    n_legs legs of l_leg = L_2/n_legs in parallel; constant-curvature bending shortens each by d beta:
        eps = eps_pre - d beta / l_leg,   F = n_legs A_c sigma,   moment M = F d
    With eps_pre = eps_L the wire is installed just taut and fully detwinned, robot straight.
    The wire's cross-section and length come from TendonHeat: one declaration of the wire.
    """

    params = {
        "d": Param(8e-3, "m", "lever of the pulling force (Table 1)", min=1e-6),
        "n_legs": Param(2.0, "1", "legs of the U in parallel", min=1.0),
        "eps_pre": Param(0.05, "1", "pre-strain of the straight robot (= eps_L: installed just taut)",
                         min=0.0, max=0.2),
    }
    inputs = {"beta": Port("rad", "bending angle"), "omega": Port("rad/s", "bending rate"),
              "sigma": Port("Pa", "tendon stress"), "A_c": Port("m2", "cross-section of the wire"),
              "length": Port("m", "length of the wire")}
    outputs = {"eps": Port("1", "tendon strain"), "eps_dot": Port("1/s", "tendon strain rate"),
               "F": Port("N", "tendon force F_d"), "M": Port("N.m", "moment on the backbone")}

    def output(self, t, x, u, p):
        force = p.n_legs * u.A_c * u.sigma
        l_leg = u.length / p.n_legs
        return {"eps": p.eps_pre - p.d * u.beta / l_leg, "eps_dot": -p.d * u.omega / l_leg,
                "F": force, "M": force * p.d}
