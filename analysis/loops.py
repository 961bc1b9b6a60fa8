"""Loop analysis with python-control: the TDE error dynamics and the linearised loops.

* Eq 31: e'' + (lambda + zeta) e' + lambda zeta e = 0, the error dynamics TDE aims at.
* The discrete TDE loop: the TDE error recursion eps_k = (1 - gamma) eps_{k-1} + ..., bounded iff
  0 < gamma = B_bar/B < 2; and the sampled-data characteristic polynomial of the TDE law on a
  zero-order-hold double integrator x'' = u/B (docs/reading.md section 3):
      z (z - 1)^3 + (gamma/2)(z + 1)[(z - 1)^2 + K_D L z (z - 1) + K_P L^2 z^2] = 0.
* The plant linearised from its FMU (analysis/linearize.py) on a heating branch, a cooling branch
  and inside a minor loop; its second-order reduction (Eq 25, B = J/omega).
* Each position controller as a discrete transfer function from -x to V at the sample time dt,
  around the zero-order-hold discretisation of the linearised plant: closed-loop poles, gain,
  phase and delay margins, Bode and Nyquist plots, and a stability map over (B_bar, dt).
  The controller acts on the sample it reads and its output is held over the next step: the
  loop is the standard sampled-data loop, with no delay beyond the zero-order hold.
"""

from __future__ import annotations

import math
import warnings
from types import SimpleNamespace

import control as ct
import numpy as np

from smarobot.controllers import REGISTRY, EstimatedForceController, IncrementalPI, TimeDelayController
from smarobot.models.errors import SmarobotError
from smarobot.models.soft_robot import IDEAL_INSTRUMENTS
from smarobot.models.sensors import PWM_FULL_SCALE, PwmDriver


MARGINAL = 1e-3       # |spectral radius - 1| below this: poles on the unit circle (uncontrolled integrators;
                      # a repeated one is computed to only about 1e-4)


class AnalysisError(SmarobotError, ValueError):
    """A request the analysis cannot serve; the message says what was expected."""


def _check_dt(dt):
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise AnalysisError(f"the sample time dt must be a positive number of seconds, got {dt!r}")


# --- Eq 31 ---------------------------------------------------------------------------------------
def error_dynamics(lam: float, zeta: float) -> dict:
    """Poles, natural frequency, damping ratio and settling times of Eq 31."""
    sys = ct.tf([lam * zeta], [1.0, lam + zeta, lam * zeta])      # unit DC gain: step settles to 1
    poles = ct.poles(sys)
    # of s^2 + 2 zeta w_n s + w_n^2 as a whole (ct.damp would give each real pole its own |p| and damping 1)
    wn, damping = math.sqrt(lam * zeta), (lam + zeta) / (2 * math.sqrt(lam * zeta))
    info2 = ct.step_info(sys, SettlingTimeThreshold=0.02)
    info5 = ct.step_info(sys, SettlingTimeThreshold=0.05)
    return {"lambda": lam, "zeta": zeta, "K_D": lam + zeta, "K_P": lam * zeta,
            "poles": [complex(p) for p in poles], "natural_frequency": wn,
            "damping_ratio": damping, "settling_time_2pct": float(info2["SettlingTime"]),
            "settling_time_5pct": float(info5["SettlingTime"]), "system": sys}


# --- the discrete TDE loop -------------------------------------------------------------------------
def tde_error_recursion(gamma: float) -> dict:
    """eps_k = (1 - gamma) eps_{k-1} + (1 - gamma) dv_k + dA_k/B: bounded iff |1 - gamma| < 1."""
    return {"gamma": gamma, "factor": 1.0 - gamma, "bounded": abs(1.0 - gamma) < 1.0}


def _tde_numerator(L: float, K_D: float, K_P: float) -> np.ndarray:
    """(z - 1)^2 + K_D L z (z - 1) + K_P L^2 z^2: the numerator of the TDE law (Eq 32) over L^2."""
    return np.array([1.0 + K_D * L + K_P * L**2, -2.0 - K_D * L, 1.0])


