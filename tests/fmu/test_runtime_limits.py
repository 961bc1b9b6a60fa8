"""The FMU runtime fails fast and says why, keeps declared bounds exactly, and does not
chatter (issue 8 item 6, issue 10 item 5): the work of one fmi2DoStep is bounded with a
message that names the limit; bounded states stay in [min, max]; the loosest declared
tolerances still give a physical plant; events on a surface that integration error
wiggles across fire once, not at every wiggle."""

import ctypes
import math
import re

import numpy as np
import sympy as sp
import pytest
from fmpy.fmi1 import FMICallException
from support.fmi import Instance, rejected

from smarobot.fmu.build import build_fmu
from smarobot.models import RISING, Block, Diagram, Memory, Param, State, When
from smarobot.models.soft_robot import SoftRobot

STEP = 0.05
T_AMB = 25.0
LOOSEST = {"solver.rtol": 1e-2, "solver.atol": 1e-6}


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    return build_fmu(SoftRobot(), tmp_path_factory.mktemp("limits") / "SoftRobot.fmu")


def random_schedule(seed, stop):
    """Piecewise-constant inputs: V_sma2 in [0, 6] V, i_sma3 in [0, 1.5] A, held 1-20 s."""
    rng, t, rows = np.random.default_rng(seed), 0.0, []
    while t < stop:
        rows.append((t, rng.uniform(0.0, 6.0), rng.uniform(0.0, 1.5)))
        t += rng.uniform(1.0, 20.0)
    return rows


def random_run(plant, start, seed, stop, names, logging=False):
    inst = Instance(plant, "cs", logging=logging).initialize(start=start)
    fmu, vr, vin = inst.fmu, [inst.vr[n] for n in names], [inst.vr["V_sma2"], inst.vr["i_sma3"]]
    rows, j, n = random_schedule(seed, stop), 0, int(round(stop / STEP))
    rec = np.empty((n, len(names)))
    for k in range(n):
        t = k * STEP
        while j < len(rows) and rows[j][0] <= t + 1e-9:
            fmu.setReal(vin, list(rows[j][1:]))
            j += 1
        fmu.doStep(t, STEP)
        rec[k] = fmu.getReal(vr)
    fmu.terminate()
    return inst, {name: rec[:, i] for i, name in enumerate(names)}


# --- bounded work ---------------------------------------------------------------------------------
def test_an_absurd_communication_step_fails_after_a_thousand_internal_steps(fmu_path):
    """Van der Pol's limit cycle bounds the internal step (about 0.1 s): 1e308 s cannot be done.
    (The plant at rest can: its steps grow without bound, and the step succeeds.)"""
    inst = Instance(fmu_path("VanDerPol"), "cs").initialize()
    msg = rejected(inst, inst.fmu.doStep, 0.0, 1e308)
    m = re.fullmatch(r"fmi2DoStep: integration failed at t=\S+: after (\d+) internal steps over \S+ s, the "
                     r"communication step of 1e\+308 s would need more than 1e300; at most 1000000 are allowed in one "
                     r"fmi2DoStep \(shorten the communication step\)", msg)
    assert m, msg
    assert int(m.group(1)) <= 4096          # extrapolated early, not after the whole budget
    assert inst.fmu.getRealStatus(2) == 0.0  # rolled back to the communication point (fmi2LastSuccessfulTime)


def test_a_step_limit_that_cannot_work_is_refused_before_any_work(plant):
    inst = Instance(plant, "cs").initialize({"solver.max_step": 1e-13})
    msg = rejected(inst, inst.fmu.doStep, 0.0, STEP)
    assert msg == ("fmi2DoStep: the communication step of 0.05 s needs at least 5e+11 internal steps of "
                   "solver.max_step = 1e-13 s; at most 1000000 are allowed in one fmi2DoStep (raise "
                   "solver.max_step or shorten the communication step)")
    inst = Instance(plant, "cs").initialize({"solver.max_step": 1e-9}, start_time=1e6)
    msg = rejected(inst, inst.fmu.doStep, 1e6, 1e-4)
    assert msg.startswith("fmi2DoStep: solver.max_step = 1e-09 s is below the time resolution at t=")


