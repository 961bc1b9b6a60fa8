"""Experiments on the plant FMU that identify its inverse models.

quasi_static_loop: a slow 0 -> V_max -> 0 voltage triangle; the V-F_d hysteresis of Fig. 5.
fit_eq14: V = n1 + n2 (F - n3)^3 on one branch (Eq 14), fitted on the transformation
(2-98 % of the largest force), so n1 is the voltage of the steepest change.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import curve_fit

from smarobot.fmu.plant import FmuPlant


def eq14(F, a, b, c):
    return a + b * (F - c) ** 3


def quasi_static_loop(plant: FmuPlant, v_max: float = 6.0, ramp_time: float = 600.0, dt: float = 0.1,
                      start: dict | None = None) -> dict:
    """Arrays V, F_d, x, T2 and `rising` (True on the way up) of a slow voltage triangle."""
    plant.reset(start)
    n = int(round(2 * ramp_time / dt))
    rec = np.empty((n, 4))
    for k in range(n):
        t = k * dt
        v = v_max * (t / ramp_time if t < ramp_time else (2 * ramp_time - t) / ramp_time)
        plant.set({"V_sma2": v})
        plant.step(dt)
        rec[k, 0] = v
        rec[k, 1:] = plant.get(["F_d", "x", "T2"])
    rising = np.arange(n) < n // 2
    return {"V": rec[:, 0], "F_d": rec[:, 1], "x": rec[:, 2], "T2": rec[:, 3], "rising": rising}


def fit_eq14(V, F) -> tuple:
    """(n1, n2, n3) of Eq 14 on one branch of the loop."""
    V, F = np.asarray(V), np.asarray(F)
    top = F.max()
    if top <= 0:
        raise ValueError("the tendon never pulled: no force to fit Eq 14 to")
    on = (F > 0.02 * top) & (F < 0.98 * top)
    popt, _ = curve_fit(eq14, F[on], V[on], p0=(float(np.median(V[on])), 1.0, 0.5 * top))
    return tuple(float(p) for p in popt)


def calibrate_actuator(plant: FmuPlant, **loop_args) -> dict:
    """The Eq 14 constants of both branches and the largest tip position."""
    loop = quasi_static_loop(plant, **loop_args)
    up, down = loop["rising"], ~loop["rising"]
    n1, n2, n3 = fit_eq14(loop["V"][up], loop["F_d"][up])
    m1, m2, m3 = fit_eq14(loop["V"][down], loop["F_d"][down])
    return {"n1": n1, "n2": n2, "n3": n3, "m1": m1, "m2": m2, "m3": m3, "x_max": float(loop["x"].max()),
            "F_max": float(loop["F_d"].max()), "loop": loop}
