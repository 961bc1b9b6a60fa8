"""The metrics a scenario asks for, computed from a run's recorded signals.

Every position metric is computed on the plant's true position x (the robot's motion, what the
paper's claims are about) and once more on the sensor's reading x_meas, as "<name> (x_meas)": the
reading's ADC steps and noise are in x_meas whatever the controller does (docs/controllers.md,
"Metrics"). A settling time is finite only if the error, once inside its band, stays there for at
least the last tenth of the window (`SETTLED_FOR`): entering the band just before the window
ends is "never", not a settling time close to the window's length.

`tie_bands` gives, per position metric, the resolution a comparison of it cannot go below: one
ADC step of the flex-sensor reading at the reference position (from the plant's own sensor
parameters), or `TIE_FLOOR`, whichever is larger (docs/claims.md, "Ties").
"""

from __future__ import annotations

import math

import numpy as np

from smarobot.models.stiffness import N_WIRES

from .plant import FmuPlant
from .scenario import Scenario

MEAS = " (x_meas)"          # the suffix of a metric computed on the sensor's reading
TIE_FLOOR = 0.1             # mm: the paper prints its errors to 0.1 mm
SETTLED_FOR = 0.1           # the error must stay in its band over at least this last fraction of the window
POSITION_KINDS = ("rms_error", "max_min_error", "settling_time")
UNITS = {"rms_error": "mm", "max_min_error": "mm", "settling_time": "s", "stiffness_error": "1e-6 N m2"}


def metric_units(sc) -> dict:
    """{metric name: unit} of a scenario's metrics, the reading's twins ("<name> (x_meas)") and the
    two columns of a [max, min] metric ("<name> max", "<name> min") included."""
    out = {}
    for m in sc.metrics:
        for name in (m.name, m.name + MEAS) if m.kind in POSITION_KINDS else (m.name,):
            out[name] = UNITS[m.kind]
            if m.kind == "max_min_error":
                out[f"{name} max"] = out[f"{name} min"] = UNITS[m.kind]
    return out
SENSOR_VARIABLES = ["flex.adc_bits", "flex.adc_ref", "flex.V_min", "flex.V_max", "flex.N1", "flex.N2", "flex.x_s"]


def position(result) -> np.ndarray:
    """The plant's true position x where the run records it (every plant of the catalog does), else x_meas."""
    return result["x"] if "x" in result.signals else result["x_meas"]


def error(result, signal: str | None = None) -> np.ndarray:
    """The tracking error x - x_d in mm, on the true position (or on `signal`, e.g. "x_meas")."""
    return (result[signal] if signal else position(result)) - result["x_ref"]


EQ10_VARIABLES = ["stiffness_wires.E_M", "stiffness_wires.E_A", "stiffness.E1", "stiffness.I1", "stiffness.I3"]


def stiffness_bounds(plant: FmuPlant) -> tuple:
    """The reachable S_b [N m2]: Eq 10 with the SMA-3 wires fully martensite (E_M) and fully
    austenite (E_A), from the plant FMU's own parameters."""
    e_m, e_a, e1, i1, i3 = plant.get(EQ10_VARIABLES)
    return e1 * i1 + N_WIRES * e_m * i3, e1 * i1 + N_WIRES * e_a * i3


def settling_time(t: np.ndarray, abs_error: np.ndarray, tolerance: float, window: tuple) -> float:
    """Time from window[0] after which |e| <= tolerance to the window's end; inf ("never") if the
    error is outside the band at the end or entered it only in the last SETTLED_FOR of the window."""
    outside = np.flatnonzero(~(abs_error <= tolerance))          # NaN counts as outside
    if not len(outside):
        return 0.0
    if outside[-1] == len(abs_error) - 1:
        return math.inf
    ts = float(t[outside[-1] + 1] - window[0])
    return ts if ts <= (1.0 - SETTLED_FOR) * (window[1] - window[0]) + 1e-9 else math.inf


