"""Loop analysis with python-control: the TDE error dynamics and the linearised loops.

* Eq 31: e'' + (lambda + zeta) e' + lambda zeta e = 0, the error dynamics TDE aims at.
* The discrete TDE loop: the TDE error recursion eps_k = (1 - gamma) eps_{k-1} + ..., bounded iff
  0 < gamma = B_bar/B < 2; and the sampled-data characteristic polynomial of the TDE law on a
  zero-order-hold double integrator x'' = u/B (docs/reading.md section 3):
      z (z - 1)^3 + (gamma/2)(z + 1)[(z - 1)^2 + K_D L z (z - 1) + K_P L^2 z^2] = 0,
  with the TDE law taken from its declaration (tde_law; tests check it against this closed form).
* The plant linearised from its FMU (analysis/linearize.py) on a heating branch, a cooling branch
  and inside a minor loop; its second-order reduction (Eq 25, B = J/omega).
* Each position controller as a discrete transfer function from -x to V at the sample time dt,
  linearised exactly from its declaration (a SampledBlock: analysis/sampled.py) at the loop's
  steady state, never written by hand; around the zero-order-hold discretisation of the
  linearised plant: closed-loop poles, gain,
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

from smarobot.controllers import REGISTRY
from smarobot.cosim.blocks import BlockError, with_params
from smarobot.cosim.loop import plots
from smarobot.models.errors import SmarobotError
from smarobot.models.sensors import PwmDriver
from smarobot.models.stiffness import N_WIRES, BendingStiffness, StiffnessWires

from .sampled import LinearisationError, equations, linearize

DT_GRID = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5)     # s: the sample times the stability maps sweep
L_GRID = (0.001, 0.02, 0.05, 0.1, 0.5, 1.0)     # s: the delays of the TDE's gamma ranges
MARGINAL = 1e-3       # |spectral radius - 1| below this: poles on the unit circle (uncontrolled integrators;
                      # a repeated one is computed to only about 1e-4)


class AnalysisError(SmarobotError, ValueError):
    """A request the analysis cannot serve; the message says what was expected."""


def check_dt(dt):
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


# --- controllers linearised from their declarations (analysis/sampled.py) ---------------------------
X_OP = 35.0                                          # mm: the default operating point of the loop
V_OP = PwmDriver.params["V_max"].value / 2           # V: a default command inside every driver's range
S_B_OP = (BendingStiffness.params["E1"].value * BendingStiffness.params["I1"].value
          + N_WIRES * StiffnessWires.params["E_M"].value * BendingStiffness.params["I3"].value)  # N m2, Eq 10
COMMAND_INPUT = "x_meas"                             # the loop is closed through the measured position
# The analysed controllers that are a registry controller with parameters overridden. "tde" is the
# literal Eq 32 (tau_f = 0: no low-pass on x_meas), the law the TDE stability analysis is about
# (docs/reading.md section 3; simulate_tde runs it); "tde_filtered" the declaration as it runs.
VARIANTS = {"tde": ("tde", {"tau_f": 0.0}), "tde_filtered": ("tde", {}),
            "estimated_force_smc": ("estimated_force", {"alpha": 0.0})}  # the SMC part: no RBF learning


def controller_params(cls, dt: float, params: dict | None = None) -> SimpleNamespace:
    """The parameter values of a controller declaration at sample time dt, as attributes (c.lam, c.B):
    the declaration's defaults with `params` overridden (checked as a scenario's are)."""
    cls = REGISTRY.get(cls, cls)
    block = _block(cls, dt, params)
    return SimpleNamespace(dt=dt, **{n: block.param_value(n) for n in cls.params})


def _block(cls, dt, params):

    try:
        return with_params(cls, {"period": dt, **(params or {})})
    except BlockError as e:
        raise AnalysisError(str(e)) from None


def _controller_class(name) -> tuple:
    """(class, parameter overrides) of a registry name, an analysed variant or a SampledBlock class."""
    if isinstance(name, type):
        return name, {}
    base, params = VARIANTS.get(name, (name, {}))
    if base not in REGISTRY:
        raise AnalysisError(f"no linear model for controller {name!r} (expected one of "
                            f"{', '.join(dict.fromkeys([*REGISTRY, *VARIANTS]))}, or a SampledBlock class)")
    return REGISTRY[base], dict(params)


def operating_inputs(cls, x_op: float = X_OP, S_b: float = S_B_OP) -> dict:
    """The loop's signals at a steady state at x_op with the reference constant: x_d = x = x_op, the
    reference's derivatives 0, the stiffness estimate S_b."""
    loop = {"x_ref": x_op, "x_meas": x_op, "x_ref_dot": 0.0, "x_ref_ddot": 0.0, "S_b_est": S_b}
    missing = [n for n in cls.inputs if n not in loop]
    if missing:
        raise AnalysisError(f"{cls.__name__}: no operating point for its input {missing[0]!r} (the analysis "
                            f"knows {', '.join(loop)})")
    return {n: loop[n] for n in cls.inputs}


