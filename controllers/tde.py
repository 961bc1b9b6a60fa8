"""Time-delay-estimation control with a sliding-mode reaching law (Eqs 25-32)."""

from __future__ import annotations

import dataclasses

from .base import Controller, saturate


@dataclasses.dataclass
class TimeDelayController(Controller):
    """u(k) = B (xdd_d + (lambda + zeta) de/dt + lambda zeta e) + u(k-1) - B xdd(k-1)      (Eq 32)

    The plant is read as u = B xdd + A (Eqs 25-27) with A estimated from one sample ago
    (Eq 28: A_hat = u(k-1) - B xdd(k-1)); the error then obeys the reaching-law dynamics
    e'' + (lambda + zeta) e' + lambda zeta e = 0 (Eqs 29-31). The delay is the sample
    time dt. e = x_d - x; xdd(k-1) = (x(k) - 2 x(k-1) + x(k-2))/dt^2 from the measured
    position; de/dt = dx_d/dt - (x(k) - x(k-1))/dt. u(k-1) is the applied (clipped) voltage.
    """

    inputs = ("x_ref", "x_ref_dot", "x_ref_ddot", "x_meas")
    outputs = ("V_sma2",)
    B: float = 2.2e-2          # Table 3 [V s^2/mm]
    lam: float = 0.5           # Table 3 lambda
    zeta: float = 0.2          # Table 3
    V_min: float = 0.0
    V_max: float = 6.0
    u_start: float = 0.0       # u(k-1) at the first sample (the voltage held before the loop closes)

    def reset(self):
        self.x1 = self.x2 = None          # x(k-1), x(k-2)
        self.u1 = self.u_start            # u(k-1)

    def step(self, t, u):
        x, dt = u["x_meas"], self.dt
        x1 = self.x1 if self.x1 is not None else x
        x2 = self.x2 if self.x2 is not None else x1
        xdd_prev = (x - 2 * x1 + x2) / dt**2
        e = u["x_ref"] - x
        de = u["x_ref_dot"] - (x - x1) / dt
        v = self.B * (u["x_ref_ddot"] + (self.lam + self.zeta) * de + self.lam * self.zeta * e) \
            + self.u1 - self.B * xdd_prev
        v = saturate(v, self.V_min, self.V_max)
        self.x2, self.x1, self.u1 = x1, x, v
        return {"V_sma2": v}
