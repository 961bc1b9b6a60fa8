"""The SMA-3 stiffness subsystem: four Joule-heated wires whose phase sets the bending
stiffness (paper Eqs 1-11, Tables 1-2).

Readings of the paper (docs/reading.md section 2): the density is 6.5e-6 kg/mm^3; R3 is the
resistance of the series string of the four wires, so i^2 R3 heats the mass and
surface of all four; Table 1's transformation temperatures are A_s = 26.7, A_f = 45,
M_s = 39, M_f = 25.5 degC; a_A, a_M follow from Eq 6; Eq 11 applies to a cooling that
starts from an incomplete heating (xi > 0 at the reversal).
"""

from __future__ import annotations

import sympy as sp

from .block import RISING, Block, Memory, Param, Port, State, When
from .functions import maximum, minimum, on_branch
from .sma import anchor_cooling, anchor_heating, clip, xi_cooling, xi_heating

N_WIRES = 4   # the robot has four SMA-3 wires (paper section 1); structure, not a parameter


class StiffnessHeat(Block):
    """Temperature of the four SMA-3 wires (Eqs 1-3).

    N m c(T) dT/dt = P - h(T) N A (T - T_amb),  m = rho pi d^2 L/4,  A = pi d L,  N = 4
    P = i^2 R3 (current drive) or V^2/R3 (voltage drive, the closed-loop stiffness control)

    h and c take their heating or cooling branch (Eqs 2-3) by the sign of dT/dt. With the
    paper's coefficients that rule can contradict itself: after a drop of the current the
    heating branch may give dT/dt < 0 while the cooling branch (lower h and c) gives
    dT/dt > 0. Such a state sits on the switching surface, and the consistent (Filippov)
    solution slides along it: dT/dt = 0 until one branch agrees with its own sign. So with
    r_h, r_c the rates of the two branches, on the heating branch dT/dt = r_h if r_h >= 0,
    0 if r_c >= 0 > r_h; the branch switches to cooling once both are below -rate_band
    (and back once both are above it). T_max, the maximum temperature before cooling, is
    memorised at the heating -> cooling reversal.
    """

    params = {
        "rho": Param(6500.0, "kg/m3", "density of SMA-3 (Table 1, read as 6.5e-6 kg/mm3)", min=1e3, max=2e4),
        "d": Param(0.5e-3, "m", "SMA-3 wire diameter d_3 (Table 1)", min=1e-5, max=1e-2),
        "L": Param(0.1, "m", "SMA-3 wire length L_3 (Table 1)", min=1e-3, max=10.0),
        "a1": Param(280.0, "W/(m2.K)", "h(T) heating: a1 - a2 T (Table 2)", min=0.0, max=1e4),
        "a2": Param(0.5, "W/(m2.K2)", "h(T) heating slope (Table 2)", min=-10.0, max=10.0),
        "a3": Param(250.0, "W/(m2.K)", "h(T) cooling: a3 + a4 erf((T - a5)/a6) (Table 2)", min=0.0, max=1e4),
        "a4": Param(260.0, "W/(m2.K)", "h(T) cooling amplitude (Table 2)", min=0.0, max=1e4),
        "a5": Param(48.0, "degC", "h(T) cooling centre temperature (Table 2)", min=-50.0, max=200.0),
        "a6": Param(20.0, "K", "h(T) cooling width (Table 2)", min=1e-3, max=1e3),
        "b1": Param(2300.0, "J/(kg.K)", "c(T) heating: b1 + b2 erf((T - b3)/b4) (Table 2)", min=10.0, max=1e5),
        "b2": Param(100.0, "J/(kg.K)", "c(T) heating amplitude (Table 2)", min=-1e4, max=1e4),
        "b3": Param(38.0, "degC", "c(T) heating centre temperature (Table 2)", min=-50.0, max=200.0),
        "b4": Param(5.0, "K", "c(T) heating width (Table 2)", min=1e-3, max=1e3),
        "b5": Param(30.5, "J/(kg.K2)", "c(T) cooling: b5 T_max - b6 (Table 2)", min=0.0, max=1e3),
        "b6": Param(526.0, "J/(kg.K)", "c(T) cooling offset (Table 2)", min=-1e4, max=1e4),
        "drive": Param(0.0, "1", "0: driven by the current i, 1: by the voltage V", min=0.0, max=1.0),
        "rate_band": Param(1e-4, "K/s", "dT/dt band of the heating/cooling switch (no chattering)", min=0.0, max=10.0),
    }
    inputs = {"i": Port("A", "heating current i_SMA-3 (current drive)", min=0.0, max=3.0),
              "V": Port("V", "heating voltage command V_SMA-3 (voltage drive; negative acts as 0)",
                        min=-100.0, max=100.0),
              "R": Port("Ohm", "resistance R3 of the four-wire string"),
              "T_amb": Port("degC", "ambient temperature")}
    outputs = {"T": Port("degC", "SMA-3 temperature"), "heating": Port("1", "1 on the heating branch"),
               "P": Port("W", "Joule heating power")}
    states = {"T": State(25.0, "degC", "SMA-3 temperature", min=-50.0)}
    memories = {"heating": Memory(1.0, "1", "1 on the heating branch (dT/dt >= 0), 0 cooling"),
                "T_max": Memory(25.0, "degC", "temperature at the last heating-to-cooling reversal")}

    @staticmethod
    def power(u, p):
        v = maximum(u.V, 0)
        return p.drive * v**2 / u.R + (1 - p.drive) * u.i**2 * u.R

    def branch_rates(self, x, u, p):
        """dT/dt with the heating and with the cooling coefficients (Eqs 1-3)."""
        mass = sp.pi * p.d**2 * p.L / 4 * p.rho
        area = sp.pi * p.d * p.L
        h_heat = p.a1 - p.a2 * x.T                                   # Eq 2
        h_cool = p.a3 + p.a4 * sp.erf((x.T - p.a5) / p.a6)
        c_heat = p.b1 + p.b2 * sp.erf((x.T - p.b3) / p.b4)           # Eq 3
        c_cool = p.b5 * x.T_max - p.b6
        net = lambda h: self.power(u, p) - h * N_WIRES * area * (x.T - u.T_amb)  # noqa: E731
        return net(h_heat) / (N_WIRES * mass * c_heat), net(h_cool) / (N_WIRES * mass * c_cool)   # Eq 1

    def rate(self, x, u, p):
        r_h, r_c = self.branch_rates(x, u, p)
        on_heating = sp.Piecewise((r_h, r_h >= 0), (0, r_c >= 0), (r_h, True))
        on_cooling = sp.Piecewise((r_c, r_c < 0), (0, r_h < 0), (r_c, True))
        return x.heating * on_heating + (1 - x.heating) * on_cooling

    def deriv(self, t, x, u, p):
        return {"T": self.rate(x, u, p)}

    def output(self, t, x, u, p):
        return {"T": x.T, "heating": x.heating, "P": self.power(u, p)}

    def events(self, t, x, u, p):
        r_h, r_c = self.branch_rates(x, u, p)
        # heating -> cooling when both rates are below -band, cooling -> heating when both above +band
        against = x.heating * -maximum(r_h, r_c) + (1 - x.heating) * minimum(r_h, r_c)
        return [When(against - p.rate_band, RISING,
                     {"heating": 1 - x.heating, "T_max": x.heating * x.T + (1 - x.heating) * x.T_max},
                     name="reversal")]


