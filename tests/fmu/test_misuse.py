"""Every misuse of an FMU returns fmi2Error with a log message that names the problem,
never crashes, and changes nothing; a numerical failure in fmi2DoStep puts the instance
into the Error state, from which fmi2Reset or fmi2SetFMUstate recover it.

Everything runs against the real compiled FMUs of the examples."""

import ctypes
import math
import re

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Model, FMU2Slave, fmi2CoSimulation, fmi2DoStepStatus, fmi2Error, fmi2EventInfo,
                       fmi2LastSuccessfulTime, fmi2Terminated)

from support.fmi import Instance, rejected

STEP = 0.1


# --- helpers ---------------------------------------------------------------------------------
def other_api(inst, kind):
    """fmpy's wrappers of the other interface type (ME functions for a CS instance and vice
    versa), bound to the same shared library: their methods are called with the component of
    `inst`, so the FMU itself has to reject them."""
    cls = FMU2Model if kind == "me" else FMU2Slave
    return cls(guid=inst.md.guid, unzipDirectory=inst.fmu.unzipDirectory,
               modelIdentifier=inst.fmu.modelIdentifier, instanceName="wrapper")


def run(inst, t0, n, *names):
    """n contiguous steps of STEP from t0; the outputs after each step."""
    out, t = [], t0
    for _ in range(n):
        inst.fmu.doStep(t, STEP)
        t += STEP
        out.append(inst.get(*names))
    return out


def reference(path, n, *names, start=None, steps_before=0):
    """The same run on a fresh, never misused instance."""
    ref = Instance(path, name="reference").initialize(start=start)
    t = 0.0
    for _ in range(steps_before):
        ref.fmu.doStep(t, STEP)
        t += STEP
    return run(ref, t, n, *names)


@pytest.fixture
def vdp(fmu_path):
    return Instance(fmu_path("VanDerPol"))


@pytest.fixture
def thermo(fmu_path):
    return Instance(fmu_path("Thermostat"))


# --- illegal call sequences ---------------------------------------------------------------------
def test_do_step_before_initialization(vdp, fmu_path):
    msg = rejected(vdp, vdp.fmu.doStep, 0.0, STEP)
    assert msg == "fmi2DoStep: illegal call sequence: not allowed in state Instantiated"
    vdp.fmu.setupExperiment(startTime=0.0)
    vdp.fmu.enterInitializationMode()
    msg = rejected(vdp, vdp.fmu.doStep, 0.0, STEP)
    assert msg == "fmi2DoStep: illegal call sequence: not allowed in state InitializationMode"
    vdp.fmu.exitInitializationMode()
    assert run(vdp, 0.0, 3, "x0", "x1") == reference(fmu_path("VanDerPol"), 3, "x0", "x1")


def test_get_real_before_initialization(vdp):
    msg = rejected(vdp, vdp.get, "x0")
    assert msg == "fmi2GetReal: illegal call sequence: not allowed in state Instantiated"


def test_exit_initialization_mode_twice(vdp, fmu_path):
    vdp.initialize()
    msg = rejected(vdp, vdp.fmu.exitInitializationMode)
    assert msg == "fmi2ExitInitializationMode: illegal call sequence: not allowed in state StepComplete"
    assert run(vdp, 0.0, 3, "x0") == reference(fmu_path("VanDerPol"), 3, "x0")


def test_enter_initialization_mode_twice(vdp):
    vdp.fmu.setupExperiment()
    vdp.fmu.enterInitializationMode()
    msg = rejected(vdp, vdp.fmu.enterInitializationMode)
    assert msg == "fmi2EnterInitializationMode: illegal call sequence: not allowed in state InitializationMode"
    vdp.fmu.exitInitializationMode()
    vdp.fmu.doStep(0.0, STEP)


def test_setup_experiment_after_initialization(vdp, fmu_path):
    vdp.initialize(stop_time=1.0)
    msg = rejected(vdp, vdp.fmu.setupExperiment, None, 5.0, 10.0)
    assert msg == "fmi2SetupExperiment: illegal call sequence: not allowed in state StepComplete"
    # neither the start time nor the stop time changed
    assert vdp.fmu.getRealStatus(fmi2LastSuccessfulTime) == 0.0
    assert "would pass stopTime 1" in rejected(vdp, vdp.fmu.doStep, 0.0, 2.0)
    assert run(vdp, 0.0, 3, "x0") == reference(fmu_path("VanDerPol"), 3, "x0")


