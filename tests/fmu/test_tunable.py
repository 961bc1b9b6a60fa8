"""Tunable parameters: controller gains, set-points and noise levels declared Param(tunable=True) are
variability="tunable" in FMI 2 and FMI 3, can be changed mid-run through fmpy (CoSimulation between
steps, ModelExchange in event mode) and the outputs follow; fixed parameters stay fixed; displayUnit,
TypeDefinitions and the DefaultExperiment come from the declaration."""

import math

import numpy as np
import pytest
import sympy as sp
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from support.fmi import Instance, rejected

from smarobot.controllers.exportable import diagram as resolve
from smarobot.fmu.build import build_fmu
from smarobot.fmu.codegen import FmuLayout
from smarobot.models import Block, Diagram, ModelError, Param, Port, SampledBlock, State
from smarobot.models.catalog import block_diagram
from smarobot.models.sensors import FlexSensor, ResistanceMeter

PERIOD = 0.05


@pytest.fixture(scope="module")
def pi_fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tunable")
    model = resolve("IncrementalPI").compile()
    return {v: build_fmu(model, folder / f"pi{v}.fmu", fmi_version=v) for v in (2, 3)}


@pytest.fixture(scope="module")
def flex_fmu(tmp_path_factory):
    return build_fmu(block_diagram(FlexSensor), tmp_path_factory.mktemp("flex") / "FlexSensor.fmu")


# --- declarations -------------------------------------------------------------------------------
def test_gains_setpoints_and_noise_levels_are_tunable():
    tunable = {n for n, p in FlexSensor.params.items() if p.tunable}
    assert tunable == {"noise_std", "drift_std"}
    assert {n for n, p in ResistanceMeter.params.items() if p.tunable} == {"noise_std"}
    pi = {v.name: v.tunable for v in resolve("IncrementalPI").compile().params}
    assert pi == {"controller.period": False, "controller.kp": True, "controller.ki": True, "controller.kd": True,
                  "controller.velocity": False, "controller.pwm_max": False}
    step = {v.name: v.tunable for v in resolve("StepReference").compile().params}
    assert step["reference.value"] and step["reference.initial"] and not step["reference.at"]


@pytest.mark.parametrize("version", [2, 3])
def test_variability_in_the_model_description(pi_fmus, version):
    path = pi_fmus[version]
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    variability = {v.name: v.variability for v in md.modelVariables if v.causality == "parameter"}
    assert variability["controller.ki"] == variability["controller.kp"] == "tunable"
    assert variability["controller.period"] == variability["solver.rtol"] == "fixed"


def test_tunable_must_be_a_boolean():
    class Bad(Block):
        params = {"k": Param(1.0, tunable="yes")}
        outputs = {"y": Port()}

        def output(self, t, x, u, p):
            return {"y": p.k}

    with pytest.raises(ModelError, match=r"Bad.params\['k'\]: tunable must be True or False, got 'yes'"):
        block_diagram(Bad).compile()


def test_a_tunable_sample_period_is_refused():
    class Sampler(SampledBlock):
        params = {"period": Param(0.1, "s", tunable=True)}
        outputs = {"y": Port()}

        def update(self, k, x, u, p):
            return {}

        def output(self, t, x, u, p):
            return {"y": 0}

    from smarobot.fmu.codegen import generate
    with pytest.raises(ModelError, match="sampled block 'block' period depends on the tunable parameter "
                                         "'block.period'"):
        generate(block_diagram(Sampler).compile())


# --- changed mid-run ------------------------------------------------------------------------------
def _pi_run(path, switch_at=None, ki_after=None, stop=2.0):
    """CS run of the PI at constant error e = 1 mm; ki changed between steps at switch_at. Returns the
    PWM after every step."""
    inst = Instance(path)
    inst.initialize({"x_ref": 10.0, "x_meas": 9.0})
    t, pwm = 0.0, []
    while t < stop - 1e-9:
        if switch_at is not None and abs(t - switch_at) < 1e-9:
            inst.set({"controller.ki": ki_after})
        inst.fmu.doStep(t, PERIOD)
        t = round(t + PERIOD, 10)
        pwm.append(inst.get("PWM_sma2"))
    inst.free()
    return np.array(pwm)