class StiffnessPhase(Block):
    """Martensite fraction of SMA-3 with major and minor hysteresis (Eqs 4-6, 11), sigma = 0.

    Heating and cooling follow the cosine branches through the last reversal point (xi is
    continuous). A cooling that starts from an incomplete heating (xi_r > 0) starts its
    transformation at M_s + f(xi_r), Eq 11, f = g4 xi^4 + g3 xi^3 + g2 xi^2 + g1 xi + g0.
    The branch follows the thermal block's `heating` flag, taken over by an event.
    """

    params = {
        "A_s": Param(26.7, "degC", "austenite start (Table 1)", min=-50.0, max=200.0),
        "A_f": Param(45.0, "degC", "austenite finish (Table 1, printed as a second 'start')", min=-50.0, max=200.0),
        "M_s": Param(39.0, "degC", "martensite start (Table 1, printed as 'M_f')", min=-50.0, max=200.0),
        "M_f": Param(25.5, "degC", "martensite finish (Table 1)", min=-50.0, max=200.0),
        "g4": Param(21.8, "K", "Eq 11 f(xi) coefficient (Table 2)", min=-100.0, max=100.0),
        "g3": Param(-32.6, "K", "Eq 11 f(xi) coefficient (Table 2)", min=-100.0, max=100.0),
        "g2": Param(17.2, "K", "Eq 11 f(xi) coefficient (Table 2)", min=-100.0, max=100.0),
        "g1": Param(2.5, "K", "Eq 11 f(xi) coefficient (Table 2)", min=-100.0, max=100.0),
        "g0": Param(1.9, "K", "Eq 11 f(xi) coefficient (Table 2)", min=-100.0, max=100.0),
    }
    inputs = {"T": Port("degC", "SMA-3 temperature"), "heating": Port("1", "heating-branch flag")}
    outputs = {"xi": Port("1", "martensite fraction of SMA-3"),
               "M_s_minor": Port("degC", "martensite start of the current cooling branch (Eq 11)")}
    memories = {
        "branch": Memory(1.0, "1", "1 heating branch, 0 cooling branch"),
        "xi_M": Memory(1.0, "1", "heating-branch anchor (Eq 4 xi_M)"),
        "xi_A": Memory(0.0, "1", "cooling-branch anchor (Eq 5 xi_A)"),
        "xi_r": Memory(0.0, "1", "martensite fraction at the last heating-to-cooling reversal"),
    }

    def m_s_minor(self, xi_r, p):
        f = p.g4 * xi_r**4 + p.g3 * xi_r**3 + p.g2 * xi_r**2 + p.g1 * xi_r + p.g0          # Eq 11
        return p.M_s + sp.Piecewise((f, xi_r > 0), (0, True))

    def fraction(self, x, u, p):
        heating = xi_heating(u.T, x.xi_M, p.A_s, p.A_f)
        cooling = xi_cooling(u.T, x.xi_A, self.m_s_minor(x.xi_r, p), p.M_f)
        return on_branch(x.branch, heating, cooling)

    def output(self, t, x, u, p):
        return {"xi": self.fraction(x, u, p), "M_s_minor": self.m_s_minor(x.xi_r, p)}

    def events(self, t, x, u, p):
        xi = self.fraction(x, u, p)
        to_heat = u.heating                       # 1: the new branch is heating, 0: cooling
        # the anchors are kept in [0, 1]; inside the major loop they are anyway
        xi_A = clip(anchor_cooling(u.T, xi, self.m_s_minor(xi, p), p.M_f), 0, 1)
        xi_M = clip(anchor_heating(u.T, xi, p.A_s, p.A_f), 0, 1)
        return [When(sp.Abs(u.heating - x.branch) - sp.Rational(1, 2), RISING, {
            "branch": u.heating,
            "xi_M": to_heat * xi_M + (1 - to_heat) * x.xi_M,
            "xi_A": (1 - to_heat) * xi_A + to_heat * x.xi_A,
            "xi_r": (1 - to_heat) * xi + to_heat * x.xi_r,
        }, name="reversal")]