def test_setup_experiment_bad_arguments(vdp):
    assert rejected(vdp, vdp.fmu.setupExperiment, 2.0, 0.0, None) == \
        "fmi2SetupExperiment: tolerance 2 must lie in (0, 1)"
    assert rejected(vdp, vdp.fmu.setupExperiment, None, 1.0, 0.5) == \
        "fmi2SetupExperiment: stopTime 0.5 must be finite and not before startTime 1"
    assert rejected(vdp, vdp.fmu.setupExperiment, None, math.nan, None) == \
        "fmi2SetupExperiment: startTime nan is not finite"
    vdp.initialize(start_time=2.0)
    assert vdp.fmu.getRealStatus(fmi2LastSuccessfulTime) == 2.0
    vdp.fmu.doStep(2.0, STEP)


def test_do_step_after_terminate(vdp):
    vdp.initialize()
    vdp.fmu.doStep(0.0, STEP)
    x0 = vdp.get("x0")
    vdp.fmu.terminate()
    msg = rejected(vdp, vdp.fmu.doStep, STEP, STEP)
    assert msg == "fmi2DoStep: illegal call sequence: not allowed in state Terminated"
    assert vdp.get("x0") == x0                        # fmi2GetReal stays allowed after terminate
    assert "not allowed in state Terminated" in rejected(vdp, vdp.fmu.terminate)


def test_null_component_does_not_crash(vdp):
    vdp.initialize()
    with pytest.raises(FMICallException) as exc:
        vdp.fmu.fmi2DoStep(None, 0.0, STEP, True)
    assert exc.value.status == fmi2Error
    with pytest.raises(FMICallException):
        vdp.fmu.fmi2GetReal(None, (ctypes.c_uint * 1)(0), 1, (ctypes.c_double * 1)())
    vdp.fmu.doStep(0.0, STEP)                         # the real instance is untouched


def _me_calls(me, comp):
    """(name, zero-argument call) for ModelExchange-only functions on component `comp`."""
    x = (ctypes.c_double * 2)()
    b1, b2 = ctypes.c_int(), ctypes.c_int()
    info = fmi2EventInfo()
    return [
        ("fmi2GetDerivatives", lambda: me.fmi2GetDerivatives(comp, x, 2)),
        ("fmi2GetContinuousStates", lambda: me.fmi2GetContinuousStates(comp, x, 2)),
        ("fmi2GetEventIndicators", lambda: me.fmi2GetEventIndicators(comp, x, 0)),
        ("fmi2GetNominalsOfContinuousStates", lambda: me.fmi2GetNominalsOfContinuousStates(comp, x, 2)),
        ("fmi2SetTime", lambda: me.fmi2SetTime(comp, 0.5)),
        ("fmi2SetContinuousStates", lambda: me.fmi2SetContinuousStates(comp, x, 2)),
        ("fmi2EnterEventMode", lambda: me.fmi2EnterEventMode(comp)),
        ("fmi2NewDiscreteStates", lambda: me.fmi2NewDiscreteStates(comp, ctypes.byref(info))),
        ("fmi2EnterContinuousTimeMode", lambda: me.fmi2EnterContinuousTimeMode(comp)),
        ("fmi2CompletedIntegratorStep",
         lambda: me.fmi2CompletedIntegratorStep(comp, 1, ctypes.byref(b1), ctypes.byref(b2))),
    ]


def test_model_exchange_functions_on_cs_instance_after_init(vdp, fmu_path):
    vdp.initialize()
    vdp.fmu.doStep(0.0, STEP)
    before = vdp.get("x0", "x1", "osc.x0", "osc.x1")
    me = other_api(vdp, "me")
    for name, call in _me_calls(me, vdp.fmu.component):
        msg = rejected(vdp, call)
        assert msg == f"{name}: illegal call sequence: not allowed in state StepComplete"
    assert vdp.get("x0", "x1", "osc.x0", "osc.x1") == before
    assert vdp.fmu.getRealStatus(fmi2LastSuccessfulTime) == STEP          # fmi2SetTime did nothing
    assert run(vdp, STEP, 3, "x0") == reference(fmu_path("VanDerPol"), 3, "x0", steps_before=1)


