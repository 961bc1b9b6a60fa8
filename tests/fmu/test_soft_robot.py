"""The SoftRobot plant as a real compiled FMU: it validates, agrees with the Python reference
simulation of the same diagram (fmpy CS and ME, libcosim), does not depend on the
communication step, has directional derivatives that match finite differences on every
hysteresis branch, stays physical over long random runs, rejects out-of-range inputs with a
clear FMI error, and has reproducible seeded sensor noise and ADC quantisation.

The FMU is built once per module. Agreement metric (as in test_examples.py): for each
continuous state, max |fmu - reference| / max |reference| over every communication point.
"""

import ctypes
import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
from support.cosim import run_libcosim
from support.fmi import Instance, rejected

from smarobot.fmu.build import build_fmu
from smarobot.models.reference import ReferenceSimulator
from smarobot.models.soft_robot import SoftRobot

STATES = ["stiffness_heat.T", "tendon_heat.T", "tendon_phase.xi", "tendon_phase.w", "bend.beta", "bend.omega",
          "flex.x_f"]
DERIVATIVES = [f"der({s})" for s in STATES]
INPUTS = ["V_sma2", "PWM_sma2", "i_sma3", "V_sma3"]
OUTPUTS = ["x", "V_sensor", "F_d", "beta", "S_b", "E3", "R3", "T3", "xi3", "T2", "xi2", "sigma2"]
MEMORIES = ["stiffness_heat.heating", "stiffness_heat.T_max", "stiffness_phase.branch", "stiffness_phase.xi_M",
            "stiffness_phase.xi_A", "stiffness_phase.xi_r", "tendon_phase.branch", "tendon_phase.gain", "tendon_phase.theta_o"] + [f"tendon_phase.{v}{j}" for j in range(1, 5) for v in ("theta_r", "xi_r")]

T_AMB = 25.0
S_B_MIN = 56e9 * 6.359e-15 + 4 * 25e9 * 3.066e-15     # E1 I1 + 4 E_M I3 = 662.7e-6 N m^2 (all martensite)
S_B_MAX = 56e9 * 6.359e-15 + 4 * 44e9 * 3.066e-15     # E1 I1 + 4 E_A I3 = 895.7e-6 N m^2 (all austenite)
CS_TIGHT = {"solver.rtol": 1e-10, "solver.atol": 1e-12}

# The agreement run: SMA-2 heated into its transformation (T2 reaches 73.8 degC, between A_s = 68
# and A_f = 78; xi2 falls to 0.62, x reaches 33 mm) and cooled back through it at 3.5 V; an SMA-3
# pulse of 1.0 A (T3 reaches 45.8 degC = A_f: xi3 goes 1 -> 0 -> 1). Input changes at 5, 20, 40 and
# 60 s are multiples of every communication step used below.
STOP, STEP = 80.0, 0.05
PROFILE = {
    "V_sma2": lambda t: 4.3 if 5.0 <= t < 60.0 else 3.5,
    "i_sma3": lambda t: 1.0 if 20.0 <= t < 40.0 else 0.0,
}


# --- fixtures and helpers -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plant_model():
    return SoftRobot().compile()


@pytest.fixture(scope="module")
def plant(plant_model, tmp_path_factory):
    """The path of SoftRobot.fmu, built once for this module."""
    return build_fmu(plant_model, tmp_path_factory.mktemp("soft_robot") / "SoftRobot.fmu")


@pytest.fixture(scope="module")
def reference(plant_model):
    return ReferenceSimulator(plant_model, rtol=1e-11, atol=1e-12).simulate(STOP, STEP, inputs=PROFILE)


def fmpy_input(profile, stop=STOP, step=STEP):
    """An fmpy input table (all four inputs) with the same zero-order hold as the reference."""
    t = np.arange(0.0, stop + step / 2, step)
    tt = np.repeat(t, 2)[1:]       # equal time stamps: fmpy steps instead of interpolating
    table = np.zeros(len(tt), dtype=[("time", np.float64)] + [(n, np.float64) for n in INPUTS])
    table["time"] = tt
    for name, f in profile.items():
        table[name] = np.repeat([f(x) for x in t], 2)[:-1]
    return table


def relative_error(actual, expected):
    return np.max(np.abs(actual - expected)) / max(np.max(np.abs(expected)), 1e-300)


