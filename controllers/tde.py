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
    e'' + (lambda + zeta) e' + lambda zeta e = 0 (Eqs 29-31). The delay is the sample
    period. e = x_d - x; xdd(k-1) = (x(k) - 2 x(k-1) + x(k-2))/period^2 from the measured
    position (x(k-1) = x(k-2) = x(k) at the first sample, x(k-2) = x(k-1) at the second);
    de/dt = dx_d/dt - (x(k) - x(k-1))/period. u(k-1) is the applied (clipped) voltage,
    `u_start` at the first sample.
    """

    params = {
        "period": Param(0.05, "s", "sample period = the time delay L (the scenario's dt)", min=1e-6),
        "B": Param(2.2e-2, "V.s2/mm", "TDE input gain B_bar, Eq 32 (Table 3)"),
        "lam": Param(0.5, "1/s", "reaching-law gain lambda, Eq 29 (Table 3)"),
        "zeta": Param(0.2, "1/s", "reaching-law gain zeta, Eq 29 (Table 3)"),
        "V_min": Param(0.0, "V", "lowest voltage command (the driver's)"),
        "V_max": Param(_V_MAX, "V", "highest voltage command (the driver's V_max)"),
        "u_start": Param(0.0, "V", "u(k-1) at the first sample (the voltage held before the loop closes)"),
    }
    inputs = {"x_ref": Port("mm", "desired position x_d"),
              "x_ref_dot": Port("mm/s", "dx_d/dt"),
              "x_ref_ddot": Port("mm/s2", "d2x_d/dt2"),
              "x_meas": Port("mm", "measured position x (Eq 34)")}
    outputs = {"V_sma2": Port("V", "SMA-2 voltage command, Eq 32")}
    memories = {"x1": Memory(0.0, "mm", "x(k-1)"),
                "x2": Memory(0.0, "mm", "x(k-2)"),
                "u1": Memory(0.0, "V", "u(k-1), the applied voltage (the output V_sma2)")}

    calibrated = ()
    plant_settings: dict = {}
    plots = {"input": ("V_sma2", 1.0, "V_SMA-2")}

    def update(self, k, x, u, p):
        first = sp.Eq(k, 0)
        x0 = u.x_meas
        x1 = sp.Piecewise((x0, first), (x.x1, True))
        x2 = sp.Piecewise((x0, first), (x.x2, True))
        u1 = sp.Piecewise((p.u_start, first), (x.u1, True))
        xdd_prev = (x0 - 2 * x1 + x2) / p.period**2
        e = u.x_ref - x0
        de = u.x_ref_dot - (x0 - x1) / p.period
        v = p.B * (u.x_ref_ddot + (p.lam + p.zeta) * de + p.lam * p.zeta * e) + u1 - p.B * xdd_prev
        return {"x2": x1, "x1": x0, "u1": clip(v, p.V_min, p.V_max)}

    def output(self, t, x, u, p):
        return {"V_sma2": x.u1}