def test_model_exchange_queries_on_cs_instance_in_init_mode(vdp):
    vdp.fmu.setupExperiment()
    vdp.fmu.enterInitializationMode()
    me = other_api(vdp, "me")
    calls = dict(_me_calls(me, vdp.fmu.component))
    for name in ("fmi2GetDerivatives", "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates"):
        msg = rejected(vdp, calls[name])
        assert msg == f"{name}: only available in ModelExchange; this instance was instantiated for CoSimulation"
    vdp.fmu.exitInitializationMode()
    vdp.fmu.doStep(0.0, STEP)


def test_co_simulation_functions_on_me_instance(fmu_path):
    me = Instance(fmu_path("VanDerPol"), kind="me")
    cs = other_api(me, "cs")
    comp = me.fmu.component
    msg = rejected(me, cs.fmi2SetRealInputDerivatives, comp, (ctypes.c_uint * 1)(me.vr["u"]), 1,
                   (ctypes.c_int * 1)(1), (ctypes.c_double * 1)(0.5))
    assert msg == ("fmi2SetRealInputDerivatives: only available in CoSimulation; "
                   "this instance was instantiated for ModelExchange")
    me.initialize()                                                        # -> EventMode
    msg = rejected(me, cs.fmi2DoStep, comp, 0.0, STEP, True)
    assert msg == "fmi2DoStep: illegal call sequence: not allowed in state EventMode"
    me.fmu.enterContinuousTimeMode()
    msg = rejected(me, cs.fmi2DoStep, comp, 0.0, STEP, True)
    assert msg == "fmi2DoStep: illegal call sequence: not allowed in state ContinuousTimeMode"
    value = ctypes.c_double(-1.0)
    msg = rejected(me, cs.fmi2GetRealStatus, comp, fmi2LastSuccessfulTime, ctypes.byref(value))
    assert msg == "fmi2GetRealStatus: illegal call sequence: not allowed in state ContinuousTimeMode"
    assert value.value == -1.0
    x = (ctypes.c_double * 2)()
    me.fmu.getContinuousStates(x, 2)
    assert list(x) == [2.0, 0.0]                                          # the doStep integrated nothing


# --- fmi2SetReal ------------------------------------------------------------------------------
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_set_real_non_finite_parameter(vdp, value):
    vdp.fmu.setupExperiment()
    vdp.fmu.enterInitializationMode()
    msg = rejected(vdp, vdp.set, {"osc.mu": value})
    assert msg == f"fmi2SetReal: value {value:g} for osc.mu is not finite"
    assert vdp.get("osc.mu") == 1.0


def test_set_real_non_finite_input_after_init(vdp, fmu_path):
    vdp.initialize(start={"u": 0.25})
    vdp.fmu.doStep(0.0, STEP)
    assert rejected(vdp, vdp.set, {"u": math.nan}) == "fmi2SetReal: value nan for u is not finite"
    assert rejected(vdp, vdp.set, {"u": -math.inf}) == "fmi2SetReal: value -inf for u is not finite"
    assert vdp.get("u") == 0.25
    assert run(vdp, STEP, 3, "x0", "x1") == reference(fmu_path("VanDerPol"), 3, "x0", "x1",
                                                       start={"u": 0.25}, steps_before=1)


def test_set_real_parameter_below_min(vdp, fmu_path):
    vdp.fmu.setupExperiment()
    vdp.fmu.enterInitializationMode()
    msg = rejected(vdp, vdp.set, {"osc.mu": -0.5})
    assert msg == "fmi2SetReal: value -0.5 for osc.mu is outside its range [0, 1e+300]"
    assert vdp.get("osc.mu") == 1.0
    vdp.set({"osc.mu": 0.0})                                              # the bound itself is allowed
    assert vdp.get("osc.mu") == 0.0
    vdp.fmu.exitInitializationMode()
    assert run(vdp, 0.0, 2, "x0") == reference(fmu_path("VanDerPol"), 2, "x0", start={"osc.mu": 0.0})