def run_cs(inst, segments, t=0.0, h=STEP, record=()):
    """Hold inputs over consecutive segments [(duration, {input: value}), ...]; record `record`
    after every step. Returns (end time, array of records)."""
    fmu, rows = inst.fmu, []
    vr = [inst.vr[n] for n in record]
    for duration, values in segments:
        inst.set(values)
        for _ in range(int(round(duration / h))):
            fmu.doStep(t, h)
            t += h
            if record:
                rows.append(fmu.getReal(vr))
    return t, np.array(rows, dtype=float).reshape(len(rows), len(record))


# --- 1. validation ------------------------------------------------------------------------------------
def test_validates_without_problems(plant):
    assert validate_fmu(str(plant)) == []


# --- 2. agreement with the reference ---------------------------------------------------------------------
# Measured (max |fmu - ref| / max |ref|): CS at rtol 1e-10 at most 1.0e-8 (bend.omega), the other
# states <= 4e-11; ME (CVODE, rtol 1e-10) 1.5e-6 for bend.omega, <= 2.2e-7 for the other states;
# libcosim as fmpy CS. bend.omega is a small (|omega| <= 0.12 rad/s), fast, lightly damped
# oscillation excited by every input step, so CVODE's error there is relatively the largest: 1e-5.
# tendon_phase.w lives on the scale of the reversal width (1 mK): CVODE's absolute error of 4e-8 K in it
# (measured, where the SMA-3 pulse's stress makes theta retreat) is 4e-5 of its largest value.
ME_BOUND = {s: 1e-6 for s in STATES} | {"bend.omega": 1e-5, "tendon_phase.w": 1e-4}


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_fmpy_agrees_with_reference(plant, reference, fmi_type):
    """Every state within 1e-6 (CS, rtol 1e-10) or ME_BOUND (CVODE, rtol 1e-10) of the reference;
    in CS also the outputs that depend on the hysteresis memories (xi3, S_b) and x."""
    cs = fmi_type == "CoSimulation"
    extra = ["x", "xi3", "S_b", "T3", "T2", "xi2"] if cs else []
    res = simulate_fmu(str(plant), fmi_type=fmi_type, stop_time=STOP, output_interval=STEP,
                       relative_tolerance=1e-10, start_values=CS_TIGHT if cs else {},
                       input=fmpy_input(PROFILE), output=STATES + extra, record_events=False)
    idx = np.searchsorted(res["time"], reference["time"], side="right") - 1
    assert np.allclose(res["time"][idx], reference["time"], atol=1e-9)
    # the run really crosses both transformations
    assert reference["xi2"].min() < 0.7 and reference["xi3"].min() < 1e-6 and reference["xi3"][-1] > 0.95
    for s in STATES + extra:
        bound = 1e-6 if cs else ME_BOUND[s]
        assert relative_error(res[s][idx], reference[s]) < bound, s


def test_libcosim_agrees_with_reference(plant, reference):
    res = run_libcosim(plant, STOP, STEP, STATES, start=CS_TIGHT, inputs=PROFILE)
    for s in STATES:
        assert relative_error(res[s], reference[s][1:]) < 1e-6, s


# --- 3. independence of the communication step -------------------------------------------------------
@pytest.mark.parametrize("tolerances, bound", [
    ({}, 1e-5),                                          # defaults rtol 1e-6, atol 1e-9: measured 1.1e-6
    ({"solver.rtol": 1e-8, "solver.atol": 1e-10}, 2e-6),  # measured 9.4e-7 (events: taut, reversals)
])
def test_result_does_not_depend_on_the_communication_step(plant, tolerances, bound):
    """The agreement run stepped at 0.05 s, 0.5 s and 5 s gives the same states every 5 s:
    max |x_h - x_0.05| / (range of the state over the 0.05 s run) < bound."""
    # tendon_phase.w is non-zero only while theta retreats by less than reversal_width (1 mK), which
    # this run never does at a communication point: it has no range to compare against
    states = [s for s in STATES if s != "tendon_phase.w"]
    runs = {}
    for h in (0.05, 0.5, 5.0):
        inst = Instance(plant, "cs").initialize(tolerances)
        every, rows = int(round(5.0 / h)), []
        for k in range(int(round(STOP / h))):
            inst.set({name: f(k * h) for name, f in PROFILE.items()})
            inst.fmu.doStep(k * h, h)
            rows.append(inst.get(*states))
        inst.free()
        rows = np.array(rows)
        runs[h] = (rows[every - 1::every], np.ptp(rows, axis=0))
    fine, span = runs[0.05]
    assert np.all(span > 0)
    for h in (0.5, 5.0):
        err = np.max(np.abs(runs[h][0] - fine), axis=0) / span
        assert np.all(err < bound), dict(zip(states, err))