def test_a_step_below_the_time_resolution_is_refused(plant):
    inst = Instance(plant, "cs").initialize(start_time=1e17)
    assert rejected(inst, inst.fmu.doStep, 1e17, 1e-3) == (
        "fmi2DoStep: communicationStepSize 0.001 does not advance the time 1e+17 (below its resolution, or past the "
        "largest double)")


def test_a_tolerance_beyond_the_declared_range_is_clamped_with_a_warning(plant):
    inst = Instance(plant, "cs", logging=True)
    status = inst.fmu.setupExperiment(tolerance=0.5, startTime=0.0)
    assert status == 1                                                   # fmi2Warning
    assert (1, "logStatusWarning", "fmi2SetupExperiment: tolerance 0.5 is outside the range [1e-14, 0.01] of "
                                   "solver.rtol; using 0.01") in inst.messages


# --- bounds and physics at the loosest tolerances ---------------------------------------------------
def test_loosest_tolerances_stay_physical_and_in_bounds(plant):
    """Seed 4 at rtol 1e-2: before the hysteresis of events it chattered on the taut/slack
    surface at rest (500 000 events in one 0.05 s step at t = 577 s); at rtol 0.1, atol 1 the
    plant left physics (T2 down to -21 degC, x to -72 mm). At the declared limits now: measured
    T2 >= 25.90 degC, 0.0002 <= x <= 68.97 mm (the tendon's toe holds x at 0.019 mm at rest)."""
    names = ["T2", "T3", "x", "xi2", "xi3", "tendon_phase.xi"]
    inst, run = random_run(plant, LOOSEST, seed=4, stop=700.0, names=names, logging=True)
    assert inst.errors() == []
    assert run["T2"].min() >= T_AMB - 0.01 and run["T3"].min() >= T_AMB - 0.01
    assert run["x"].min() >= -0.5 and run["x"].max() <= 73.0
    for name in ("xi2", "tendon_phase.xi", "xi3"):                   # declared [0, 1]: exactly
        assert run[name].min() >= 0.0 and run[name].max() <= 1.0, name
    assert run["xi2"].min() < 0.05 and run["x"].max() > 60            # the run went through the transformation
    events = [text for _, _, text in inst.messages if text.startswith("event ")]
    # measured 286 (239 at rtol 1e-3, 238 at 1e-6 and at 1e-9: the extra ones at 1e-2 are SMA-2 reversals on
    # integration noise); with a taut/slack event 364, 3453 at atol 1e-4 (the SMA-2 reversal state w is then
    # not resolved to its 1 mK width); without the event bands 500 000 in one 0.05 s step
    assert len(events) < 400, len(events)


def test_bounded_state_is_exactly_in_range_at_default_tolerances(plant):
    """Without projection xi2 left [0, 1] by up to 1.8e-7 on this schedule (issue 8). (The calibrated wire
    reaches pure martensite on it, not pure austenite: at most 6 V held for seconds.)"""
    _, run = random_run(plant, {}, seed=4, stop=600.0, names=["tendon_phase.xi"])
    assert run["tendon_phase.xi"].min() >= 0.0 and run["tendon_phase.xi"].max() == 1.0


def test_model_exchange_reports_a_bounded_state_inside_its_range(plant):
    inst = Instance(plant, "me").initialize()
    fmu = inst.fmu
    fmu.enterContinuousTimeMode()
    states = [d.variable.derivative.name for d in inst.md.derivatives]
    nx, i = len(states), states.index("tendon_phase.xi")
    x = (ctypes.c_double * nx)()
    fmu.fmi2GetContinuousStates(fmu.component, x, nx)
    x[i] = 1.0 + 1e-7                                  # the importer's integrator overshot
    fmu.fmi2SetContinuousStates(fmu.component, x, nx)
    assert inst.get("tendon_phase.xi") == 1.0
    y = (ctypes.c_double * nx)()
    fmu.fmi2GetContinuousStates(fmu.component, y, nx)
    assert y[i] == 1.0 + 1e-7                          # its own state is not changed behind its back