def test_a_gain_changed_between_cs_steps_takes_effect(pi_fmus):
    kp, ki, e = 4.58, 1.09, 1.0
    pwm = _pi_run(pi_fmus[2], switch_at=1.0, ki_after=10.0)
    # velocity form at constant e: the first sample (t=0) gives kp e + ki period e, each later one adds
    # ki period e; the samples at t = 0 .. 1.0 (21) use ki = 1.09, those at 1.05 .. 2.0 (20) use 10
    expected_end = kp * e + 21 * ki * PERIOD * e + 20 * 10.0 * PERIOD * e
    assert pwm[-1] == pytest.approx(expected_end, rel=1e-12)
    unchanged = _pi_run(pi_fmus[2])
    assert unchanged[-1] == pytest.approx(kp * e + 41 * ki * PERIOD * e, rel=1e-12)
    assert np.array_equal(pwm[:20], unchanged[:20])      # up to the switch, the same run
    assert np.all(np.diff(pwm[20:]) == pytest.approx(10.0 * PERIOD * e, rel=1e-9))


def _flex_run(path, noise_before, noise_after=None, switch_at=1.0, stop=2.0, step=0.01):
    inst = Instance(path)
    inst.initialize({"x": 20.0, "block.adc_bits": 0.0, "block.noise_std": noise_before})
    t, out = 0.0, []
    while t < stop - 1e-9:
        if noise_after is not None and abs(t - switch_at) < 1e-9:
            inst.set({"block.noise_std": noise_after})
        inst.fmu.doStep(t, step)
        t = round(t + step, 10)
        out.append((t, inst.get("V")))
    inst.free()
    return np.array(out)


def test_noise_level_changed_mid_run(flex_fmu):
    """The reader's noise_std switched at t = 1 s: before, the run is the low-noise one; after, it is
    the high-noise one (the noise does not feed the lag state, so nothing else differs)."""
    low, high = _flex_run(flex_fmu, 0.5e-3), _flex_run(flex_fmu, 5e-3)
    switched = _flex_run(flex_fmu, 0.5e-3, 5e-3)
    before, after = switched[:, 0] <= 1.0 + 1e-9, switched[:, 0] > 1.0 + 1e-9
    assert np.array_equal(switched[before, 1], low[before, 1])
    assert np.array_equal(switched[after, 1], high[after, 1])
    assert np.std(switched[after, 1] - low[after, 1]) > 1e-3       # the effect is the 4.5 mV of extra noise


def test_tunable_in_me_event_mode_only(pi_fmus):
    inst = Instance(pi_fmus[2], kind="me")
    inst.initialize({"x_ref": 10.0, "x_meas": 9.0})
    inst.set({"controller.kp": 2.0})                # event mode: allowed
    assert inst.get("controller.kp") == 2.0
    inst.fmu.newDiscreteStates()
    inst.fmu.enterContinuousTimeMode()
    msg = rejected(inst, inst.set, {"controller.kp": 3.0})
    assert msg == ("fmi2SetReal: controller.kp is a tunable parameter; it can be set before initialisation ends, "
                   "in event mode (ModelExchange) or between steps (CoSimulation), not in state ContinuousTimeMode")
    inst.free()


def test_fixed_parameters_stay_fixed(pi_fmus):
    inst = Instance(pi_fmus[2]).initialize()
    assert rejected(inst, inst.set, {"controller.period": 0.1}) == (
        "fmi2SetReal: controller.period is a parameter; it can only be set before fmi2ExitInitializationMode "
        "(state is StepComplete)")
    inst.free()