# --- 4. directional derivatives ---------------------------------------------------------------------------
# Operating points: input segments from rest, then the inputs held at the point.
V_HOT, V_WARM = 4.3, 3.0
OPERATING_POINTS = {
    # (a) everything at ambient, all inputs 0
    "rest": [],
    # (b) SMA-2 on its heating branch, still heating 6 s after the step, theta inside [A_s, A_f] = [52, 95]
    "sma2_heating": [(6.0, {"V_sma2": V_HOT})],
    # (c) SMA-2 on its cooling branch (engaged), theta inside [M_f, M_s] = [42, 92]
    "sma2_cooling": [(60.0, {"V_sma2": V_HOT}), (8.0, {"V_sma2": V_WARM})],
    # (d) SMA-3 heating at 0.8 A, T3 = 33.0 degC inside [A_s, A_f] = [26.7, 45] (SMA-2 transforming too)
    "sma3_heating": [(10.0, {"V_sma2": V_HOT}), (5.0, {"i_sma3": 0.8})],
    # (e) SMA-3 cooling in a minor loop after a 0.7 A pulse: xi_r = 0.47, T3 = 32.0 degC inside
    #     [M_f, M_s_minor] = [25.5, 43.6]
    "sma3_minor_cooling": [(10.0, {"V_sma2": V_HOT}), (30.0, {"i_sma3": 0.7}), (3.0, {"i_sma3": 0.0})],
}

# Non-smooth entries, each compared with the one-sided difference of the side the Jacobian takes:
# * At rest theta stands still (q = dT2/dt = 0): the retreat rate der(tendon_phase.w) = max(-q, 0) sits on
#   its kink in T2, in T3 (through the tendon's surroundings, T_env = T_amb + k_sma3 (T3 - T_amb)) and in
#   the bending rate (q = dT2/dt - s E deps/dt/C with the toe's tautness s = 1/2 at rest); the Jacobian
#   takes the side of a retreat, q < 0: T2 above ambient (forward), T3 below it and omega < 0, the tendon
#   stretching (backward).
# * At rest V_sma2 = 0 is the lower end of the driver's clip; the switched driver's power is
#   clip(V) V_supply/R, so the derivative is V_supply/(R m c) above it and 0 below: the Jacobian takes
#   the side inside the range, forward.
# * Where SMA-2 transforms, theta is at its running extreme: w = 0, the lower end of the stop
#   clip(w/(STOP_WIDTH reversal_width), 0, 1) in der(tendon_phase.xi) and der(tendon_phase.w). w >= 0, so
#   the Jacobian takes the one side there is: the forward difference.
# Every other entry at every point is smooth: the points sit away from the ends of the transformations
# (the clip() kinks), from Min(N2 x_f/x_s, 1.5) and from the |beta| < 1e-4 series switch of x (beta is
# 0.16-0.74 rad at (b)-(e), 3.7e-4 rad at rest, where the slack tendon sits in its smooth toe).
KINKS = {"rest": {("der(tendon_heat.T)", "V_sma2"): "forward", ("der(tendon_phase.w)", "tendon_heat.T"): "forward",
                  ("der(tendon_phase.w)", "stiffness_heat.T"): "backward",
                  ("der(tendon_phase.w)", "bend.omega"): "backward"}}
AT_EXTREME = {(r, "tendon_phase.w"): "forward" for r in ("der(tendon_phase.xi)", "der(tendon_phase.w)")}
# A corner, not checked: at rest der(tendon_phase.w) by V_sma2 sits on the driver's clip (V = 0) and on the
# stop's retreat (q = 0) at once. Both sides are flat (below V = 0 the clip holds the power; above it theta
# advances, no retreat), while the Jacobian takes the inside of the clip and the retreat side (-V_supply/(R m c)),
# a combination that no one-sided difference reaches.
CORNERS = {"rest": {("der(tendon_phase.w)", "V_sma2")}}
KINKS.update({name: AT_EXTREME for name in OPERATING_POINTS if name != "rest"})
FD_STEP = 1e-6
FD_SCALE = {"tendon_phase.w": 1e-3}   # w lives on the scale of reversal_width (1 mK), not of 1 K
JAC_RTOL, JAC_FLOOR = 1e-5, 1e-6        # |J - J_fd| <= JAC_RTOL |J_fd| + JAC_FLOOR max_row |J_fd|


# The instruments' quantisers (PWM counts, ADC) are staircases with a zero Jacobian almost everywhere
# and the sensor noise only moves outputs: the derivatives of the plant's physics are checked with
# ideal instruments.
IDEAL = {"driver.pwm_levels": 0.0, "flex.adc_bits": 0.0, "flex.noise_std": 0.0, "r3_meter.noise_std": 0.0}