@pytest.mark.parametrize("name, value, text", [
    # ranges tightened to what the integrator honours (issue 8 item 6)
    ("solver.rtol", 0.5, "value 0.5 for solver.rtol is outside its range [1e-14, 0.01]"),
    ("solver.atol", 0.0, "value 0 for solver.atol is outside its range [1e-15, 1e-06]"),
    ("solver.max_step", -1.0, "value -1 for solver.max_step is outside its range [0, inf]"),
])
def test_set_real_solver_parameter_out_of_range(vdp, name, value, text):
    vdp.fmu.setupExperiment()
    vdp.fmu.enterInitializationMode()
    old = vdp.get(name)
    assert rejected(vdp, vdp.set, {name: value}) == "fmi2SetReal: " + text
    assert vdp.get(name) == old


@pytest.mark.parametrize("value", [60.5, -50.001, 1e9])
def test_set_real_input_outside_range(thermo, value):
    thermo.initialize(start={"T_amb": 10.0})
    thermo.fmu.doStep(0.0, 1.0)
    msg = rejected(thermo, thermo.set, {"T_amb": value})
    assert msg == f"fmi2SetReal: value {value:g} for T_amb is outside its range [-50, 60]"
    assert thermo.get("T_amb") == 10.0


def test_set_real_input_at_range_bounds(thermo):
    thermo.initialize()
    for value in (60.0, -50.0):
        thermo.set({"T_amb": value})
        assert thermo.get("T_amb") == value
    assert thermo.errors() == []


@pytest.mark.parametrize("name, kind", [("osc.mu", "a parameter"), ("osc.x0", "a continuous state"),
                                        ("solver.rtol", "a parameter")])
def test_set_real_parameter_or_state_after_init(vdp, fmu_path, name, kind):
    vdp.initialize()
    vdp.fmu.doStep(0.0, STEP)
    old = vdp.get(name)
    msg = rejected(vdp, vdp.set, {name: 0.5})
    assert msg == (f"fmi2SetReal: {name} is {kind}; it can only be set before fmi2ExitInitializationMode "
                   "(state is StepComplete)")
    assert vdp.get(name) == old
    assert run(vdp, STEP, 3, "x0") == reference(fmu_path("VanDerPol"), 3, "x0", steps_before=1)


def test_set_real_discrete_state_after_init(thermo):
    thermo.initialize()
    msg = rejected(thermo, thermo.set, {"room.heating": 0.0})
    assert msg == ("fmi2SetReal: room.heating is a discrete state; it can only be set before "
                   "fmi2ExitInitializationMode (state is StepComplete)")
    assert thermo.get("room.heating", "P_heat") == [1.0, 300.0]


@pytest.mark.parametrize("initialized", [False, True])
@pytest.mark.parametrize("name, kind", [("x0", "an output"), ("der(osc.x0)", "a state derivative"),
                                        ("der(osc.x1)", "a state derivative")])
def test_set_real_calculated_variable(vdp, name, kind, initialized):
    vdp.fmu.setupExperiment()
    vdp.fmu.enterInitializationMode()
    if initialized:
        vdp.fmu.exitInitializationMode()
    old = vdp.get(name)
    msg = rejected(vdp, vdp.set, {name: 1.0})
    assert msg == f"fmi2SetReal: {name} is {kind} and cannot be set"
    assert vdp.get(name) == old


def test_set_real_calculated_variable_thermostat(thermo):
    thermo.initialize()
    assert rejected(thermo, thermo.set, {"P_heat": 0.0}) == "fmi2SetReal: P_heat is an output and cannot be set"
    assert thermo.get("P_heat") == 300.0


