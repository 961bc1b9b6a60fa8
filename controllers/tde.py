"""Time-delay-estimation control with a sliding-mode reaching law (Eqs 25-32), as a sampled block."""

from __future__ import annotations

import sympy as sp

from smarobot.models import Memory, Param, Port, SampledBlock, clip
from smarobot.models.sensors import PwmDriver

_V_MAX = PwmDriver.params["V_max"].value


class TimeDelayController(SampledBlock):
    """u(k) = B (xdd_d + (lambda + zeta) de/dt + lambda zeta e) + u(k-1) - B xdd(k-1)      (Eq 32)

    The plant is read as u = B xdd + A (Eqs 25-27) with A estimated from one sample ago
    (Eq 28: A_hat = u(k-1) - B xdd(k-1)); the error then obeys the reaching-law dynamics
    e'' + (lambda + zeta) e' + lambda zeta e = 0 (Eqs 29-31). The delay is the sample period.

    As time-delay-control practice implements it (docs/controllers.md, "TDE"): the measured
    position goes through a critically damped second-order low-pass, two backward-Euler
    first-order stages of time constant `tau_f` (a = tau_f/(tau_f + period) each), and
    xdd(k-1) = (xf(k) - 2 xf(k-1) + xf(k-2))/period^2, de/dt = dx_d/dt - (xf(k) - xf(k-1))/period
    are taken from the filtered xf; e = x_d - x uses the unfiltered x (no lag on it). u(k-1) is
    the applied (clipped) command, so A_hat never holds a voltage the driver did not apply; with
    the filter an ADC step kicks the command by (1 - a)^2 B dx/period^2 instead of B dx/period^2
    (0.2 V instead of 3.6 V at the defaults), too little for the clipping at a voltage limit to
    ratchet it. `filter_u` = 1 also passes u(k-1) through the same filter, so that
    A_hat = uf(k-1) - B xdd_f(k-1) is one filtered reading of u = B xdd + A; that slows the
    integral action of the u(k-1) term by period/(period + 2 tau_f). tau_f = 0 is the literal
    Eq 32 (xf = x, uf = u(k-1)) whatever filter_u. Missing past samples equal the current one
    (x(k-1) = x(k-2) = x(k) at the first sample, x(k-2) = x(k-1) at the second), the filters
    start at the first measurement and at `u_start`, and u(k-1) = `u_start` at the first sample.
    """

    params = {
        "period": Param(0.05, "s", "sample period = the time delay L (the scenario's dt)", min=1e-6),
        "B": Param(0.0273, "V.s2/mm", "TDE input gain B_bar, Eq 32: half the largest stable value of the "
                                      "linearised heating loop with the low-pass at dt = 0.05 s, 0.0545: a 6 dB "
                                      "gain margin (Table 3: 0.022)", tunable=True),
        "lam": Param(0.5, "1/s", "reaching-law gain lambda, Eq 29 (Table 3)", tunable=True),
        "zeta": Param(0.2, "1/s", "reaching-law gain zeta, Eq 29 (Table 3)", tunable=True),
        "tau_f": Param(0.1, "s", "time constant of each stage of the critically damped low-pass on x_meas "
                                 "(and on u(k-1) if filter_u = 1); 0: the literal Eq 32", min=0.0),
        "filter_u": Param(0.0, "1", "1: u(k-1) in the Eq 28 estimate goes through the same low-pass as x_meas; "
                                    "0: the unfiltered applied u(k-1)", min=0.0, max=1.0),
        "V_min": Param(0.0, "V", "lowest voltage command (the driver's)", min=0.0),
        "V_max": Param(_V_MAX, "V", "highest voltage command (the driver's V_max)", min=0.0),
        "u_start": Param(0.0, "V", "u(k-1) at the first sample (the voltage held before the loop closes)"),
    }
    inputs = {"x_ref": Port("mm", "desired position x_d"),
              "x_ref_dot": Port("mm/s", "dx_d/dt"),
              "x_ref_ddot": Port("mm/s2", "d2x_d/dt2"),
              "x_meas": Port("mm", "measured position x (Eq 34)")}
    outputs = {"V_sma2": Port("V", "SMA-2 voltage command, Eq 32")}
    memories = {"x1": Memory(0.0, "mm", "xf(k-1), the filtered position"),
                "x2": Memory(0.0, "mm", "xf(k-2)"),
                "xs": Memory(0.0, "mm", "first stage of the position filter at k-1"),
                "u1": Memory(0.0, "V", "u(k-1), the applied voltage (the output V_sma2)"),
                "uf": Memory(0.0, "V", "uf(k-2), the filtered applied voltage"),
                "us": Memory(0.0, "V", "first stage of the command filter at k-2")}

    calibrated = ()
    ordered = (("V_min", "V_max"),)
    plant_settings: dict = {}
    plots = {"input": ("V_sma2", 1.0, "V_SMA-2")}
    # the free gains `smarobot tune` chooses (docs/controllers.md, "Tuning"), Table 3's values of them,
    # and how each scales with the sample time: B_bar's stability bound is proportional to dt (Eq 32
    # divides the position's double difference by dt^2), lambda and zeta are continuous-time rates
    gains = ("B", "lam", "zeta")
    printed_gains = {"B": 0.022, "lam": 0.5, "zeta": 0.2}
    gain_dt_exponents = {"B": 1.0}

    def update(self, k, x, u, p):
        first = sp.Eq(k, 0)
        a = p.tau_f / (p.tau_f + p.period)
        x_now = u.x_meas
        # position filter, started at the first measurement
        xs = a * sp.Piecewise((x_now, first), (x.xs, True)) + (1 - a) * x_now
        x0 = a * sp.Piecewise((x_now, first), (x.x1, True)) + (1 - a) * xs
        x1 = sp.Piecewise((x0, first), (x.x1, True))
        x2 = sp.Piecewise((x0, first), (x.x2, True))
        # the same filter on the applied command, up to u(k-1)
        u1 = sp.Piecewise((p.u_start, first), (x.u1, True))
        us = a * sp.Piecewise((p.u_start, first), (x.us, True)) + (1 - a) * u1
        uf = a * sp.Piecewise((p.u_start, first), (x.uf, True)) + (1 - a) * us
        xdd_prev = (x0 - 2 * x1 + x2) / p.period**2
        e = u.x_ref - x_now
        de = u.x_ref_dot - (x0 - x1) / p.period
        v = p.B * (u.x_ref_ddot + (p.lam + p.zeta) * de + p.lam * p.zeta * e) + (p.filter_u * uf + (1 - p.filter_u) * u1) - p.B * xdd_prev
        return {"x2": x1, "x1": x0, "xs": xs, "us": us, "uf": uf, "u1": clip(v, p.V_min, p.V_max)}

    def output(self, t, x, u, p):
        return {"V_sma2": x.u1}