def operating_point(plant, segments):
    """Run CS to the point (ideal instruments); return (time, {state, memory, input: value})."""
    inst = Instance(plant, "cs").initialize(IDEAL)
    t, _ = run_cs(inst, segments)
    names = STATES + MEMORIES + INPUTS
    values = dict(zip(names, inst.get(*names)))
    values["derivatives"] = np.array(inst.get(*DERIVATIVES, *OUTPUTS))
    inst.free()
    return t, values


def jacobian(inst, unknowns, knowns):
    vu, vk = [inst.vr[n] for n in unknowns], [inst.vr[n] for n in knowns]
    return np.column_stack([list(inst.fmu.getDirectionalDerivative(vu, vk, list(e))) for e in np.eye(len(vk))])


def finite_differences(inst, x, u, h=FD_STEP):
    """Central, forward and backward differences of [derivatives, outputs] w.r.t. [states, inputs]
    (ME, continuous-time mode); the one-sided ones are second order, (-3 f0 + 4 f(+e) - f(+2e))/2e,
    so that a curved side of a kink is not mistaken for a wrong slope. An input at the lower end of
    its declared range (i_sma3 = 0) is never set below it: the 'central' difference there is the
    forward one."""
    lower = {v.name: v.min for v in inst.md.modelVariables if v.name in INPUTS}

    def f(z):
        xv = z[:len(x)]
        inst.fmu.setContinuousStates((ctypes.c_double * len(xv))(*xv), len(xv))
        inst.set(dict(zip(INPUTS, z[len(x):])))
        return np.array(inst.get(*DERIVATIVES, *OUTPUTS))

    z0 = np.concatenate([x, u])
    f0 = f(z0)
    central, forward, backward = [], [], []
    for j, name in enumerate(STATES + INPUTS):
        e = np.zeros(len(z0))
        e[j] = h * max(FD_SCALE.get(name, 1.0), abs(z0[j]))
        fp = f(z0 + e)
        forward.append((-3 * f0 + 4 * fp - f(z0 + 2 * e)) / (2 * e[j]))
        lo = lower.get(name)
        if lo is not None and z0[j] - 2 * e[j] < float(lo):
            central.append(forward[-1])
            backward.append(forward[-1])
        else:
            fm = f(z0 - e)
            central.append((fp - fm) / (2 * e[j]))
            backward.append((3 * f0 - 4 * fm + f(z0 - 2 * e)) / (2 * e[j]))
    f(z0)
    return tuple(np.column_stack(a) for a in (central, forward, backward))


def check_branch(name, inst):
    """The operating point is where its name says (hysteresis branch, inside the transformation)."""
    g = dict(zip(["theta", "branch2", "T3", "heating3", "branch3", "xi_r", "M_s_minor", "dxi2", "dT3"],
                 inst.get("tendon_phase.theta", "tendon_phase.branch", "T3", "stiffness_heat.heating",
                          "stiffness_phase.branch", "stiffness_phase.xi_r", "stiffness_phase.M_s_minor",
                          "der(tendon_phase.xi)", "der(stiffness_heat.T)")))
    if name == "rest":
        # T2 at ambient; theta below it by the toe's tension sigma_toe/2 at beta = 0 (50 kPa / C = 4.9 mK)
        assert inst.get("T2") == T_AMB and g["T3"] == T_AMB
        assert g["theta"] == pytest.approx(T_AMB - inst.get("sigma2") / 10.3e6, abs=1e-12)
        assert 0 < T_AMB - g["theta"] < 0.01
    elif name == "sma2_heating":
        a_s, a_f = inst.get("tendon_phase.A_s", "tendon_phase.A_f")
        assert g["branch2"] == 1 and a_s < g["theta"] < a_f and g["dxi2"] < 0
    elif name == "sma2_cooling":
        m_s, m_f = inst.get("tendon_phase.M_s", "tendon_phase.M_f")
        assert g["branch2"] == 0 and m_f < g["theta"] < m_s and g["dxi2"] > 0
    elif name == "sma3_heating":
        assert g["heating3"] == 1 and g["branch3"] == 1 and 26.7 < g["T3"] < 45 and g["dT3"] > 0
    elif name == "sma3_minor_cooling":
        assert g["heating3"] == 0 and g["branch3"] == 0 and g["xi_r"] > 0.1
        assert 25.5 < g["T3"] < g["M_s_minor"] < 45 and g["dT3"] < 0


