"""The incremental PI(D) controller on PWM counts (Eq 33), as a sampled block."""

from __future__ import annotations

import sympy as sp

from smarobot.models import Memory, Param, Port, SampledBlock, clip
from smarobot.models.sensors import PWM_FULL_SCALE, PwmDriver



def volts_per_count(plant_parameters: dict | None = None) -> float:
    """The SMA-2 voltage per PWM count below saturation, from the plant's own driver equation
    (models/sensors.py PwmDriver in PWM mode) with the scenario's driver parameters
    (`driver.V_supply`, ...): what the figure multiplies the PWM counts by to show volts."""
    from types import SimpleNamespace

    pwm = sp.Symbol("pwm")
    params = {k: v.value for k, v in PwmDriver.params.items()} | {"mode": 1.0} | \
        {k.removeprefix("driver."): v for k, v in (plant_parameters or {}).items() if k.startswith("driver.")} | \
        {"pwm_levels": 0.0}                       # the slope of the driver law, its output steps aside
    volts = PwmDriver().output(0.0, SimpleNamespace(), SimpleNamespace(pwm=pwm, V_cmd=0.0),
                               SimpleNamespace(**params))["V"]
    return float(sp.diff(volts, pwm).subs(pwm, 1))


class IncrementalPI(SampledBlock):
    """PWM(k) = PWM(k-1) + k_p e + k_i int(e dt) + k_d de/dt, clamped to [0, 255]      (Eq 33)

    Implemented as printed (docs/reading.md): the form is incremental, so k_p acts as an
    integral gain k_p/period. e = x_d - x in mm; int(e dt) is the sum of e period;
    de/dt = dx_d/dt - (x(k) - x(k-1))/period (the measured part is 0 at the first sample).
    The plant's driver must be in PWM mode (`plant_settings`: driver.mode = 1).
    """

    params = {
        "period": Param(0.05, "s", "sample period (the scenario's dt)", min=1e-6),
        "kp": Param(0.16, "1/mm", "proportional gain k_p in PWM counts per mm, Eq 33 (Table 3)"),
        "ki": Param(0.01, "1/(mm.s)", "integral gain k_i, Eq 33 (Table 3)"),
        "kd": Param(0.0, "s/mm", "derivative gain k_d, Eq 33 (Table 3)"),
        "pwm_max": Param(float(PWM_FULL_SCALE), "1", "largest PWM count (the driver's full scale)", min=1.0),
    }
    inputs = {"x_ref": Port("mm", "desired position x_d"),
              "x_ref_dot": Port("mm/s", "dx_d/dt"),
              "x_meas": Port("mm", "measured position x (Eq 34)")}
    outputs = {"PWM_sma2": Port("1", "SMA-2 PWM count, Eq 33")}
    memories = {"pwm": Memory(0.0, "1", "PWM(k-1) (the output PWM_sma2)"),
                "integral": Memory(0.0, "mm.s", "int(e dt)"),
                "x_prev": Memory(0.0, "mm", "x at the last sample")}

    calibrated = ()
    plant_settings = {"driver.mode": 1.0}
    # PWM counts shown as the voltage they give (a scale may be a function of the plant's parameters)
    plots = {"input": ("PWM_sma2", volts_per_count, "PWM as volts (V_supply/255 per count)")}

    def update(self, k, x, u, p):
        first = sp.Eq(k, 0)
        e = u.x_ref - u.x_meas
        x_prev = sp.Piecewise((u.x_meas, first), (x.x_prev, True))      # no past sample: de = dx_d/dt
        de = u.x_ref_dot - (u.x_meas - x_prev) / p.period
        integral = x.integral + e * p.period
        pwm = clip(x.pwm + p.kp * e + p.ki * integral + p.kd * de, 0, p.pwm_max)
        return {"pwm": pwm, "integral": integral, "x_prev": u.x_meas}

    def output(self, t, x, u, p):
        return {"PWM_sma2": x.pwm}