def _tde_polynomial_parts(L: float, K_D: float, K_P: float) -> tuple:
    """(p0, p1) with the characteristic polynomial p0 + gamma p1 (both of degree 4)."""
    p0 = np.array([1.0, -3.0, 3.0, -1.0, 0.0])                      # z (z - 1)^3
    p1 = 0.5 * np.polymul([1.0, 1.0], _tde_numerator(L, K_D, K_P))   # (1/2)(z + 1)[...]
    return p0, np.concatenate([[0.0], p1])


def tde_characteristic_polynomial(gamma: float, L: float, K_D: float, K_P: float) -> np.ndarray:
    """Coefficients (highest power first) of the sampled-data characteristic polynomial."""
    p0, p1 = _tde_polynomial_parts(L, K_D, K_P)
    return p0 + gamma * p1


def _schur_stable(poly: np.ndarray) -> bool:
    """All roots strictly inside the unit circle."""
    return bool(np.max(np.abs(np.roots(poly))) < 1.0)


def tde_gamma_range(L: float, K_D: float, K_P: float, gamma_max: float = 3.0, n: int = 3001) -> tuple:
    """The interval of gamma = B_bar/B for which all roots lie inside the unit circle."""
    _check_dt(L)
    gammas = np.linspace(1e-4, gamma_max, n)
    p0, p1 = _tde_polynomial_parts(L, K_D, K_P)
    stable = np.array([_schur_stable(p0 + g * p1) for g in gammas])
    if not stable.any():
        return (math.nan, math.nan)
    idx = np.flatnonzero(stable)
    return (float(gammas[idx[0]]), float(gammas[idx[-1]]))


# --- controllers as discrete transfer functions from -x_meas [mm] to V [V] ---------------------------
def controller_params(cls, dt: float, params: dict | None = None) -> SimpleNamespace:
    """The parameter values of a controller declaration at sample time dt, as attributes (c.lam, c.B):
    the declaration's defaults with `params` overridden (checked as a scenario's are)."""
    from smarobot.cosim.blocks import with_params

    cls = REGISTRY.get(cls, cls)
    block = with_params(cls, {"period": dt, **(params or {})})
    return SimpleNamespace(dt=dt, **{n: block.param_value(n) for n in cls.params})


def controller_tf(name: str, dt: float, params: dict | None = None) -> ct.TransferFunction:
    """The linear part of a position controller at sample time dt (the feed-forward and the
    reference terms are outside the loop; saturations are ignored)."""
    _check_dt(dt)
    params = dict(params or {})
    z = ct.tf([1.0, 0.0], [1.0], dt)
    if name == "tde":
        c = controller_params(TimeDelayController, dt, params)
        K_D, K_P, L = c.lam + c.zeta, c.lam * c.zeta, dt
        return c.B * ((z - 1) ** 2 + K_D * L * z * (z - 1) + K_P * L**2 * z**2) / (L**2 * z * (z - 1))
    if name in ("estimated_force", "estimated_force_smc"):
        c = controller_params(EstimatedForceController, dt, params)
        s_of_e = c.c + (z - 1) / (dt * z)                   # s = c e + de/dt, de/dt by a backward difference
        smc = c.psi * (c.q + c.eps / c.delta)               # sat(s/delta) = s/delta inside the boundary layer
        if name == "estimated_force_smc":
            return smc * s_of_e
        # the RBF near e = 0: u_RBF = sum_n w_n h_n, each w_n integrating alpha s h_n (per sample,
        # after the output): psi alpha sum(h_n^2) / (z - 1)
        n = sum(1 for k in EstimatedForceController.params if k.startswith("D_e_"))      # the RBF centres
        h0 = [math.exp(-(getattr(c, f"D_e_{i}") ** 2 + getattr(c, f"D_de_{i}") ** 2) / (2 * c.sigma**2))
              for i in range(n)]
        gain = c.alpha * sum(h * h for h in h0) * (dt if c.rbf_continuous else 1.0)
        return (smc + c.psi * gain / (z - 1)) * s_of_e
    if name == "pi":
        volts_per_count = params.pop("V_supply", PwmDriver.params["V_supply"].value) / PWM_FULL_SCALE
        c = controller_params(IncrementalPI, dt, params)
        return volts_per_count * (c.kp * z / (z - 1) + c.ki * dt * z**2 / (z - 1) ** 2 + c.kd / dt)
    raise AnalysisError(f"no linear model for controller {name!r} (expected tde, estimated_force, "
                        f"estimated_force_smc or pi)")