@pytest.mark.parametrize("name", list(OPERATING_POINTS))
def test_directional_derivatives_match_finite_differences(plant, name):
    """fmi2GetDirectionalDerivative (knowns: states + inputs; unknowns: derivatives + outputs)
    against central differences on the ME interface, at a point reached by CS and handed over as
    start values (states, hysteresis memories, inputs). Bound: |J - J_fd| <= 1e-5 |J_fd| +
    1e-6 max_row |J_fd|. Measured: relative error <= 4.6e-8 on every entry above 1e-3 of its row
    maximum; the floor needed at most 1.6e-7 of the row maximum (entries that are exactly 0 in rows
    with a large offset, V_sensor ~ 2.6 V and the temperatures, where the FD rounding dominates)."""
    t, op = operating_point(plant, OPERATING_POINTS[name])
    inst = Instance(plant, "me").initialize(start=IDEAL | {k: op[k] for k in STATES + MEMORIES + INPUTS}, start_time=t)
    inst.fmu.enterContinuousTimeMode()
    # the hand-over is exact: same derivatives and outputs as the CS instance at that point
    assert np.array_equal(np.array(inst.get(*DERIVATIVES, *OUTPUTS)), op["derivatives"])
    check_branch(name, inst)
    rows, cols = DERIVATIVES + OUTPUTS, STATES + INPUTS
    J = jacobian(inst, rows, cols)
    x, u = np.array([op[s] for s in STATES]), np.array([op[s] for s in INPUTS])
    central, forward, backward = finite_differences(inst, x, u)
    inst.free()

    floor = JAC_FLOOR * np.max(np.abs(central), axis=1, keepdims=True)
    smooth = np.ones(J.shape, dtype=bool)
    for (r, c), side in KINKS.get(name, {}).items():
        i, j = rows.index(r), cols.index(c)
        smooth[i, j] = False
        scale = max(abs(forward[i, j]), abs(backward[i, j]))
        one_sided = (forward if side == "forward" else backward)[i, j]
        # a kink: the sides differ, or (at the end of a clip) the central difference straddles it
        assert abs(forward[i, j] - backward[i, j]) > 0.1 * scale or \
            abs(central[i, j] - one_sided) > 0.1 * abs(central[i, j]) > 0, f"{r}/{c} is not a kink"
        assert abs(J[i, j] - one_sided) <= JAC_RTOL * abs(one_sided) + floor[i, 0], (r, c, J[i, j], one_sided)
    for r, c in CORNERS.get(name, ()):
        smooth[rows.index(r), cols.index(c)] = False
    bad = smooth & (np.abs(J - central) > JAC_RTOL * np.abs(central) + floor)
    assert not bad.any(), [(rows[i], cols[j], J[i, j], central[i, j]) for i, j in zip(*np.nonzero(bad))]
    # the Jacobian is not trivially zero where the point is active
    assert np.count_nonzero(J) >= 10


# --- 5. long random runs stay physical ----------------------------------------------------------------------
# Seed 4 of random_schedule showed an SMA-3 branch defect (fixed: the flag stuck on cooling while the
# wire heated, xi3 ran backwards to -14.3 and T3 fell below ambient); it now passes.
LONG_STOP, LONG_SEED = 2000.0, 4


def random_schedule(seed, stop):
    """Piecewise-constant inputs: V_sma2 in [0, 6] V, i_sma3 in [0, 1.5] A, held 1-20 s."""
    rng, t, schedule = np.random.default_rng(seed), 0.0, []
    while t < stop:
        schedule.append((t, rng.uniform(0.0, 6.0), rng.uniform(0.0, 1.5)))
        t += rng.uniform(1.0, 20.0)
    return schedule


@pytest.fixture(scope="module")
def long_run(plant):
    """2000 s of random inputs at 0.05 s steps, default tolerances; every output and the SMA-3 flags."""
    names = OUTPUTS + ["stiffness_heat.heating", "stiffness_phase.branch", "der(stiffness_heat.T)"]
    inst = Instance(plant, "cs").initialize()
    fmu, vr, vin = inst.fmu, [inst.vr[n] for n in names], [inst.vr["V_sma2"], inst.vr["i_sma3"]]
    schedule, j = random_schedule(LONG_SEED, LONG_STOP), 0
    n = int(round(LONG_STOP / STEP))
    rec = np.empty((n, len(names)))
    for k in range(n):
        t = k * STEP
        while j < len(schedule) and schedule[j][0] <= t + 1e-9:
            fmu.setReal(vin, list(schedule[j][1:]))
            j += 1
        fmu.doStep(t, STEP)
        rec[k] = fmu.getReal(vr)
    inst.free()
    return {"time": STEP * np.arange(1, n + 1), **{name: rec[:, i] for i, name in enumerate(names)}}


