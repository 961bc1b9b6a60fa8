"""The incremental PI(D) controller on PWM counts (Eq 33)."""

from __future__ import annotations

import dataclasses

from .base import Controller, saturate


@dataclasses.dataclass
class IncrementalPI(Controller):
    """PWM(k) = PWM(k-1) + k_p e + k_i int(e dt) + k_d de/dt, clamped to [0, 255]      (Eq 33)

    Implemented as printed (READING.md item 19): the form is incremental, so k_p acts as an
    integral gain k_p/dt. e = x_d - x in mm. The plant's driver must be in PWM mode
    (driver.mode = 1).
    """

    inputs = ("x_ref", "x_ref_dot", "x_meas")
    outputs = ("PWM_sma2",)
    kp: float = 0.16           # Table 3
    ki: float = 0.01
    kd: float = 0.0

    def reset(self):
        self.pwm = 0.0
        self.integral = 0.0
        self.x_prev = None

    def step(self, t, u):
        x = u["x_meas"]
        e = u["x_ref"] - x
        de = u["x_ref_dot"] - ((x - self.x_prev) / self.dt if self.x_prev is not None else 0.0)
        self.x_prev = x
        self.integral += e * self.dt
        self.pwm = saturate(self.pwm + self.kp * e + self.ki * self.integral + self.kd * de, 0.0, 255.0)
        return {"PWM_sma2": self.pwm}
