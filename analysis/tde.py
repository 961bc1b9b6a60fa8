"""The time-delay (TDE) loop of Eqs 28-32: its error recursion, its law linearised from the
declaration, the characteristic polynomial and the stable range of B_bar, the (dt, B_bar)
stability map and the analysis checked against a simulation."""

from __future__ import annotations

import functools
import math

import control as ct
import numpy as np

from smarobot.controllers import FlexSensorReader, TimeDelayController, position_reference
from smarobot.cosim.blocks import native
from smarobot.cosim.master import CoSimulation, block_node, fmu_node
from smarobot.models.soft_robot import IDEAL_INSTRUMENTS


from .loops import check_dt, controller_tf, discretize, padded, schur_stable


# --- the discrete TDE loop -------------------------------------------------------------------------
def tde_error_recursion(gamma: float) -> dict:
    """eps_k = (1 - gamma) eps_{k-1} + (1 - gamma) dv_k + dA_k/B: bounded iff |1 - gamma| < 1."""
    return {"gamma": gamma, "factor": 1.0 - gamma, "bounded": abs(1.0 - gamma) < 1.0}


# --- the TDE law, from its declaration -------------------------------------------------------------
@functools.lru_cache(maxsize=256)
def _tde_law_cached(dt: float, params: tuple) -> tuple:
    tf = controller_tf("tde", dt, {**dict(params), "B": 1.0})
    num, den = (np.atleast_1d(np.squeeze(a)) for a in (tf.num[0][0], tf.den[0][0]))
    return num / den[0], den / den[0]


def tde_law(dt: float, params: dict | None = None) -> tuple:
    """(N, D), polynomials in z (highest power first, D monic): the TDE controller of Eq 32 from
    -x to V is B_bar N(z)/D(z) (linear in B_bar), linearised from its declaration."""
    given = tuple(sorted((k, float(v)) for k, v in (params or {}).items() if k != "B"))
    return _tde_law_cached(float(dt), given)


def _tde_polynomial_parts(L: float, params: dict | None = None) -> tuple:
    """(p0, p1): the characteristic polynomial p0 + gamma p1 of the TDE law on the zero-order-hold
    double integrator x'' = u/B (gamma = B_bar/B)."""
    N, D = tde_law(L, params)
    P = ct.c2d(ct.tf([1.0], [1.0, 0.0, 0.0]), L, "zoh")          # 1/s^2: the plant with B = 1
    n, d = (np.atleast_1d(np.squeeze(a)) for a in (P.num[0][0], P.den[0][0]))
    return tuple(padded(np.polymul(D, d), np.polymul(N, n)))


def tde_characteristic_polynomial(gamma: float, L: float, params: dict | None = None) -> np.ndarray:
    """Coefficients (highest power first) of the sampled-data characteristic polynomial."""
    p0, p1 = _tde_polynomial_parts(L, params)
    return p0 + gamma * p1


def tde_gamma_range(L: float, params: dict | None = None, gamma_max: float = 3.0, n: int = 3001) -> tuple:
    """The interval of gamma = B_bar/B for which all roots lie inside the unit circle."""
    check_dt(L)
    gammas = np.linspace(1e-4, gamma_max, n)
    p0, p1 = _tde_polynomial_parts(L, params)
    stable = np.array([schur_stable(p0 + g * p1) for g in gammas])
    if not stable.any():
        return (math.nan, math.nan)
    idx = np.flatnonzero(stable)
    return (float(gammas[idx[0]]), float(gammas[idx[-1]]))


def tde_loop_stability(pd: ct.TransferFunction, dt: float, params: dict | None = None):
    """A function B_bar -> closed-loop stable?, for TDE around the discrete plant pd.

    The TDE law linearised from its declaration is C(z) = B_bar N(z)/D(z) (tde_law); with
    pd = n(z)/d(z) the closed loop's characteristic polynomial is D(z) d(z) + B_bar N(z) n(z): two
    fixed polynomials, so each verdict is one root computation (no transfer-function algebra; the
    same poles as ct.feedback(C pd, 1))."""
    N, D = tde_law(dt, params)
    num, den = (np.atleast_1d(np.squeeze(a)) for a in (pd.num[0][0], pd.den[0][0]))
    p0, p1 = padded(np.polymul(D, den), np.polymul(N, num))
    return lambda B: schur_stable(p0 + float(B) * p1)