def first_violation(run, name, ok):
    bad = np.nonzero(~ok)[0]
    if not len(bad):
        return ""
    k = bad[0]
    return (f"{name} = {run[name][k]:.6g} at t = {run['time'][k]:.2f} s ({len(bad)} points, range "
            f"{run[name][bad].min():.6g} .. {run[name][bad].max():.6g}); there T3 = {run['T3'][k]:.3f} degC, "
            f"heating = {run['stiffness_heat.heating'][k]:g}, dT3/dt = {run['der(stiffness_heat.T)'][k]:.3f} K/s, "
            f"xi3 = {run['xi3'][k]:.4f}, R3 = {run['R3'][k]:.4f} Ohm")


def test_long_run_is_finite_and_in_range(long_run):
    for name in OUTPUTS:
        assert np.all(np.isfinite(long_run[name])), name
    assert first_violation(long_run, "T2", long_run["T2"] >= T_AMB - 0.01) == ""
    assert first_violation(long_run, "x", (long_run["x"] >= -0.5) & (long_run["x"] <= 73.0)) == ""
    # the inputs explored the plant: the tendon transformed (within 5 %: random holds at 6 V last seconds),
    # SMA-3 went through its major loop
    assert long_run["xi2"].min() < 0.05 and long_run["x"].max() > 60 and long_run["xi3"].max() > 0.99
    assert long_run["T2"].max() > 100 and long_run["T3"].max() > 50


def test_long_run_sma3_stays_above_ambient(long_run):
    """Joule heating and convection cannot cool the SMA-3 wires below the ambient 25 degC."""
    assert first_violation(long_run, "T3", long_run["T3"] >= T_AMB - 0.01) == ""


def test_long_run_xi2_in_unit_interval(long_run):
    """xi2 is a state of the rate form, so it is only as bounded as the integration is accurate.
    Measured on another random schedule: the reference at rtol 1e-12 stays within 1.5e-12 of
    [0, 1], the FMU at the default rtol 1e-6 leaves it by up to 3.3e-6 (at rtol 1e-10 by 1.9e-8),
    at the ends of transformations, where d xi/dt jumps with the stress switch s; with this seed
    by 1.8e-8. Bound: 1e-5 = 10 rtol (1e-9 would test the integrator's tolerance, not the model)."""
    xi2 = long_run["xi2"]
    assert np.all(xi2 >= -1e-5) and np.all(xi2 <= 1 + 1e-5), (xi2.min(), xi2.max() - 1)


def test_long_run_xi3_in_unit_interval(long_run):
    """xi3 is algebraic (the cosine branch through the last reversal): it must lie in [0, 1]."""
    xi3 = long_run["xi3"]
    assert first_violation(long_run, "xi3", (xi3 >= -1e-9) & (xi3 <= 1 + 1e-9)) == ""


def test_long_run_stiffness_within_its_physical_range(long_run):
    """S_b = E1 I1 + 4 E3 I3 with E3 between E_M and E_A: [662.7e-6, 895.7e-6] N m^2."""
    s_b = long_run["S_b"]
    assert first_violation(long_run, "S_b", (s_b >= S_B_MIN - 1e-9) & (s_b <= S_B_MAX + 1e-9)) == ""


def test_sma3_branch_follows_the_sign_of_dT_dt(plant):
    """StiffnessHeat's contract: the branch flag never disagrees with the sign of dT/dt (beyond
    1e-3 K/s). Lowering the current from 0.7 A to 0.4 A at T3 = 31.1 degC enters the region where
    the heating branch would cool and the cooling branch would heat: T3 slides (dT3/dt = 0) on the
    heating branch. Cutting the current to 0 then reverses to cooling."""
    names = ["stiffness_heat.heating", "der(stiffness_heat.T)", "T3", "xi3"]
    inst = Instance(plant, "cs").initialize()
    _, rec = run_cs(inst, [(5.0, {"i_sma3": 0.7}), (25.0, {"i_sma3": 0.4}), (20.0, {"i_sma3": 0.0})], record=names)
    inst.free()
    heating, rate, T3, xi3 = rec.T
    against = ((heating == 0) & (rate > 1e-3)) | ((heating == 1) & (rate < -1e-3))
    k = np.nonzero(against)[0]
    assert not len(k), (f"{len(k)} points on the wrong branch, first at t = {(k[0] + 1) * STEP:.2f} s: "
                        f"heating = {heating[k[0]]:g}, dT3/dt = {rate[k[0]]:.3f} K/s")
    sliding = slice(int(6.0 / STEP), int(30.0 / STEP))
    assert np.all(heating[sliding] == 1) and np.all(rate[sliding] == 0.0)
    assert np.ptp(T3[sliding]) == 0.0 and np.ptp(xi3[sliding]) == 0.0
    assert heating[-1] == 0 and T3[-1] < T3[int(30.0 / STEP)] - 2.0 and 0.0 <= xi3.min() <= xi3.max() <= 1.0