class StiffnessWires(Block):
    """Young's modulus and resistance of SMA-3 (Eqs 8-9).

    E3 = xi E_M + (1 - xi) E_A
    R3 = (xi R_M + (1 - xi) R_A)(1 + alpha_R (T - T_amb))
    The temperature coefficient alpha_R (not in the paper) gives the R3-E3 hysteresis of
    Fig. 11; with alpha_R = 0, R3 and E3 are linearly related (docs/reading.md item 14).
    """

    params = {
        "E_M": Param(25e9, "Pa", "Young's modulus of SMA-3 in martensite (Table 1)", min=1e9, max=2e11),
        "E_A": Param(44e9, "Pa", "Young's modulus of SMA-3 in austenite (Table 1)", min=1e9, max=2e11),
        "R_M": Param(4.013, "Ohm", "resistance of the four-wire string in martensite (Table 2)", min=1e-3, max=1e3),
        "R_A": Param(3.551, "Ohm", "resistance of the four-wire string in austenite (Table 2)", min=1e-3, max=1e3),
        "alpha_R": Param(2.5e-4, "1/K", "temperature coefficient of the resistance", min=-1e-2, max=1e-2),
    }
    inputs = {"xi": Port("1", "martensite fraction"), "T": Port("degC", "SMA-3 temperature"),
              "T_amb": Port("degC", "reference (ambient) temperature")}
    outputs = {"E": Port("Pa", "Young's modulus E3 of SMA-3"), "R": Port("Ohm", "resistance R3 of the string")}

    def output(self, t, x, u, p):
        return {"E": u.xi * p.E_M + (1 - u.xi) * p.E_A,                                     # Eq 8
                "R": (u.xi * p.R_M + (1 - u.xi) * p.R_A) * (1 + p.alpha_R * (u.T - u.T_amb))}  # Eq 9


class BendingStiffness(Block):
    """S_b = E1 I1 + 4 E3 I3 (Eq 10): SMA-1 backbone plus the four SMA-3 wires."""

    params = {
        "E1": Param(56e9, "Pa", "Young's modulus of the SMA-1 backbone (Table 1)", min=1e9, max=2e11),
        "I1": Param(6.359e-15, "m4", "moment of inertia constant of SMA-1 (Table 1: 6.359e-3 mm4)", min=1e-18, max=1e-9),
        "I3": Param(3.066e-15, "m4", "moment of inertia constant of SMA-3 (Table 1: 3.066e-3 mm4)", min=1e-18, max=1e-9),
    }
    inputs = {"E3": Port("Pa", "Young's modulus of SMA-3")}
    outputs = {"S_b": Port("N.m2", "bending stiffness of the robot")}

    def output(self, t, x, u, p):
        return {"S_b": p.E1 * p.I1 + N_WIRES * u.E3 * p.I3}
