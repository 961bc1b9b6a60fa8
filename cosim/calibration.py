"""Experiments on the plant FMU that identify its inverse models.

quasi_static_loop: a slow 0 -> V_max -> 0 voltage triangle; the V-F_d hysteresis of Fig. 5.
fit_eq14: V = n1 + n2 (F - n3)^3 on one branch (Eq 14), fitted on the transformation
(2-98 % of the largest force), so n1 is the voltage of the steepest change, or on every sample
with F > 0 (plateaus = True); fit_offset fits only n3 with Table 3's n1, n2.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import curve_fit

from smarobot.cosim.plant import FmuPlant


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


def _samples(F, plateaus: bool):
    """The samples an Eq 14 fit uses: the transformation (2-98 % of the largest force), or every
    sample with F > 2 % of it, plateaus included."""
    top = F.max()
    if top <= 0:
        raise ValueError("the tendon never pulled: no force to fit Eq 14 to")
    return (F > 0.02 * top) & ((F < 0.98 * top) | plateaus)


def fit_eq14(V, F, plateaus: bool = False) -> tuple:
    """(n1, n2, n3) of Eq 14 on one branch of the loop, fitted on the transformation or, with
    `plateaus`, on every sample (as the paper's Fig. 5 data likely were)."""
    V, F = np.asarray(V), np.asarray(F)
    on = _samples(F, plateaus)
    popt, _ = curve_fit(eq14, F[on], V[on], p0=(float(np.median(V[on])), 1.0, 0.5 * F.max()), maxfev=20000)
    return tuple(float(p) for p in popt)


def eq14_constants(loop: dict, plateaus: bool = False) -> dict:
    """n1..m3 of both branches of a quasi_static_loop (fit_eq14)."""
    up, down = loop["rising"], ~loop["rising"]
    n1, n2, n3 = fit_eq14(loop["V"][up], loop["F_d"][up], plateaus)
    m1, m2, m3 = fit_eq14(loop["V"][down], loop["F_d"][down], plateaus)
    return {"n1": n1, "n2": n2, "n3": n3, "m1": m1, "m2": m2, "m3": m3}


def fit_offset(V, F, a, b) -> float:
    """n3 of Eq 14 with n1 = a and n2 = b fixed (Table 3's), fitted on the transformation: the curve the
    paper's printed constants give on this plant."""
    V, F = np.asarray(V), np.asarray(F)
    on = _samples(F, plateaus=False)
    popt, _ = curve_fit(lambda f, c: eq14(f, a, b, c), F[on], V[on], p0=(0.5 * F.max(),))
    return float(popt[0])


def calibrate_actuator(plant: FmuPlant, **loop_args) -> dict:
    """The Eq 14 constants of both branches and the largest tip position."""
    loop = quasi_static_loop(plant, **loop_args)
    return {**eq14_constants(loop), "x_max": float(loop["x"].max()),
            "F_max": float(loop["F_d"].max()), "loop": loop}


def self_sensing_data(plant: FmuPlant, voltages=(2.0, 2.6, 3.0, 3.4, 4.5), on=20.0, off=60.0, dt=0.05,
                      start: dict | None = None) -> dict:
    """R3 as measured (R3_meas, with the rig's noise, where the plant has it), E3 and the heating flag
    through on-off voltage heating of SMA-3 (the Fig. 11 experiment)."""
    plant.reset({**(start or {}), "stiffness_heat.drive": 1.0})
    rows = []
    names = ["R3_meas" if "R3_meas" in plant.vr else "R3", "E3", "stiffness_heat.heating"]
    for v in voltages:
        for duration, level in ((on, v), (off, 0.0)):
            for _ in range(int(round(duration / dt))):
                plant.set({"V_sma3": level})
                plant.step(dt)
                rows.append(plant.get(names))
    r = np.array(rows)
    return {"R3": r[:, 0], "E3": r[:, 1], "heating": r[:, 2] > 0.5}


def fit_self_sensing(plant: FmuPlant, **kw) -> dict:
    """Eq 35 refitted to the plant: cubic E3(R3) for the heating and the cooling branch.

    Only samples inside the transformation (E3 strictly between E_M and E_A) are fitted;
    returns {"z_heating": (z3, z2, z1, z0), "z_cooling": (...), "rms": {branch: Pa}}.
    """
    data = self_sensing_data(plant, **kw)
    e_m, e_a = (float(v) for v in plant.get(["stiffness_wires.E_M", "stiffness_wires.E_A"]))
    inside = (data["E3"] > e_m + 1e-3 * (e_a - e_m)) & (data["E3"] < e_a - 1e-3 * (e_a - e_m))
    out, rms = {}, {}
    for branch, mask in (("heating", data["heating"]), ("cooling", ~data["heating"])):
        m = inside & mask
        if m.sum() < 8:
            raise ValueError(f"too few {branch} samples inside the transformation to fit Eq 35")
        z = np.polyfit(data["R3"][m], data["E3"][m], 3)
        out[f"z_{branch}"] = tuple(float(c) for c in z)
        rms[branch] = float(np.sqrt(np.mean((np.polyval(z, data["R3"][m]) - data["E3"][m]) ** 2)))
    out["rms"] = rms
    return out