def controller_linearisation(name, dt: float, params: dict | None = None, x_op: float = X_OP,
                             V_op: float = V_OP, S_b: float = S_B_OP, plant: dict | None = None,
                             start: dict | None = None):
    """The exact discrete linearisation (analysis/sampled.py) of a position controller at sample
    time dt, about its steady state at x_op with the reference constant and its command held at
    V_op (volts; the memory that the command output reads starts there after the first sample,
    so an integrating controller sits at V_op with its saturation inactive). The command's scale to
    volts is the one the controller declares to plot (`plots`, a function of the plant's
    parameters `plant` for PWM). `start`: memories to find the steady state from (steady_state).
    Returns (Linearisation, command output, its scale to volts)."""


    check_dt(dt)
    cls, variant = _controller_class(name)
    try:
        raw = equations(cls)
    except (LinearisationError, SmarobotError) as e:
        raise AnalysisError(f"controller {name!r}: {e}") from None
    signal, scale, _ = plots(cls)["input"]
    scale = float(scale(plant or {}) if callable(scale) else scale)
    memory = next((n for n, sym in raw["x"].items() if raw["out"][signal] == sym), None)
    hold = {memory: V_op / scale} if memory is not None else {}
    try:
        lin = linearize(_block(cls, dt, {**variant, **(params or {})}), operating_inputs(cls, x_op, S_b), hold=hold,
                        start=start)
    except LinearisationError as e:
        raise AnalysisError(str(e)) from None
    return lin, signal, scale


def controller_ss(name, dt: float, params: dict | None = None, **point) -> ct.StateSpace:
    """The controller's state-space model from -x_meas [mm] to its command in volts (every memory a
    state: not minimal; controller_tf is in lowest terms)."""
    lin, signal, scale = controller_linearisation(name, dt, params, **point)
    return lin.siso(COMMAND_INPUT, signal, -scale)


def controller_tf(name, dt: float, params: dict | None = None, **point) -> ct.TransferFunction:
    """The position controller `name` (a registry name, an analysed variant or a SampledBlock class)
    as a discrete transfer function from -x_meas [mm] to its command in volts at sample time dt,
    linearised from its declaration (controller_linearisation: x_op, V_op, S_b). The reference is
    constant: its terms and the feed-forward are outside the loop."""
    lin, signal, scale = controller_linearisation(name, dt, params, **point)
    return lin.tf(COMMAND_INPUT, signal, -scale)


def simc_pi(K: float, tau1: float, tau2: float, dt: float, tau_c: float | None = None) -> dict:
    """A PI tuned by the SIMC rules (Skogestad 2003) for the plant K/((tau1 s + 1)(tau2 s + 1))
    sampled at dt: by the half rule a first order with delay, tau = tau1 + tau2/2 and
    theta = tau2/2 + dt/2 (half the lag dropped, half a sample for the hold); then
    k_p = tau/(K (tau_c + theta)) and k_i = k_p / min(tau, 4 (tau_c + theta)).
    tau_c, the closed loop's time constant, is SIMC's one choice; default 3 theta, the smooth
    end of its range (tau_c = theta, the tight end, hunts by a PWM count on the rig:
    docs/controllers.md, "PI"). K in output units per input unit (mm per PWM count for Eq 33)."""
    if not (K > 0 and tau1 > 0 and tau2 >= 0 and dt > 0):
        raise AnalysisError(f"SIMC needs K, tau1, dt > 0 and tau2 >= 0, got K = {K!r}, tau1 = {tau1!r}, "
                            f"tau2 = {tau2!r}, dt = {dt!r}")
    tau, theta = tau1 + tau2 / 2, tau2 / 2 + dt / 2
    tau_c = 3 * theta if tau_c is None else tau_c
    kp = tau / (K * (tau_c + theta))
    tau_i = min(tau, 4 * (tau_c + theta))
    return {"kp": kp, "ki": kp / tau_i, "tau": tau, "theta": theta, "tau_c": tau_c, "tau_i": tau_i}


def reduced(plant) -> ct.TransferFunction:
    """The SISO transfer function V -> x_meas after pole-zero cancellation: states the input does
    not reach (SMA-3) and the martensite fraction's integrator that its zero cancels."""
    sys = plant if isinstance(plant, ct.TransferFunction) else ct.tf(ct.ss(plant.A, plant.B, plant.C[:1], plant.D[:1]))
    return ct.minreal(sys, tol=1e-6, verbose=False)


def discretize(plant, dt: float) -> ct.TransferFunction:
    """Zero-order-hold discretisation of the reduced plant."""
    check_dt(dt)
    with warnings.catch_warnings():      # scipy's BadCoefficients for the cancelled tiny terms
        warnings.simplefilter("ignore", UserWarning)
        return ct.c2d(reduced(plant), dt, "zoh")