# --- 6. out-of-range inputs ----------------------------------------------------------------------------------
def test_out_of_range_inputs_are_an_fmi_error(plant):
    held = {"V_sma2": 4.3, "i_sma3": 0.5}
    observed = STATES + ["x", "xi3", "T2"]
    inst = Instance(plant, "cs").initialize()
    t, _ = run_cs(inst, [(2.0, held)])
    assert rejected(inst, inst.set, {"i_sma3": -0.1}) == \
        "fmi2SetReal: value -0.1 for i_sma3 is outside its range [0, 3]"
    assert rejected(inst, inst.set, {"V_sma2": math.nan}) == "fmi2SetReal: value nan for V_sma2 is not finite"
    # a rejected call changes nothing, also the valid values in it
    assert "i_sma3" in rejected(inst, inst.set, {"V_sma2": 5.0, "i_sma3": 3.5})
    assert inst.get("V_sma2", "i_sma3") == [4.3, 0.5]
    _, after = run_cs(inst, [(3.0, {})], t=t, record=observed)
    assert np.all(np.isfinite(after))
    clean = Instance(plant, "cs", name="clean").initialize()
    _, expected = run_cs(clean, [(2.0, held), (3.0, {})], record=observed)
    assert np.array_equal(after, expected[-len(after):])
    inst.free()
    clean.free()


@pytest.mark.parametrize("command, equivalent", [(50.0, 6.0), (-5.0, 0.0)])
def test_voltage_command_beyond_the_driver_range_is_saturated(plant, command, equivalent):
    observed = STATES + ["x", "T2", "xi2", "driver.V"]
    runs = []
    for v in (command, equivalent):
        inst = Instance(plant, "cs").initialize()
        _, rec = run_cs(inst, [(20.0, {"V_sma2": v})], record=observed)
        assert inst.errors() == []
        inst.free()
        runs.append(rec)
    assert np.all(runs[0][:, -1] == equivalent)
    assert np.array_equal(runs[0], runs[1])


# --- 7. the rig's instruments: seeded sensor noise, drift, ADC, PWM resolution, R3 measurement ----------------
def sensor_run(plant, params, seconds=10.0, V=4.3, record=("V_sensor", "x")):
    """Ideal instruments but for `params`; V_sma2 held at V."""
    inst = Instance(plant, "cs").initialize(IDEAL | params)
    _, rec = run_cs(inst, [(seconds, {"V_sma2": V})], record=list(record))
    inst.free()
    return rec.T


def test_instrument_defaults_are_the_rig(plant):
    """The defaults are the rig's instruments, not ideal ones (docs/model.md gives the reasons)."""
    inst = Instance(plant, "cs").initialize()
    values = dict(zip(["adc", "noise", "pwm", "r3"], inst.get("flex.adc_bits", "flex.noise_std", "driver.pwm_levels",
                                                               "r3_meter.noise_std")))
    _, rec = run_cs(inst, [(2.0, {"V_sma2": 4.3})], record=["driver.V", "V_sensor"])
    inst.free()
    assert values == {"adc": 12.0, "noise": 0.5e-3, "pwm": 255.0, "r3": 4e-3}
    assert np.all(rec[:, 0] == 6.0 * 183 / 255)                             # 4.3 V is 182.75 counts: 183
    lsb = 5.0 / 4096
    assert np.max(np.abs(rec[:, 1] - lsb * np.round(rec[:, 1] / lsb))) < 1e-12


def test_sensor_noise_is_reproducible_per_seed(plant):
    noisy = {"flex.noise_std": 0.01}
    a, xa = sensor_run(plant, noisy | {"flex.seed": 3})
    b, _ = sensor_run(plant, noisy | {"flex.seed": 3})
    c, _ = sensor_run(plant, noisy | {"flex.seed": 4})
    clean, x0 = sensor_run(plant, {})
    assert np.array_equal(a, b)
    assert np.mean(a != c) > 0.99
    assert np.array_equal(xa, x0)                    # the noise is in the sensor only
    n = a - clean                                    # 200 samples of the 1 kHz noise
    assert 0.008 < np.std(n) < 0.012 and abs(np.mean(n)) < 0.003