# --- no chatter -----------------------------------------------------------------------------------------
class Oscillator(Block):
    """A lightly damped oscillator; an event counts the zero crossings of its position."""

    params = {"zeta": Param(0.05, "1", "damping ratio", min=0.0), "w": Param(2 * math.pi, "rad/s", "natural "
                                                                              "frequency", min=1e-3)}
    states = {"q": State(1.0, "1", "position"), "v": State(0.0, "1/s", "velocity")}
    memories = {"n": Memory(0.0, "1", "zero crossings so far")}
    outputs = {"n": "1"}

    def deriv(self, t, x, u, p):
        return {"q": x.v, "v": -2 * p.zeta * p.w * x.v - p.w**2 * x.q}

    def output(self, t, x, u, p):
        return {"n": x.n}

    def events(self, t, x, u, p):
        return [When(x.q, 0, {"n": x.n + 1}, name="crossing")]


class OscillatorDiagram(Diagram):
    """Zero crossings of a decaying oscillation."""

    osc = Oscillator()
    outputs = {"n": "osc.n"}


def test_crossings_are_exact_and_never_chatter(tmp_path):
    """Zero crossings of a decaying oscillation are located at their exact times while the
    amplitude is resolved, and at no amplitude (it falls to 1e-27 of the tolerance's scale
    here, where the integrator keeps an atol-sized oscillation alive) do they come faster than
    the physical two per period: an event never re-fires on integration error."""
    path = build_fmu(OscillatorDiagram(), tmp_path / "Osc.fmu")
    inst = Instance(path, "cs", logging=True).initialize({"solver.rtol": 1e-8, "solver.atol": 1e-10})
    for k in range(400):
        inst.fmu.doStep(k * 0.5, 0.5)
    times = np.array([float(text.split("t=")[1]) for _, _, text in inst.messages if text.startswith("event ")])
    a, wd = 0.05 * 2 * math.pi, 2 * math.pi * math.sqrt(1 - 0.05**2)
    exact = [(math.pi * k - math.atan(wd / a)) / wd for k in range(1, 11)]
    np.testing.assert_allclose(times[:10], exact, atol=1e-7)
    assert np.diff(times).min() > 0.9 * math.pi / wd            # half a period: measured 0.4956 s of 0.5013
    assert len(times) <= 2 * 200 / (2 * math.pi / wd) + 1



def test_the_same_events_at_every_tolerance_and_the_error_falls_with_it(plant):
    """500 s of random inputs (seed 1) at rtol 1e-4, 1e-6 and 1e-9 (atol 1e-3 rtol) against 1e-11:
    the same events in the same order (measured 169; none chatters at a loose tolerance, none is
    resolved only by a tight one: with the taut/slack event of the tendon the benchmark fired 142,
    196 and 282), at times within 1e-4 s and 1e-6 s of the reference at rtol 1e-4 and 1e-6
    (engagements aside, below; measured 5.0e-7 s at 1e-6, 3.9e-8 s at 1e-9), and the error of x falls with the tolerance (measured
    8.6e-4, 6.5e-5 and 4.7e-6 mm: no longer a decade per decade, the slow crossings of engagements
    set the error)."""
    runs = {}
    for rtol in (1e-11, 1e-4, 1e-6, 1e-9):
        inst, run = random_run(plant, {"solver.rtol": rtol, "solver.atol": 1e-3 * rtol}, seed=1, stop=500.0,
                               names=["x"], logging=True)
        events = [text.split() for _, _, text in inst.messages if text.startswith("event ")]
        runs[rtol] = (run["x"], [e[1] for e in events], np.array([float(e[3][2:]) for e in events]))
    x_ref, names_ref, times_ref = runs[1e-11]
    assert len(names_ref) > 100
    assert {"tendon_phase.engage", "tendon_phase.return_point", "tendon_phase.martensite_finish"} <= set(names_ref)
    # an engagement is often met where theta creeps towards an equilibrium near theta_o: its indicator
    # crosses slowly, so a small error in theta is a larger one in time (measured up to 1.8e-3, 5.3e-5, 5.8e-6 s)
    engage = np.array([n == "tendon_phase.engage" for n in names_ref])
    for rtol, dt, dt_engage in ((1e-4, 1e-4, 1e-2), (1e-6, 1e-6, 2e-4), (1e-9, 1e-7, 2e-5)):
        assert runs[rtol][1] == names_ref, rtol
        error = np.abs(runs[rtol][2] - times_ref)
        assert np.max(error[~engage]) < dt and np.max(error[engage]) < dt_engage, rtol
    err = {rtol: np.max(np.abs(runs[rtol][0] - x_ref)) for rtol in (1e-4, 1e-6, 1e-9)}
    assert err[1e-4] < 2e-3 and err[1e-4] / err[1e-6] > 5 and err[1e-6] / err[1e-9] > 5, err


