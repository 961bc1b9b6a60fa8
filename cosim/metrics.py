"""The metrics a scenario asks for, computed from a run's recorded signals."""

from __future__ import annotations

import math

import numpy as np

from smarobot.models.stiffness import N_WIRES

from .plant import FmuPlant
from .scenario import Scenario


def error(result) -> np.ndarray:
    """The tracking error as the paper reports it: x - x_d in mm (measured position)."""
    return result["x_meas"] - result["x_ref"]


EQ10_VARIABLES = ["stiffness_wires.E_M", "stiffness_wires.E_A", "stiffness.E1", "stiffness.I1", "stiffness.I3"]


def stiffness_bounds(plant: FmuPlant) -> tuple:
    """The reachable S_b [N m2]: Eq 10 with the SMA-3 wires fully martensite (E_M) and fully
    austenite (E_A), from the plant FMU's own parameters."""
    e_m, e_a, e1, i1, i3 = plant.get(EQ10_VARIABLES)
    return e1 * i1 + N_WIRES * e_m * i3, e1 * i1 + N_WIRES * e_a * i3


def compute_metrics(sc: Scenario, result, plant: FmuPlant) -> dict:
    t = result.time
    out = {}
    for m in sc.metrics:
        inside = (t >= m.window[0]) & (t < m.window[1])     # half open: a reference step at t1 is not in
        if m.kind == "rms_error":
            out[m.name] = float(np.sqrt(np.mean(error(result)[inside] ** 2)))
        elif m.kind == "max_min_error":
            e = error(result)[inside]
            out[m.name] = [float(e.max()), float(e.min())]
        elif m.kind == "settling_time":
            e = np.abs(error(result)[inside])
            outside = np.flatnonzero(e > m.tolerance)
            if len(outside) and outside[-1] == len(e) - 1:
                out[m.name] = math.inf
            else:
                out[m.name] = float(t[inside][outside[-1] + 1] - m.window[0]) if len(outside) else 0.0
        else:  # stiffness_error, where S_d is reachable
            lo, hi = stiffness_bounds(plant)
            sd = result["S_d"]
            ok = inside & (sd >= lo) & (sd <= hi)
            out[m.name] = float(np.sqrt(np.mean((result["S_b"][ok] - sd[ok]) ** 2)) * 1e6) if ok.any() else math.nan
    return out