def reduced(plant) -> ct.TransferFunction:
    """The SISO transfer function V -> x_meas after pole-zero cancellation: states the input does
    not reach (SMA-3) and the martensite fraction's integrator that its zero cancels."""
    sys = plant if isinstance(plant, ct.TransferFunction) else ct.tf(ct.ss(plant.A, plant.B, plant.C[:1], plant.D[:1]))
    return ct.minreal(sys, tol=1e-6, verbose=False)


def discretize(plant, dt: float) -> ct.TransferFunction:
    """Zero-order-hold discretisation of the reduced plant."""
    _check_dt(dt)
    with warnings.catch_warnings():      # scipy's BadCoefficients for the cancelled tiny terms
        warnings.simplefilter("ignore", UserWarning)
        return ct.c2d(reduced(plant), dt, "zoh")


def closed_loop(plant_d: ct.TransferFunction, controller: ct.TransferFunction) -> dict:
    """Closed-loop poles and the margins of the loop L = C P (negative feedback on x)."""
    loop = controller * plant_d
    cl = ct.feedback(loop, 1)
    poles = np.asarray(ct.poles(cl))
    rho = float(np.max(np.abs(poles))) if len(poles) else 0.0
    with warnings.catch_warnings():      # python-control's notice that it uses the 'frd' method
        warnings.simplefilter("ignore", UserWarning)
        gm, pm, sm, wpc, wgc, wms = ct.stability_margins(loop)
    delay = (math.radians(pm) / wgc) if (np.isfinite(pm) and np.isfinite(wgc) and wgc > 0) else math.inf
    status = "marginal" if abs(rho - 1.0) < MARGINAL else "stable" if rho < 1.0 else "unstable"
    return {"poles": poles, "spectral_radius": rho, "stable": status == "stable", "status": status,
            "gain_margin_db": float(20 * np.log10(gm)) if np.isfinite(gm) and gm > 0 else math.inf,
            "phase_margin_deg": float(pm), "stability_margin": float(sm),
            "phase_crossover_rad_s": float(wpc), "gain_crossover_rad_s": float(wgc),
            "delay_margin_s": float(delay), "loop": loop}


def tde_loop_stability(pd: ct.TransferFunction, dt: float, params: dict | None = None):
    """A function B_bar -> closed-loop stable?, for TDE around the discrete plant pd.

    With C(z) = B_bar N(z) / (L^2 z (z - 1)) and pd = n(z)/d(z), the closed loop's characteristic
    polynomial is L^2 z (z - 1) d(z) + B_bar N(z) n(z): two fixed polynomials, so each verdict is
    one root computation (no transfer-function algebra; the same poles as ct.feedback(C pd, 1))."""
    c = controller_params(TimeDelayController, dt, {k: v for k, v in (params or {}).items() if k != "B"})
    num, den = (np.atleast_1d(np.squeeze(a)) for a in (pd.num[0][0], pd.den[0][0]))
    p0 = np.polymul(dt**2 * np.array([1.0, -1.0, 0.0]), den)
    p1 = np.polymul(_tde_numerator(dt, c.lam + c.zeta, c.lam * c.zeta), num)
    width = max(len(p0), len(p1))
    p0, p1 = (np.concatenate([np.zeros(width - len(p)), p]) for p in (p0, p1))
    return lambda B: _schur_stable(p0 + float(B) * p1)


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
    from smarobot.controllers import FlexSensorReader, position_reference
    from smarobot.cosim.blocks import native
    from smarobot.cosim.master import CoSimulation, block_node, fmu_node

    _check_dt(dt)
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