def closed_loop(plant_d: ct.TransferFunction, controller: ct.TransferFunction) -> dict:
    """Closed-loop poles and the margins of the loop L = C P (negative feedback on x)."""
    loop = controller * plant_d
    cl = ct.feedback(loop, 1)
    poles = np.asarray(ct.poles(cl))
    if not np.any(np.asarray(loop.num[0][0])):   # no gain (inside a minor loop): nothing feeds back, and
        poles = np.concatenate([ct.poles(controller), ct.poles(plant_d)])   # the open-loop poles stay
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


# --- a loop with no gain: open, not "stable" --------------------------------------------------------
GAIN_TOL = 1e-9        # mm/V: a plant gain below this at every frequency is rounding noise
GAIN_OMEGA = np.logspace(-3, 2, 51)     # rad/s: where peak_gain looks (the plant's poles: 0.1 to 10 rad/s)
OPEN_PLANT = "no gain from V on this branch: the loop is open"
OPEN_CONTROLLER = ("the controller has no gain from x_meas at the operating point (inside a deadband, or a "
                   "saturation active): the loop is open")


def _coefficients(tf) -> np.ndarray:
    return np.atleast_1d(np.squeeze(tf.num[0][0]))


def peak_gain(plant) -> float:
    """The largest |G(j omega)| [mm/V] of the reduced plant V -> x_meas over GAIN_OMEGA: its gain
    whatever its DC gain (an integrator's is infinite, a branch held's 0)."""
    g = reduced(plant)
    return float(np.max(np.abs(g(1j * GAIN_OMEGA))))


def plant_has_gain(gain: float) -> bool:
    """Does a branch's plant act at all (gain: peak_gain [mm/V])? Inside a minor loop, or on a
    branch that the model holds (a flat or elastic one), the linearisation's gain is rounding noise
    (1e-16) and any closed-loop verdict on it would be the controller's poles alone."""
    return bool(math.isfinite(gain) and abs(gain) > GAIN_TOL)


def loop_verdict(plant_d: ct.TransferFunction, controller: ct.TransferFunction, plant_gain: float) -> dict:
    """closed_loop(plant_d, controller), or {"status": "open", "note": why} when the plant (its
    peak_gain) or the controller (a transfer function that is exactly zero) has no gain: no
    spectral radius or margins are made up for a loop that is not closed."""
    if not plant_has_gain(plant_gain):
        return {"status": "open", "stable": False, "note": OPEN_PLANT}
    if not np.any(_coefficients(controller)):
        return {"status": "open", "stable": False, "note": OPEN_CONTROLLER}
    return closed_loop(plant_d, controller)


def schur_stable(poly: np.ndarray) -> bool:
    """All roots strictly inside the unit circle."""
    return bool(np.max(np.abs(np.roots(poly))) < 1.0)


def padded(*polys) -> list:
    width = max(len(p) for p in polys)
    return [np.concatenate([np.zeros(width - len(p)), p]) for p in polys]


def _stable(plant_d: ct.TransferFunction, controller: ct.TransferFunction) -> bool:
    """Every closed-loop pole strictly inside the unit circle, from the characteristic polynomial
    d_c d_p + n_c n_p alone (as the TDE map decides: at a small dt a slow stable pole is within
    MARGINAL of 1, which closed_loop would call marginal)."""
    nc, dc = _coefficients(controller), np.atleast_1d(np.squeeze(controller.den[0][0]))
    npl, dpl = _coefficients(plant_d), np.atleast_1d(np.squeeze(plant_d.den[0][0]))
    p0, p1 = padded(np.polymul(dc, dpl), np.polymul(nc, npl))
    return schur_stable(p0 + p1)


def gain_stability_map(cls, gain: str, values, dt_values, linear_plant: ct.StateSpace, params: dict | None = None,
                       **point) -> list:
    """stable[i][j]: is the loop of controller `cls` (a SampledBlock class) with its parameter `gain` at
    values[i] and the sample time dt_values[j] stable around `linear_plant` (controller_tf at `point`:
    x_op, V_op, S_b, plant)? None where the controller has no linearisation there (a kink)."""
    out = [[None] * len(dt_values) for _ in values]
    for j, dt in enumerate(dt_values):
        pd = discretize(linear_plant, dt)
        try:                                  # the steady state of the declared gain: where the others start
            start = controller_linearisation(cls, dt, params, **point)[0].memories
        except AnalysisError:
            start = None
        for i, v in enumerate(values):
            try:
                c = controller_tf(cls, dt, {**(params or {}), gain: float(v)}, start=start, **point)
            except AnalysisError:
                continue
            out[i][j] = _stable(pd, c) if np.any(_coefficients(c)) else False
    return out


def stable_range(values, column) -> tuple | None:
    """(lowest, highest) value of a map's column that is stable, None if none is."""
    stable = [float(v) for v, ok in zip(values, column) if ok]
    return (min(stable), max(stable)) if stable else None