@pytest.mark.parametrize("rtol", [1e-3, 1e-6])
def test_a_completed_transformation_ends_exactly_at_its_pure_phase(plant, rtol):
    """6 V for 30 s (through A_f), then 0 V for 60 s (through M_f): xi2 is exactly 0, then exactly 1,
    and the rest is the same to the last digit at any tolerance (x = 0.0186 mm, the tendon's toe).
    Integrated, xi2 missed each pure phase by the integration error, and a miss short of it stayed."""
    inst = Instance(plant, "cs", logging=True).initialize({"solver.rtol": rtol, "solver.atol": 1e-3 * rtol})
    t, xi = 0.0, []
    for V, seconds in ((6.0, 30.0), (0.0, 60.0)):
        for _ in range(int(round(seconds / STEP))):
            inst.set({"V_sma2": V})
            inst.fmu.doStep(t, STEP)
            t += STEP
        xi.append(inst.get("xi2"))
    assert xi == [0.0, 1.0]
    assert inst.get("x") == pytest.approx(0.018608073801384, rel=1e-12)
    assert [text.split()[1] for _, _, text in inst.messages if text.startswith("event ")] == [
        "tendon_phase.austenite_start", "tendon_phase.austenite_finish", "tendon_phase.reversal",
        "tendon_phase.engage", "tendon_phase.martensite_start", "tendon_phase.martensite_finish"]

# --- the state at an event ---------------------------------------------------------------------------
class Kink(Block):
    """dy/dt = 1 + c max(y - 1, 0): a kink of the right-hand side at y = 1, marked by an event.
    Exact: y = t up to t = 1, then y = 1 + (exp(c (t - 1)) - 1)/c."""

    params = {"c": Param(10.0, "1/s", "growth rate past the kink", min=0.0)}
    states = {"y": State(0.0, "1", "position")}
    memories = {"past": Memory(0.0, "1", "1 once y has passed 1")}
    outputs = {"y": "1"}

    def deriv(self, t, x, u, p):
        return {"y": 1 + p.c * sp.Max(x.y - 1, 0)}

    def output(self, t, x, u, p):
        return {"y": x.y}

    def events(self, t, x, u, p):
        return [When(x.y - 1, RISING, {"past": 1}, name="kink")]


class KinkDiagram(Diagram):
    """A state event at a kink of the right-hand side."""

    k = Kink()
    outputs = {"y": "k.y"}


@pytest.mark.parametrize("rtol, bound", [(1e-4, 1e-3), (1e-6, 2e-5), (1e-8, 2e-7)])
def test_the_state_at_an_event_is_as_accurate_as_the_tolerance(tmp_path, rtol, bound):
    """The state at an event comes from a fresh step to it, not from the dense output of the step
    across the kink (not error controlled there): y(3) is as accurate with a 3 s communication step
    (internal steps that straddle the kink) as with 0.5 s. Measured relative errors at rtol 1e-4,
    1e-6, 1e-8: 2.6e-4, 6.0e-6, 5.7e-8 (0.5 s: 2.5e-4, 5.2e-6, 5.7e-8); from the dense output they
    were 7.8e-3, 1.2e-4, 1.8e-6 (the event located 7.5e-4 s early at rtol 1e-4)."""
    path = build_fmu(KinkDiagram(), tmp_path / "Kink.fmu")
    c, exact = 10.0, 1 + (math.exp(10.0 * 2.0) - 1) / 10.0
    for h in (0.5, 3.0):
        inst = Instance(path, "cs", logging=True).initialize({"solver.rtol": rtol, "solver.atol": 1e-3 * rtol,
                                                               "k.c": c})
        for k in range(int(round(3.0 / h))):
            inst.fmu.doStep(k * h, h)
        events = [text for _, _, text in inst.messages if text.startswith("event ")]
        assert len(events) == 1 and abs(float(events[0].split("t=")[1]) - 1.0) < 2e-5, events
        assert abs(inst.get("y") - exact) / exact < bound, (h, inst.get("y"), exact)
        inst.free()