def test_rejected_set_real_is_atomic(vdp, fmu_path):
    """One bad value in a vector: none of the values is taken over."""
    vdp.fmu.setupExperiment()
    vdp.fmu.enterInitializationMode()
    msg = rejected(vdp, vdp.set, {"osc.mu": 3.0, "u": 0.5, "osc.x0": math.nan})
    assert msg == "fmi2SetReal: value nan for osc.x0 is not finite"
    assert vdp.get("osc.mu", "u", "osc.x0") == [1.0, 0.0, 2.0]
    msg = rejected(vdp, vdp.set, {"u": 0.5, "x1": 1.0})
    assert msg == "fmi2SetReal: x1 is an output and cannot be set"
    assert vdp.get("u") == 0.0
    vdp.fmu.exitInitializationMode()
    vdp.fmu.doStep(0.0, STEP)
    msg = rejected(vdp, vdp.set, {"u": 0.5, "osc.mu": 2.0})
    assert "osc.mu is a parameter" in msg
    assert vdp.get("u", "osc.mu") == [0.0, 1.0]
    assert run(vdp, STEP, 3, "x0", "x1") == reference(fmu_path("VanDerPol"), 3, "x0", "x1", steps_before=1)


def test_unknown_value_references(vdp):
    n = len(vdp.md.modelVariables)
    assert n == 11
    vdp.fmu.setupExperiment()
    vdp.fmu.enterInitializationMode()
    msg = rejected(vdp, vdp.fmu.setReal, [vdp.vr["u"], n], [0.5, 1.0])
    assert msg == f"fmi2SetReal: unknown value reference {n} (this FMU has {n} Real variables)"
    assert vdp.get("u") == 0.0
    vdp.fmu.exitInitializationMode()
    msg = rejected(vdp, vdp.fmu.getReal, [0, 4000000000])
    assert msg == f"fmi2GetReal: unknown value reference 4000000000 (this FMU has {n} Real variables)"
    assert vdp.fmu.getReal([]) == []                                      # nvr = 0 is fine
    vdp.fmu.doStep(0.0, STEP)


@pytest.mark.parametrize("fn, call", [
    ("fmi2GetInteger", lambda f: f.getInteger([0])),
    ("fmi2GetBoolean", lambda f: f.getBoolean([0])),
    ("fmi2GetString", lambda f: f.getString([0])),
    ("fmi2SetInteger", lambda f: f.setInteger([0], [1])),
    ("fmi2SetBoolean", lambda f: f.setBoolean([0], [True])),
    ("fmi2SetString", lambda f: f.setString([0], ["x"])),
])
def test_integer_boolean_string_access(vdp, fn, call):
    vdp.initialize()
    msg = rejected(vdp, call, vdp.fmu)
    type_ = fn[len("fmi2Get"):]
    assert msg == f"{fn}: unknown value reference 0 (this FMU has no {type_} variables)"
    assert vdp.get("osc.x0", "osc.mu") == [2.0, 1.0]


def test_integer_boolean_string_access_without_variables_is_ok(vdp):
    vdp.initialize()
    assert vdp.fmu.getInteger([]) == [] and vdp.fmu.getBoolean([]) == [] and vdp.fmu.getString([]) == []
    vdp.fmu.setInteger([], [])
    vdp.fmu.setBoolean([], [])
    assert vdp.errors() == []


def test_exit_initialization_with_non_finite_derivative(vdp, fmu_path):
    """x0 = 1e200 makes mu x1 (1 - x0^2) = 0 * -inf = nan: refused, the instance stays in
    initialization mode and accepts corrected start values."""
    vdp.fmu.setupExperiment()
    vdp.fmu.enterInitializationMode()
    vdp.set({"osc.x0": 1e200})
    msg = rejected(vdp, vdp.fmu.exitInitializationMode)
    # the sign of a NaN is printed by glibc ("-nan" for 0 * -inf)
    assert re.fullmatch(r"fmi2ExitInitializationMode: der\(osc\.x1\) is not finite \(-?nan\) at the start values",
                        msg), msg
    vdp.set({"osc.x0": 2.0})
    vdp.fmu.exitInitializationMode()
    assert run(vdp, 0.0, 2, "x0") == reference(fmu_path("VanDerPol"), 2, "x0")