def test_sensor_drift_is_slow_continuous_and_seeded(plant):
    """A drift of 10 mV over 5 s: continuous (piecewise linear between samples 5 s apart), reproducible,
    independent of the white noise of the same seed, and slow (adjacent 50 ms samples differ by far less
    than the drift's spread)."""
    drift = {"flex.drift_std": 0.01, "flex.drift_time": 5.0, "flex.seed": 3}
    a, _ = sensor_run(plant, drift, seconds=200.0)
    b, _ = sensor_run(plant, drift, seconds=200.0)
    clean, _ = sensor_run(plant, {}, seconds=200.0)
    white, _ = sensor_run(plant, {"flex.noise_std": 0.01, "flex.seed": 3}, seconds=200.0)
    d, n = a - clean, white - clean
    assert np.array_equal(a, b)
    assert 0.005 < np.std(d) < 0.015
    assert np.max(np.abs(np.diff(d))) < 0.1 * np.std(d)           # slow: at most 10 % of its spread per sample
    assert np.std(np.diff(n)) > np.std(n)                        # (white noise: adjacent samples independent)
    assert abs(np.corrcoef(d, n)[0, 1]) < 0.1


def test_adc_quantises_to_multiples_of_its_lsb(plant):
    lsb = 5.0 / 1024
    v, _ = sensor_run(plant, {"flex.adc_bits": 10, "flex.noise_std": 0.01, "flex.seed": 3}, seconds=40.0)
    assert np.max(np.abs(v - lsb * np.round(v / lsb))) < 1e-12
    assert len(np.unique(np.round(v / lsb))) > 10    # the signal spans many levels (bending + noise)
    raw, _ = sensor_run(plant, {"flex.noise_std": 0.01, "flex.seed": 3}, seconds=40.0)
    assert np.max(np.abs(raw - lsb * np.round(raw / lsb))) > 1e-3    # without the ADC: not quantised
    assert np.max(np.abs(v - raw)) <= lsb / 2 + 1e-12                # rounding to the nearest level


@pytest.mark.parametrize("mode, command, volts", [
    (0.0, 4.3, 6.0 * 183 / 255),      # a voltage command: the nearest of 255 PWM steps
    (0.0, 5.99, 6.0),
    (1.0, 100.4, 6.0 * 100 / 255),    # a PWM count: whole counts
    (1.0, 300.0, 6.0),                # saturated
])
def test_driver_rounds_to_its_pwm_resolution(plant, mode, command, volts):
    inst = Instance(plant, "cs").initialize({"driver.mode": mode})
    inst.set({"V_sma2" if mode == 0 else "PWM_sma2": command})
    inst.fmu.doStep(0.0, 0.05)
    assert inst.get("driver.V") == pytest.approx(volts, abs=1e-12)
    inst.free()
    ideal = Instance(plant, "cs").initialize({"driver.mode": mode, "driver.pwm_levels": 0.0})
    ideal.set({"V_sma2" if mode == 0 else "PWM_sma2": command})
    ideal.fmu.doStep(0.0, 0.05)
    assert ideal.get("driver.V") == pytest.approx(min(6.0, command if mode == 0 else 6.0 * command / 255), abs=1e-12)
    ideal.free()


def test_r3_measurement_noise(plant):
    """R3_meas = R3 + seeded white noise of 4 mOhm (the default): reproducible, unbiased, the stiffness unmoved."""
    m, r, s = sensor_run(plant, {"r3_meter.noise_std": 4e-3}, seconds=20.0, record=("R3_meas", "R3", "S_b"))
    m2, _, _ = sensor_run(plant, {"r3_meter.noise_std": 4e-3}, seconds=20.0, record=("R3_meas", "R3", "S_b"))
    m3, r3, s3 = sensor_run(plant, {"r3_meter.noise_std": 4e-3, "r3_meter.seed": 9}, seconds=20.0,
                            record=("R3_meas", "R3", "S_b"))
    assert np.array_equal(m, m2) and np.mean(m != m3) > 0.99
    assert np.array_equal(r, r3) and np.array_equal(s, s3)
    assert 3.2e-3 < np.std(m - r) < 4.8e-3 and abs(np.mean(m - r)) < 1e-3
