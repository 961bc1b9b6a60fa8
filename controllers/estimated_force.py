"""The paper's proposed position controller: feed-forward from the estimated bending force,
plus RBF and sliding-mode compensation (Eqs 12-24), as a sampled block."""

from __future__ import annotations

import sympy as sp

from smarobot.models import Memory, Param, Port, SampledBlock, assign, clip, elements, sat
from smarobot.models.sensors import PwmDriver

from . import rbf

_V_MAX = PwmDriver.params["V_max"].value


class EstimatedForceController(SampledBlock):
    """V_SMA-2 = f2(x, i_SMA-3, F_d) + psi (u_RBF + u_SMC)                         (Eqs 20, 23)

    beta_d  = p3 x_d^3 + p2 x_d^2 + p1 x_d + p0        [deg, x_d in mm]           (Eq 13)
    F_d     = beta_d S_b / (L d), S_b the estimated stiffness                      (Eq 10)
    f2      = n1 + n2 (F_d - n3)^3 heating, m1 + m2 (F_d - m3)^3 cooling          (Eq 14)
    u_SMC   = q s + eps sat(s / delta),  s = c e + de/dt                           (Eqs 21-22)
    u_RBF   = W^T H(e, de/dt), W <- W + alpha s H                                  (Eqs 16-19, 24)

    Signs: e = x_d - x (docs/reading.md; the printed e = x - x_d with positive gains would be
    positive feedback). de/dt = dx_d/dt - (xf(k) - xf(k-1))/period (the measured part is 0 at the
    first sample), so a reference step injects no derivative impulse. xf is x_meas through the
    same critically damped low-pass as the TDE's (controllers/tde.py: two backward-Euler stages of
    time constant `tau_f`, a = tau_f/(tau_f + period)), as long as the loop keeps a 6 dB gain
    margin (0.075 s); tau_f = 0 is the printed law, xf = x. e uses the unfiltered x. Without the
    filter one 12-bit ADC step (0.41 mm at 50 mm) moves de/dt by 8 mm/s and the command by
    psi q 8 = 0.43 V (docs/controllers.md, "The estimated-force controller as built here").

    The Eq 14 branch (same section): with `branch_by` = 1 (default) it follows the commanded motion, heating while x_d rises, cooling while it falls (by more than
    `branch_band_x` per sample), held otherwise; a change of the stiffness then moves F_d along
    the branch it is on and never jumps the feed-forward between branches. `branch_by` = 0 is the
    reading of Eq 14 by the estimated force: heating while F_d rises, cooling while it falls (by
    more than `branch_band` per sample), so each stiffness pulse at a held x_d flips the branch
    and jumps the feed-forward by n1 - m1. Heating at the first sample. The output is clipped to
    [V_min, V_max], the driver's range; the RBF learns after the output of the sample is formed,
    and not while the output is saturated in the direction of s (anti-windup, `anti_windup` = 1).
    The Eq 14 constants come from the runner's calibration of the plant (`calibrated`).
    """

    params = {
        "period": Param(0.05, "s", "sample period (the scenario's dt)", min=1e-6),
        "p3": Param(0.1e-3, "deg/mm3", "Eq 13 coefficient p3 (Table 3)"),
        "p2": Param(-0.70e-2, "deg/mm2", "Eq 13 coefficient p2 (Table 3)"),
        "p1": Param(1.277, "deg/mm", "Eq 13 coefficient p1 (Table 3)"),
        "p0": Param(-0.533, "deg", "Eq 13 coefficient p0 (Table 3)"),
        "n1": Param(4.4, "V", "Eq 14 heating branch n1 (Table 3; calibrated on the plant)"),
        "n2": Param(5.0, "V/N3", "Eq 14 heating branch n2 (Table 3; calibrated on the plant)"),
        "n3": Param(0.806, "N", "Eq 14 heating branch n3 (not in the paper; calibrated on the plant)"),
        "m1": Param(3.7, "V", "Eq 14 cooling branch m1 (Table 3; calibrated on the plant)"),
        "m2": Param(5.0, "V/N3", "Eq 14 cooling branch m2 (Table 3; calibrated on the plant)"),
        "m3": Param(0.768, "N", "Eq 14 cooling branch m3 (not in the paper; calibrated on the plant)"),
        "psi": Param(1.458e-2, "V.s/mm", "compensation gain psi, Eq 23 (Table 3)", tunable=True),
        "delta": Param(4.0, "mm/s", "boundary layer delta, Eq 21 (Table 3)", min=1e-12, tunable=True),
        "q": Param(3.7, "1", "sliding-mode gain q, Eq 21 (Table 3)", tunable=True),
        "eps": Param(0.01, "mm/s", "sliding-mode gain epsilon, Eq 21 (Table 3)", tunable=True),
        "c": Param(5.0, "1/s", "sliding-surface slope c, Eq 22 (Table 3)", tunable=True),
        "alpha": Param(0.01, "1", "RBF learning rate alpha, Eq 24 (Table 3)", tunable=True),
        **rbf.rbf_params("mm", "mm/s"),
        # Eq 24 is printed as a rate, dW/dt = alpha s H: integrated by Euler (docs/controllers.md)
        "rbf_continuous": Param(1.0, "1", "Eq 24 learning: 1 the rate dW/dt = alpha s H times the period "
                                          "(as printed), 0 once per sample", min=0.0, max=1.0),
        "L": Param(0.1, "m", "backbone length L, Eq 10 (Table 1)", min=1e-9),
        "d": Param(8e-3, "m", "tendon offset d, Eq 10 (Table 1)", min=1e-9),
        "V_min": Param(0.0, "V", "lowest voltage command (the driver's)", min=0.0),
        "V_max": Param(_V_MAX, "V", "highest voltage command (the driver's V_max)", min=0.0),
        "tau_f": Param(0.075, "s", "time constant of each stage of the critically damped low-pass on x_meas for "
                                  "de/dt (the TDE's filter): a 6 dB gain margin on the linearised heating loop "
                                  "kept, as for TDE's B_bar; 0: the printed law", min=0.0),
        "branch_by": Param(1.0, "1", "Eq 14 branch chosen by 1: the direction of x_d; 0: the direction of F_d",
                           min=0.0, max=1.0),
        "branch_band": Param(1e-4, "N", "change of F_d per sample that switches the Eq 14 branch (branch_by = 0)",
                             min=0.0),
        "branch_band_x": Param(1e-6, "mm", "change of x_d per sample that switches the Eq 14 branch (branch_by = 1)",
                               min=0.0),
        "anti_windup": Param(1.0, "1", "1: no RBF learning while saturated in the direction of s",
                             min=0.0, max=1.0),
    }
    inputs = {"x_ref": Port("mm", "desired position x_d"),
              "x_ref_dot": Port("mm/s", "dx_d/dt"),
              "x_meas": Port("mm", "measured position x (Eq 34)"),
              "S_b_est": Port("N.m2", "estimated bending stiffness S_b")}
    outputs = {"V_sma2": Port("V", "SMA-2 voltage command, Eq 23"),
               "F_d_est": Port("N", "estimated bending force F_d, Eq 10"),
               "V_ff": Port("V", "feed-forward f2, Eq 14")}
    memories = {"x_prev": Memory(0.0, "mm", "xf at the last sample (the filtered x_meas)"),
                "xs": Memory(0.0, "mm", "first stage of the x_meas filter at the last sample"),
                "F_prev": Memory(0.0, "N", "F_d at the last sample (the output F_d_est)"),
                "heating": Memory(1.0, "1", "Eq 14 branch: 1 heating, 0 cooling"),
                "x_ref_prev": Memory(0.0, "mm", "x_d at the last sample"),
                **rbf.rbf_memories(),
                "V": Memory(0.0, "V", "voltage command of the last sample (the output V_sma2)"),
                "V_ff": Memory(0.0, "V", "feed-forward of the last sample (the output V_ff)")}

    # what the runner provides (docs/develop.md, "Adding a controller")
    calibrated = ("n1", "n2", "n3", "m1", "m2", "m3")
    ordered = (("V_min", "V_max"),)
    diagnostics = ("F_d_est", "V_ff")      # recorded for the figures, read by no other block (cosim/runner.py)
    plant_settings: dict = {}
    plots = {"input": ("V_sma2", 1.0, "V_SMA-2"), "force": ("F_d_est", 1.0, "estimated F_d")}
    # the free gains `smarobot tune` chooses (docs/controllers.md, "Tuning"): the Table 3 values that weight
    # the law (delta, sigma and the centres shape it; p0-p3, n1-m3 are fits of the plant); all are
    # continuous-time (Eq 24 is a rate times the period), so none scales with the sample time
    gains = ("psi", "q", "eps", "c", "alpha")
    printed_gains = {"psi": 1.458e-2, "q": 3.7, "eps": 0.01, "c": 5.0, "alpha": 0.01}
    gain_dt_exponents: dict = {}

    @staticmethod
    def bending_angle(x_d, p):
        """Eq 13, in rad."""
        return (((p.p3 * x_d + p.p2) * x_d + p.p1) * x_d + p.p0) * sp.pi / 180

    @staticmethod
    def feed_forward(force, p) -> tuple:
        """Eq 14: (heating branch, cooling branch)."""
        return p.n1 + p.n2 * (force - p.n3) ** 3, p.m1 + p.m2 * (force - p.m3) ** 3

    def update(self, k, x, u, p):
        first = sp.Eq(k, 0)
        force = self.bending_angle(u.x_ref, p) * u.S_b_est / (p.L * p.d)                  # Eqs 13, 10
        ff_heat, ff_cool = self.feed_forward(force, p)
        held = sp.Piecewise((ff_heat, x.heating > sp.Rational(1, 2)), (ff_cool, True))
        by_x = p.branch_by > sp.Rational(1, 2)
        rises = sp.Or(sp.And(by_x, u.x_ref > x.x_ref_prev + p.branch_band_x),
                      sp.And(sp.Not(by_x), force > x.F_prev + p.branch_band))
        falls = sp.Or(sp.And(by_x, u.x_ref < x.x_ref_prev - p.branch_band_x),
                      sp.And(sp.Not(by_x), force < x.F_prev - p.branch_band))
        heating = sp.Piecewise((x.heating, first), (1, rises), (0, falls), (x.heating, True))
        v_ff = sp.Piecewise((held, first), (ff_heat, rises), (ff_cool, falls), (held, True))
        e = u.x_ref - u.x_meas
        a = p.tau_f / (p.tau_f + p.period)
        xs = a * sp.Piecewise((u.x_meas, first), (x.xs, True)) + (1 - a) * u.x_meas
        x_prev = sp.Piecewise((u.x_meas, first), (x.x_prev, True))      # no past sample: de = dx_d/dt
        xf = a * x_prev + (1 - a) * xs
        de = u.x_ref_dot - (xf - x_prev) / p.period
        s = p.c * e + de                                                                   # Eq 22
        W = elements(x, "w")
        H = rbf.hidden(e, de, elements(p, "D_e"), elements(p, "D_de"), p.sigma)
        u_smc = p.q * s + p.eps * sat(s / p.delta)                                         # Eq 21
        v = v_ff + p.psi * (rbf.output(W, H) + u_smc)                                      # Eq 23
        saturated = rbf.at_least(v, p.V_max) * rbf.is_positive(s) + rbf.at_least(p.V_min, v) * rbf.is_positive(-s)
        learning = 1 - p.anti_windup * saturated
        W = rbf.learn(W, H, s, p.alpha, p.period, p.rbf_continuous, p.rbf_limit, learning)  # Eq 24
        return {"x_prev": xf, "xs": xs, "F_prev": force, "heating": heating, "x_ref_prev": u.x_ref, **assign("w", W),
                "V": clip(v, p.V_min, p.V_max), "V_ff": v_ff}

    def output(self, t, x, u, p):
        return {"V_sma2": x.V, "F_d_est": x.F_prev, "V_ff": x.V_ff}