def test_directional_derivative_bad_references(vdp):
    vdp.initialize()
    msg = rejected(vdp, vdp.fmu.getDirectionalDerivative, [vdp.vr["osc.mu"]], [vdp.vr["osc.x0"]], [1.0])
    assert msg == "fmi2GetDirectionalDerivative: unknown 0 (osc.mu) is not a state derivative or an output"
    msg = rejected(vdp, vdp.fmu.getDirectionalDerivative, [vdp.vr["x0"]], [vdp.vr["osc.mu"]], [1.0])
    assert msg == "fmi2GetDirectionalDerivative: known 0 (osc.mu) is not a continuous state or an input"
    msg = rejected(vdp, vdp.fmu.getDirectionalDerivative, [vdp.vr["x0"]], [vdp.vr["osc.x0"]], [math.nan])
    assert msg == "fmi2GetDirectionalDerivative: seed nan for osc.x0 is not finite"
    # d der(x1) / d x0 = -2 mu x0 x1 - 1 = -1 at (2, 0)
    assert vdp.fmu.getDirectionalDerivative([vdp.vr["der(osc.x1)"]], [vdp.vr["osc.x0"]], [1.0]) == [-1.0]


def test_me_set_continuous_states_misuse(fmu_path):
    me = Instance(fmu_path("VanDerPol"), kind="me").initialize()
    me.fmu.enterContinuousTimeMode()
    bad = (ctypes.c_double * 2)(1.0, math.nan)
    assert rejected(me, me.fmu.setContinuousStates, bad, 2) == \
        "fmi2SetContinuousStates: value nan for osc.x1 is not finite"
    assert rejected(me, me.fmu.setContinuousStates, (ctypes.c_double * 3)(), 3) == \
        "fmi2SetContinuousStates: nx = 3, this FMU has 2 states"
    assert rejected(me, me.fmu.setTime, math.inf) == "fmi2SetTime: time inf is not finite"
    x = (ctypes.c_double * 2)()
    me.fmu.getContinuousStates(x, 2)
    assert list(x) == [2.0, 0.0]
    assert me.get("osc.x0", "osc.x1") == [2.0, 0.0]


# --- fmi2DoStep arguments --------------------------------------------------------------------------
@pytest.mark.parametrize("point", [0.05, 0.2, 0.0, math.nan])
def test_do_step_non_contiguous(vdp, fmu_path, point):
    vdp.initialize()
    vdp.fmu.doStep(0.0, STEP)
    x0 = vdp.get("x0")
    msg = rejected(vdp, vdp.fmu.doStep, point, STEP)
    assert msg.startswith(f"fmi2DoStep: currentCommunicationPoint {point:.17g} does not match the FMU time "
                          f"{STEP:.17g}")
    assert msg.endswith("(steps must be contiguous)")
    assert vdp.get("x0") == x0
    assert vdp.fmu.getRealStatus(fmi2LastSuccessfulTime) == STEP
    assert run(vdp, STEP, 2, "x0") == reference(fmu_path("VanDerPol"), 2, "x0", steps_before=1)


@pytest.mark.parametrize("h", [0.0, -0.1, math.nan, math.inf, -math.inf])
def test_do_step_bad_step_size(vdp, fmu_path, h):
    vdp.initialize()
    msg = rejected(vdp, vdp.fmu.doStep, 0.0, h)
    assert msg == f"fmi2DoStep: communicationStepSize {h:g} must be positive and finite"
    assert vdp.fmu.getRealStatus(fmi2LastSuccessfulTime) == 0.0
    assert vdp.get("x0", "x1") == [2.0, 0.0]
    assert run(vdp, 0.0, 2, "x0") == reference(fmu_path("VanDerPol"), 2, "x0")


def test_do_step_beyond_stop_time(vdp):
    vdp.initialize(stop_time=1.0)
    msg = rejected(vdp, vdp.fmu.doStep, 0.0, 1.5)
    assert msg == "fmi2DoStep: the step to 1.5 would pass stopTime 1"
    assert vdp.fmu.getRealStatus(fmi2LastSuccessfulTime) == 0.0
    vdp.fmu.doStep(0.0, 1.0)                                              # up to stopTime exactly is fine
    assert vdp.fmu.getRealStatus(fmi2LastSuccessfulTime) == 1.0
    x0 = vdp.get("x0")
    assert rejected(vdp, vdp.fmu.doStep, 1.0, 0.01) == "fmi2DoStep: the step to 1.01 would pass stopTime 1"
    assert vdp.get("x0") == x0