def test_tunable_between_fmi3_steps(pi_fmus):
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(pi_fmus[3]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(pi_fmus[3])),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="pi3")
    fmu.instantiate(logMessage=lambda *a: None)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setFloat64([vr["x_ref"], vr["x_meas"]], [10.0, 9.0])
    fmu.exitInitializationMode()
    fmu.doStep(0.0, PERIOD)
    first = fmu.getFloat64([vr["PWM_sma2"]])[0]
    fmu.setFloat64([vr["controller.ki"]], [10.0])
    fmu.doStep(PERIOD, PERIOD)
    assert fmu.getFloat64([vr["PWM_sma2"]])[0] - first == pytest.approx(10.0 * PERIOD * 1.0, rel=1e-12)
    fmu.terminate()
    fmu.freeInstance()


# --- displayUnit, TypeDefinitions, DefaultExperiment ---------------------------------------------
class Swing(Block):
    """A pendulum: angles in rad (read in deg), its length in m (read in mm)."""

    params = {"L": Param(0.5, "m", "length", min=1e-3), "g": Param(9.81, "m/s2", "gravity")}
    outputs = {"theta": Port("rad", "angle"), "omega": Port("rad/s", "angular velocity")}
    states = {"theta": State(0.1, "rad", "angle"), "omega": State(0.0, "rad/s", "angular velocity")}

    def deriv(self, t, x, u, p):
        return {"theta": x.omega, "omega": -p.g / p.L * sp.sin(x.theta)}

    def output(self, t, x, u, p):
        return {"theta": x.theta, "omega": x.omega}


class Pendulum(Diagram):
    """One swinging pendulum."""

    swing = Swing()
    outputs = {"angle": "swing.theta"}
    experiment = {"start_time": 0.0, "stop_time": 4.0, "step_size": 0.01, "tolerance": 1e-8}


@pytest.mark.parametrize("version", [2, 3])
def test_display_units_and_default_experiment(tmp_path, version):
    path = build_fmu(Pendulum(), tmp_path / "Pendulum.fmu", fmi_version=version)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    units = {u.name: {d.name: d for d in u.displayUnits} for u in md.unitDefinitions}
    assert units["rad"]["deg"].factor == pytest.approx(180 / math.pi, rel=1e-15)
    assert units["rad/s"]["deg/s"].factor == pytest.approx(180 / math.pi, rel=1e-15)
    assert units["m"]["mm"].factor == pytest.approx(1000.0, rel=1e-15)
    types = {t.name: t for t in md.typeDefinitions}
    assert types["Angle"].unit == "rad" and types["Angle"].displayUnit == "deg"
    angle = next(v for v in md.modelVariables if v.name == "angle")
    assert angle.declaredType.name == "Angle" and angle.displayUnit == "deg" and angle.unit == "rad"
    assert next(v for v in md.modelVariables if v.name == "swing.g").displayUnit is None   # m/s2: read as is
    de = md.defaultExperiment
    assert [float(x) for x in (de.startTime, de.stopTime, de.stepSize, de.tolerance)] == [0.0, 4.0, 0.01, 1e-8]


def test_every_display_unit_of_the_plant_is_consistent():
    """The factor of each DisplayUnit is the ratio of the two units' SI factors (models/units.py)."""
    from smarobot.models.soft_robot import SoftRobot
    from smarobot.models.units import parse_unit

    layout = FmuLayout(SoftRobot().compile())
    shown = layout.display_units()
    assert set(shown) == {"rad", "rad/s", "m", "N.m2", "Pa"}
    for unit, d in shown.items():
        assert parse_unit(unit).exponents == parse_unit(d["name"]).exponents
        assert d["factor"] * parse_unit(d["name"]).factor == pytest.approx(parse_unit(unit).factor, rel=1e-15)
    assert shown["N.m2"]["factor"] == pytest.approx(1e6)       # S_b read in the paper's 1e-6 N m^2