def _position_metric(m, t, e, inside):
    if m.kind == "rms_error":
        return float(np.sqrt(np.mean(e[inside] ** 2)))
    if m.kind == "max_min_error":
        return [float(e[inside].max()), float(e[inside].min())]
    return settling_time(t[inside], np.abs(e[inside]), m.tolerance, m.window)


def compute_metrics(sc: Scenario, result, plant: FmuPlant) -> dict:
    """{name: value on x, name (x_meas): value on x_meas} for each position metric; the stiffness
    error (where S_d is reachable) once."""
    t = result.time
    out = {}
    for m in sc.metrics:
        inside = (t >= m.window[0]) & (t < m.window[1])     # half open: a reference step at t1 is not in
        if m.kind in POSITION_KINDS:
            out[m.name] = _position_metric(m, t, error(result), inside)
            out[m.name + MEAS] = _position_metric(m, t, error(result, "x_meas"), inside)
        else:  # stiffness_error, where S_d is reachable
            lo, hi = stiffness_bounds(plant)
            sd = result["S_d"]
            ok = inside & (sd >= lo) & (sd <= hi)
            out[m.name] = float(np.sqrt(np.mean((result["S_b"][ok] - sd[ok]) ** 2)) * 1e6) if ok.any() else math.nan
    return out


def adc_step(sensor: dict, x) -> np.ndarray:
    """One ADC step of the flex-sensor reading in mm of position at x [mm]: the LSB adc_ref/2^bits
    over |dV/dx| of the sensor's forward Eq 34, V = V_min + (V_max - V_min) tan(N2 x/x_s)/N1
    (models/sensors.py FlexSensor); 0 without quantisation (adc_bits = 0)."""
    x = np.asarray(x, dtype=float)
    if sensor["flex.adc_bits"] < 0.5:
        return np.zeros_like(x)
    lsb = sensor["flex.adc_ref"] / 2.0 ** sensor["flex.adc_bits"]
    arg = np.minimum(sensor["flex.N2"] * x / sensor["flex.x_s"], 1.5)      # the sensor's own clip
    dv_dx = abs(sensor["flex.V_max"] - sensor["flex.V_min"]) * sensor["flex.N2"] / (sensor["flex.x_s"] *
                                                                                  sensor["flex.N1"] * np.cos(arg) ** 2)
    return lsb / dv_dx


def sensor_parameters(plant: FmuPlant) -> dict | None:
    """The flex sensor's parameters from the plant FMU, or None for a plant without them."""
    if any(n not in plant.vr for n in SENSOR_VARIABLES):
        return None
    return dict(zip(SENSOR_VARIABLES, (float(v) for v in plant.get(SENSOR_VARIABLES))))


def tie_bands(sc: Scenario, result, plant: FmuPlant) -> dict:
    """Per position metric, the band [mm] inside which a comparison of it is a tie: max(TIE_FLOOR,
    one ADC step at x_d) where the metric is read. rms_error: the RMS over the window of the step
    at x_d(t); max_min_error: [at the instant of the max, of the min]; settling_time: {"band": the
    step at x_d at the window's end, "early"/"late": the settling time with the tolerance widened /
    narrowed by that band}."""
    sensor = sensor_parameters(plant)
    t, e = result.time, error(result)
    out = {}
    for m in sc.metrics:
        if m.kind not in POSITION_KINDS:
            continue
        inside = (t >= m.window[0]) & (t < m.window[1])
        step = adc_step(sensor, result["x_ref"][inside]) if sensor else np.zeros(int(inside.sum()))
        band = np.maximum(step, TIE_FLOOR)
        if m.kind == "rms_error":
            out[m.name] = float(np.sqrt(np.mean(band ** 2)))
        elif m.kind == "max_min_error":
            ei = e[inside]
            out[m.name] = [float(band[int(np.argmax(ei))]), float(band[int(np.argmin(ei))])]
        else:
            b = float(band[-1])
            ae = np.abs(e[inside])
            out[m.name] = {"band": b, "early": settling_time(t[inside], ae, m.tolerance + b, m.window),
                           "late": settling_time(t[inside], ae, m.tolerance - b, m.window)}
    return out