def test_no_stop_time_allows_long_steps(vdp):
    vdp.initialize()
    vdp.fmu.doStep(0.0, 50.0)
    assert vdp.fmu.getRealStatus(fmi2LastSuccessfulTime) == 50.0
    assert vdp.errors() == []


# --- instantiation ------------------------------------------------------------------------------
def test_instantiate_with_wrong_guid(fmu_path):
    inst = Instance.__new__(Instance)                 # keep the object to read the captured log
    with pytest.raises(Exception, match="Failed to instantiate model"):
        inst.__init__(fmu_path("VanDerPol"), guid="{00000000-wrong-guid}")
    assert inst.fmu.component is None
    assert inst.errors() == [f"fmi2Instantiate: GUID '{{00000000-wrong-guid}}' does not match this FMU's "
                             f"{inst.md.guid}"]


def test_instantiate_bad_name_and_type(vdp):
    raw = vdp.fmu
    guid = vdp.md.guid.encode()
    comp = raw.fmi2Instantiate(b"", fmi2CoSimulation, guid, b"", ctypes.byref(vdp.callbacks), 0, 0)
    assert comp is None
    assert vdp.last_error() == "fmi2Instantiate: the instance name is missing"
    comp = raw.fmi2Instantiate(b"other", 7, guid, b"", ctypes.byref(vdp.callbacks), 0, 0)
    assert comp is None
    assert vdp.last_error() == "fmi2Instantiate: unknown fmuType 7"
    assert len(vdp.errors()) == 2


# --- unsupported CS features and status queries -------------------------------------------------
def test_real_input_derivatives_rejected(vdp, fmu_path):
    vdp.initialize()
    vdp.fmu.doStep(0.0, STEP)
    msg = rejected(vdp, vdp.fmu.setRealInputDerivatives, [vdp.vr["u"]], [1], [10.0])
    assert msg == ('fmi2SetRealInputDerivatives: not supported (canInterpolateInputs="false"): '
                   "inputs are held constant over a step")
    vdp.fmu.setRealInputDerivatives([], [], [])                           # nvr = 0 is fine
    assert run(vdp, STEP, 3, "x0", "x1") == reference(fmu_path("VanDerPol"), 3, "x0", "x1", steps_before=1)


def test_real_output_derivatives_rejected(vdp):
    vdp.initialize()
    vdp.fmu.doStep(0.0, STEP)
    msg = rejected(vdp, vdp.fmu.getRealOutputDerivatives, [vdp.vr["x0"]], [1])
    assert msg == 'fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder="0")'


def test_last_successful_time_is_current_time(vdp):
    vdp.initialize(start_time=1.0)
    assert vdp.fmu.getRealStatus(fmi2LastSuccessfulTime) == 1.0
    t = 1.0
    for h in (0.1, 0.25, 0.05):
        vdp.fmu.doStep(t, h)
        t += h
        assert vdp.fmu.getRealStatus(fmi2LastSuccessfulTime) == t
    assert t == 1.4000000000000001
    assert vdp.fmu.getBooleanStatus(fmi2Terminated) is False


def test_other_status_kinds_rejected(vdp):
    vdp.initialize()
    vdp.fmu.doStep(0.0, STEP)
    assert rejected(vdp, vdp.fmu.getRealStatus, fmi2DoStepStatus) == \
        "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available, not 0"
    assert rejected(vdp, vdp.fmu.getBooleanStatus, fmi2LastSuccessfulTime) == \
        "fmi2GetBooleanStatus: only fmi2Terminated is available, not 2"
    assert rejected(vdp, vdp.fmu.getStatus, fmi2DoStepStatus) == \
        "fmi2GetStatus: status kind 0 is not available (fmi2DoStep never returns fmi2Pending)"
    assert "illegal call sequence: not allowed in state StepComplete" in rejected(vdp, vdp.fmu.cancelStep)


def test_status_before_initialization_rejected(vdp):
    msg = rejected(vdp, vdp.fmu.getRealStatus, fmi2LastSuccessfulTime)
    assert msg == "fmi2GetRealStatus: illegal call sequence: not allowed in state Instantiated"