def stability_map(plant: ct.StateSpace, B_values, dt_values, params: dict | None = None) -> np.ndarray:
    """stable[i, j] for B_bar = B_values[i] and dt = dt_values[j] (TDE around the linear plant)."""
    out = np.zeros((len(B_values), len(dt_values)), dtype=bool)
    for j, dt in enumerate(dt_values):
        stable = tde_loop_stability(discretize(plant, dt), dt, params)
        for i, b in enumerate(B_values):
            out[i, j] = stable(b)
    return out


def stable_B_range(plant: ct.StateSpace, dt: float, params: dict | None = None, lo=1e-5, hi=1.0,
                   n: int = 121) -> tuple:
    """(B_min, B_max): the interval of B_bar for which the linearised TDE loop is stable.

    A log-spaced scan finds the first stable interval, whose ends are refined by bisection;
    (nan, nan) if no B_bar in [lo, hi] is stable."""
    stable = tde_loop_stability(discretize(plant, dt), dt, params)

    grid = np.geomspace(lo, hi, n)
    flags = [stable(b) for b in grid]
    if not any(flags):
        return (math.nan, math.nan)
    i0 = flags.index(True)
    i1 = i0
    while i1 + 1 < n and flags[i1 + 1]:
        i1 += 1

    def edge(a, b):                     # a stable, b unstable
        for _ in range(30):
            m = math.sqrt(a * b)
            a, b = (m, b) if stable(m) else (a, m)
        return math.sqrt(a * b)
    b_min = grid[0] if i0 == 0 else edge(grid[i0], grid[i0 - 1])
    b_max = grid[-1] if i1 == n - 1 else edge(grid[i1], grid[i1 + 1])
    return (float(b_min), float(b_max))


def largest_stable_B(plant: ct.StateSpace, dt: float, params: dict | None = None) -> float:
    """The B_bar at which the linearised TDE loop loses stability (upper end of the stable range)."""
    return stable_B_range(plant, dt, params)[1]


# --- analysis against simulation --------------------------------------------------------------------
def simulate_tde(plant, point, B: float, dt: float, duration: float = 120.0, step_mm: float = 2.0,
                 start: dict | None = None) -> dict:
    """Close the TDE loop around the nonlinear plant FMU at an operating point: the reference
    steps by step_mm at t = 2 s; an ideal sensor. Returns the trajectory and how it ends."""
    check_dt(dt)
    x0 = float(point.values["flex.x_f"])
    ref = native(position_reference("step", at=2.0, initial=x0, value=x0 + step_mm), dt)
    tde = native(TimeDelayController, dt, B=B, tau_f=0.0, u_start=point.V)   # the literal Eq 32 the analysis models
    fmus = [fmu_node("plant", plant, start={**(start or {}), **point.values, **IDEAL_INSTRUMENTS})]
    cosim = CoSimulation(dt, fmus, [block_node("reference", ref), block_node("reader", native(FlexSensorReader, dt)),
                                    block_node("controller", tde)])
    r = cosim.run(duration, progress=False)
    e = r["x_ref"] - r["x_meas"]
    tail = r.time >= duration - 30.0
    return {"B": B, "dt": dt, "time": r.time, "x_meas": r["x_meas"], "x_ref": r["x_ref"], "V_sma2": r["V_sma2"],
            "tail_rms_error": float(np.sqrt(np.mean(e[tail] ** 2))), "tail_peak_to_peak": float(np.ptp(r["x_meas"][tail])),
            "tail_voltage_peak_to_peak": float(np.ptp(r["V_sma2"][tail]))}
