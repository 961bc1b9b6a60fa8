"""The incremental PI(D) controller on PWM counts (Eq 33), as a sampled block."""

from __future__ import annotations

from types import SimpleNamespace

import sympy as sp

from smarobot.models import Memory, Param, Port, SampledBlock, clip
from smarobot.models.sensors import PWM_FULL_SCALE, PwmDriver


def volts_per_count(plant_parameters: dict | None = None) -> float:
    """The SMA-2 voltage per PWM count below saturation, from the plant's own driver equation
    (models/sensors.py PwmDriver in PWM mode) with the scenario's driver parameters
    (`driver.V_supply`, ...): what the figure multiplies the PWM counts by to show volts."""
    pwm = sp.Symbol("pwm")
    params = {k: v.value for k, v in PwmDriver.params.items()} | {"mode": 1.0} | \
        {k.removeprefix("driver."): v for k, v in (plant_parameters or {}).items() if k.startswith("driver.")} | \
        {"pwm_levels": 0.0}                       # the slope of the driver law, its output steps aside
    volts = PwmDriver().output(0.0, SimpleNamespace(), SimpleNamespace(pwm=pwm, V_cmd=0.0),
                               SimpleNamespace(**params))["V"]
    return float(sp.diff(volts, pwm).subs(pwm, 1))


class IncrementalPI(SampledBlock):
    """The PI(D) of Eq 33 on PWM counts, clamped to [0, 255].

    velocity = 1 (default), the incremental form of a PI as digital control builds it:
        PWM(k) = PWM(k-1) + k_p (e(k) - e(k-1)) + k_i period e(k) + k_d (D(k) - D(k-1)),
    the increment of PWM = k_p e + k_i int(e dt) + k_d de/dt, so k_p, k_i, k_d keep their
    meaning (counts/mm, counts/(mm s), counts s/mm); the clamp on the held PWM is the
    anti-windup. e(-1) = D(-1) = 0: the first sample gives k_p e + k_i period e + k_d D.
    velocity = 0, Eq 33 as printed (docs/reading.md):
        PWM(k) = PWM(k-1) + k_p e + k_i int(e dt) + k_d de/dt,
    which makes k_p an integral gain k_p/period and k_i a double integrator: it limit-cycles.
    e = x_d - x in mm; int(e dt) is the sum of e period; D = de/dt = dx_d/dt - (x(k) - x(k-1))/period
    (the measured part is 0 at the first sample).
    The plant's driver must be in PWM mode (`plant_settings`: driver.mode = 1).
    """
    params = {
        "period": Param(0.05, "s", "sample period (the scenario's dt)", min=1e-6),
        "kp": Param(4.58, "1/mm", "proportional gain k_p in PWM counts per mm, Eq 33: SIMC on the linearised "
                                  "heating branch (analysis.loops.simc_pi; Table 3: 0.16)", tunable=True),
        "ki": Param(1.09, "1/(mm.s)", "integral gain k_i in PWM counts per mm s, Eq 33: SIMC on the linearised "
                                       "heating branch (Table 3: 0.01)", tunable=True),
        "kd": Param(0.0, "s/mm", "derivative gain k_d, Eq 33 (Table 3)", tunable=True),
        "velocity": Param(1.0, "1", "1: the velocity form of the PI (the increment of k_p e + k_i int e + k_d de/dt); "
                                    "0: Eq 33 as printed", min=0.0, max=1.0),
        "pwm_max": Param(float(PWM_FULL_SCALE), "1", "largest PWM count (the driver's full scale)", min=1.0),
    }
    inputs = {"x_ref": Port("mm", "desired position x_d"),
              "x_ref_dot": Port("mm/s", "dx_d/dt"),
              "x_meas": Port("mm", "measured position x (Eq 34)")}
    outputs = {"PWM_sma2": Port("1", "SMA-2 PWM count, Eq 33")}
    memories = {"pwm": Memory(0.0, "1", "PWM(k-1) (the output PWM_sma2)"),
                "integral": Memory(0.0, "mm.s", "int(e dt)"),
                "x_prev": Memory(0.0, "mm", "x at the last sample"),
                "e_prev": Memory(0.0, "mm", "e at the last sample (0 before the first)"),
                "de_prev": Memory(0.0, "mm/s", "de/dt at the last sample (0 before the first)")}

    calibrated = ()
    plant_settings = {"driver.mode": 1.0}
    # PWM counts shown as the voltage they give (a scale may be a function of the plant's parameters)
    plots = {"input": ("PWM_sma2", volts_per_count, "PWM as volts (V_supply/255 per count)")}
    # the free gains `smarobot tune` chooses (docs/controllers.md, "Tuning") and Table 3's values of them
    # (read as PWM counts); both are continuous-time gains (the law multiplies k_i by the period), so
    # neither scales with the sample time
    gains = ("kp", "ki")
    printed_gains = {"kp": 0.16, "ki": 0.01}
    gain_dt_exponents: dict = {}

    def update(self, k, x, u, p):
        first = sp.Eq(k, 0)
        e = u.x_ref - u.x_meas
        x_prev = sp.Piecewise((u.x_meas, first), (x.x_prev, True))      # no past sample: de = dx_d/dt
        de = u.x_ref_dot - (u.x_meas - x_prev) / p.period
        integral = x.integral + e * p.period
        velocity = p.kp * (e - x.e_prev) + p.ki * p.period * e + p.kd * (de - x.de_prev)
        printed = p.kp * e + p.ki * integral + p.kd * de
        step = sp.Piecewise((velocity, p.velocity > sp.Rational(1, 2)), (printed, True))
        return {"pwm": clip(x.pwm + step, 0, p.pwm_max), "integral": integral, "x_prev": u.x_meas,
                "e_prev": e, "de_prev": de}

    def output(self, t, x, u, p):
        return {"PWM_sma2": x.pwm}