# --- numerical failure ------------------------------------------------------------------------------
def stiff_vdp(path):
    """mu = 1e20 makes the Van der Pol oscillator so stiff that the explicit integrator's
    step size collapses in the first step."""
    return Instance(path, name="stiff").initialize(start={"osc.mu": 1e20})


def test_numerical_failure_enters_error_state(fmu_path):
    inst = stiff_vdp(fmu_path("VanDerPol"))
    msg = rejected(inst, inst.fmu.doStep, 0.0, STEP)
    assert msg == ("fmi2DoStep: integration failed at t=0: the step size fell below 1e-14 "
                   "(stiff, discontinuous or non-finite derivatives)")
    assert rejected(inst, inst.fmu.doStep, 0.0, STEP) == \
        "fmi2DoStep: illegal call sequence: not allowed in state Error"
    assert rejected(inst, inst.set, {"u": 1.0}) == \
        "fmi2SetReal: illegal call sequence: not allowed in state Error"
    assert rejected(inst, inst.fmu.terminate) == \
        "fmi2Terminate: illegal call sequence: not allowed in state Error"
    assert inst.get("osc.mu", "osc.x0") == [1e20, 2.0]                   # values stay readable


def test_reset_recovers_from_error_state(fmu_path):
    inst = stiff_vdp(fmu_path("VanDerPol"))
    rejected(inst, inst.fmu.doStep, 0.0, STEP)
    inst.fmu.reset()
    assert rejected(inst, inst.get, "x0") == "fmi2GetReal: illegal call sequence: not allowed in state Instantiated"
    inst.initialize()
    assert inst.get("osc.mu") == 1.0                                      # reset restored the start values
    assert run(inst, 0.0, 3, "x0", "x1") == reference(fmu_path("VanDerPol"), 3, "x0", "x1")


def test_set_fmu_state_recovers_from_error_state(fmu_path):
    path = fmu_path("VanDerPol")
    healthy = Instance(path, name="healthy").initialize()
    healthy.fmu.doStep(0.0, STEP)
    state = healthy.fmu.getFMUstate()
    inst = stiff_vdp(path)
    rejected(inst, inst.fmu.doStep, 0.0, STEP)
    # same binary: the snapshot fits, moved to this instance serialized (an in-memory state is its maker's)
    inst.fmu.setFMUstate(inst.fmu.deSerializeFMUstate(healthy.fmu.serializeFMUstate(state)))
    assert inst.get("osc.mu") == 1.0
    assert run(inst, STEP, 3, "x0", "x1") == run(healthy, STEP, 3, "x0", "x1")


def test_collapsing_initial_step_fails_at_once(fmu_path):
    """mu = 1e200: the starting-step estimate overflows (its squared RMS norm is inf), so the
    integrator must give up at once with a step-size failure, not spin on zero-length steps
    until the internal step limit."""
    inst = Instance(fmu_path("VanDerPol"), name="stiffer").initialize(start={"osc.mu": 1e200})
    msg = rejected(inst, inst.fmu.doStep, 0.0, STEP)
    assert msg.startswith("fmi2DoStep: integration failed at t=0: ")
    assert "too many internal steps" not in msg
    assert "step size" in msg


def test_values_after_numerical_failure_are_consistent(fmu_path):
    """mu = 1e16 from x0 = 1 (where the damping term vanishes): the integrator accepts some
    internal steps before its step size collapses. Whatever point the instance reports after
    the failure, fmi2GetReal must describe that one point: the outputs x0, x1 are the states
    and der(osc.x0) is x1."""
    inst = Instance(fmu_path("VanDerPol"), name="mid-step").initialize(start={"osc.mu": 1e16, "osc.x0": 1.0})
    msg = rejected(inst, inst.fmu.doStep, 0.0, STEP)
    assert re.fullmatch(r"fmi2DoStep: integration failed at t=\S+: the step size fell below 1e-14 .*", msg), msg
    x0, x1 = inst.get("osc.x0", "osc.x1")
    assert inst.get("x0", "x1") == [x0, x1]
    assert inst.get("der(osc.x0)") == x1
