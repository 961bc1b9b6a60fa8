"""Logging of the real compiled FMUs: loggingOn and the categories of fmi2SetDebugLogging
switch the debug messages (logEvents); messages that accompany fmi2Error are always
passed to the logger, in category logStatusError."""

import ctypes
import math
import re

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error, fmi2OK

from support.fmi import Instance

EVENT = re.compile(r"event (\S+) at t=(\S+)")
THERMOSTAT_EVENTS = ["room.switch_off", "room.switch_on", "room.switch_off", "room.switch_on", "room.switch_off"]


def steps(inst, t, h, n):
    for _ in range(n):
        inst.fmu.doStep(t, h)
        t += h
    return t


def events(inst):
    """(name, time) of the logged events, checking status and category of each."""
    out = []
    for status, category, text in inst.messages:
        m = EVENT.fullmatch(text)
        if m:
            assert (status, category) == (fmi2OK, "logEvents")
            out.append((m.group(1), float(m.group(2))))
    return out


def categories(inst):
    return [category for _, category, _ in inst.messages]


def provoke_error(inst, t):
    """A bad step size: fmi2Error with one message."""
    with pytest.raises(FMICallException) as exc:
        inst.fmu.doStep(t, -1.0)
    assert exc.value.status == fmi2Error
    assert inst.messages[-1] == (fmi2Error, "logStatusError",
                                 "fmi2DoStep: communicationStepSize -1 must be positive and finite")


# --- loggingOn at instantiation ------------------------------------------------------------------
@pytest.mark.parametrize("model, h, n", [("Thermostat", 1.0, 100), ("BouncingBall", 0.01, 200)])
def test_logging_off_no_event_messages_but_errors(fmu_path, model, h, n):
    inst = Instance(fmu_path(model), logging=False).initialize()
    t = steps(inst, 0.0, h, n)
    assert inst.messages == []
    provoke_error(inst, t)
    assert len(inst.messages) == 1
    inst.fmu.terminate()
    assert len(inst.messages) == 1


def test_logging_off_events_really_happened(fmu_path):
    """The silence above is not for lack of events: the same run with logging on has them."""
    quiet = Instance(fmu_path("Thermostat"), logging=False, name="quiet").initialize()
    loud = Instance(fmu_path("Thermostat"), logging=True, name="loud").initialize()
    steps(quiet, 0.0, 1.0, 100)
    steps(loud, 0.0, 1.0, 100)
    assert quiet.get("T", "P_heat") == loud.get("T", "P_heat")
    assert quiet.messages == [] and len(events(loud)) == 5


def test_logging_on_thermostat_events(fmu_path):
    inst = Instance(fmu_path("Thermostat"), logging=True).initialize()
    steps(inst, 0.0, 1.0, 100)
    logged = events(inst)
    assert [name for name, _ in logged] == THERMOSTAT_EVENTS
    # heating from 15 to 21 degC toward 35 degC with tau = C/k = 100 s: t = 100 ln(20/14)
    assert logged[0][1] == pytest.approx(100 * math.log(20 / 14), rel=1e-5)
    # cooling from 21 to 19 degC toward 5 degC: 100 ln(16/14) later
    assert logged[1][1] - logged[0][1] == pytest.approx(100 * math.log(16 / 14), rel=1e-5)
    assert categories(inst) == ["logEvents"] * 5


def test_logging_on_bouncing_ball_events(fmu_path):
    inst = Instance(fmu_path("BouncingBall"), logging=True).initialize()
    steps(inst, 0.0, 0.01, 120)
    logged = events(inst)
    assert [name for name, _ in logged] == ["ball.bounce", "ball.bounce"]
    t_first = math.sqrt(2 / 9.81)
    assert logged[0][1] == pytest.approx(t_first, rel=1e-8)
    assert logged[1][1] == pytest.approx(t_first + 2 * 0.7 * t_first, rel=1e-6)


def test_logging_on_terminate_message(fmu_path):
    inst = Instance(fmu_path("BouncingBall"), logging=True).initialize()
    steps(inst, 0.0, 0.5, 2)
    inst.fmu.terminate()
    status, category, text = inst.messages[-1]
    assert (status, category) == (fmi2OK, "logEvents")
    m = re.fullmatch(r"terminated at t=1 after (\d+) steps \((\d+) rejected\), (\d+) events", text)
    assert m, text
    assert int(m.group(3)) == len(events(inst)) == 1                     # bounces at 0.45 s (and 1.08 s)
    assert int(m.group(1)) > 0


def test_logging_on_error_still_in_error_category(fmu_path):
    inst = Instance(fmu_path("Thermostat"), logging=True).initialize()
    provoke_error(inst, 0.0)
    assert inst.messages == [(fmi2Error, "logStatusError",
                              "fmi2DoStep: communicationStepSize -1 must be positive and finite")]


def test_numerical_failure_is_logged_with_logging_off(fmu_path):
    inst = Instance(fmu_path("VanDerPol"), logging=False).initialize(start={"osc.mu": 1e20})
    with pytest.raises(FMICallException):
        inst.fmu.doStep(0.0, 0.1)
    assert len(inst.messages) == 1
    status, category, text = inst.messages[0]
    assert (status, category) == (fmi2Error, "logStatusError")
    assert text.startswith("fmi2DoStep: integration failed at t=0")


# --- fmi2SetDebugLogging -------------------------------------------------------------------------
def test_enable_only_log_events(fmu_path):
    inst = Instance(fmu_path("Thermostat"), logging=False).initialize()
    t = steps(inst, 0.0, 1.0, 30)
    inst.fmu.setDebugLogging(True, ["logEvents"])
    steps(inst, t, 1.0, 70)
    assert [name for name, _ in events(inst)] == THERMOSTAT_EVENTS
    provoke_error(inst, 100.0)
    assert categories(inst) == ["logEvents"] * 5 + ["logStatusError"]


@pytest.mark.parametrize("cats", [["logStatusWarning"], ["logStatusError"], ["logStatusWarning", "logStatusError"]])
def test_other_categories_exclude_events(fmu_path, cats):
    inst = Instance(fmu_path("Thermostat"), logging=True).initialize()
    inst.fmu.setDebugLogging(True, cats)
    t = steps(inst, 0.0, 1.0, 100)
    inst.fmu.terminate()
    assert inst.messages == []
    assert inst.get("P_heat") == 0.0                                    # the five switchings happened
    inst.fmu.reset()
    inst.initialize()
    provoke_error(inst, 0.0)                                           # errors pass in any case
    assert len(inst.messages) == 1 and t == 100.0


@pytest.mark.parametrize("cats", [[], ["logAll"], ["logEvents", "logStatusWarning"]])
def test_categories_including_events(fmu_path, cats):
    inst = Instance(fmu_path("BouncingBall"), logging=False).initialize()
    inst.fmu.setDebugLogging(True, cats)
    steps(inst, 0.0, 0.01, 60)
    assert [name for name, _ in events(inst)] == ["ball.bounce"]


def test_switching_logging_off_silences_events(fmu_path):
    inst = Instance(fmu_path("Thermostat"), logging=True).initialize()
    t = steps(inst, 0.0, 1.0, 40)                                       # switch_off at 35.7 s logged
    assert [name for name, _ in events(inst)] == ["room.switch_off"]
    inst.fmu.setDebugLogging(False, [])
    t = steps(inst, t, 1.0, 60)                                         # three more events, silent
    inst.fmu.terminate()
    assert len(inst.messages) == 1
    assert inst.get("P_heat") == 0.0 and t == 100.0                    # off again after on at 49 s, 75.7 s
    inst.fmu.reset()
    with pytest.raises(FMICallException):
        inst.fmu.doStep(0.0, 1.0)                                       # not initialized after reset
    assert inst.messages[1:] == [(fmi2Error, "logStatusError",
                                  "fmi2DoStep: illegal call sequence: not allowed in state Instantiated")]


def test_switching_logging_off_with_categories(fmu_path):
    """loggingOn = false switches debug logging off whatever the categories say."""
    inst = Instance(fmu_path("BouncingBall"), logging=True).initialize()
    inst.fmu.setDebugLogging(False, ["logEvents"])
    steps(inst, 0.0, 0.01, 60)
    assert inst.messages == []


def test_logging_setting_survives_reset(fmu_path):
    inst = Instance(fmu_path("BouncingBall"), logging=False).initialize()
    inst.fmu.setDebugLogging(True, ["logEvents"])
    inst.fmu.reset()
    inst.initialize()
    steps(inst, 0.0, 0.01, 60)
    assert [name for name, _ in events(inst)] == ["ball.bounce"]


@pytest.mark.parametrize("logging", [False, True])
def test_unknown_category_rejected_and_nothing_changes(fmu_path, logging):
    inst = Instance(fmu_path("BouncingBall"), logging=logging).initialize()
    with pytest.raises(FMICallException) as exc:
        inst.fmu.setDebugLogging(not logging, ["logEvents", "logVerbose"])
    assert exc.value.status == fmi2Error
    assert inst.messages == [(fmi2Error, "logStatusError",
                              "fmi2SetDebugLogging: unknown log category 'logVerbose' (expected logEvents, "
                              "logStatusWarning, logStatusError or logAll)")]
    steps(inst, 0.0, 0.01, 60)
    assert len(events(inst)) == (1 if logging else 0)                  # the old setting still holds


def test_category_with_percent_signs(fmu_path):
    """The message echoes the category; '%' must reach the logger escaped, not as a format."""
    inst = Instance(fmu_path("VanDerPol")).initialize()
    with pytest.raises(FMICallException):
        inst.fmu.setDebugLogging(True, ["%s%n%d 100%"])
    assert inst.last_error().startswith("fmi2SetDebugLogging: unknown log category '%s%n%d 100%' (expected")


def test_null_categories_rejected(fmu_path):
    inst = Instance(fmu_path("VanDerPol")).initialize()
    with pytest.raises(FMICallException):
        inst.fmu.fmi2SetDebugLogging(inst.fmu.component, 1, 2, None)
    assert inst.last_error() == "fmi2SetDebugLogging: categories is NULL but nCategories = 2"


# --- ModelExchange and instance names ------------------------------------------------------------
def _me_bounce(inst):
    f = inst.fmu
    f.enterEventMode()
    f.newDiscreteStates()
    f.enterContinuousTimeMode()
    x = (ctypes.c_double * 2)(-0.01, -4.0)                               # below the floor, falling
    f.setTime(0.45)
    f.setContinuousStates(x, 2)
    assert f.completedIntegratorStep()[0]
    f.enterEventMode()
    f.newDiscreteStates()
    return inst.get("v")


@pytest.mark.parametrize("logging", [False, True])
def test_me_events_respect_logging(fmu_path, logging):
    inst = Instance(fmu_path("BouncingBall"), kind="me", logging=logging).initialize()
    assert _me_bounce(inst) == pytest.approx(2.8)                        # v := -0.7 (-4)
    assert events(inst) == ([("ball.bounce", 0.45)] if logging else [])


class NamedInstance(Instance):
    """Also records the instance name the FMU passes to the logger."""

    def __init__(self, *args, **kwargs):
        self.logged_names = []
        super().__init__(*args, **kwargs)

    def _log(self, status, category, text, instance_name):
        self.logged_names.append(instance_name)
        super()._log(status, category, text, instance_name)


def test_logger_receives_instance_name(fmu_path):
    left = NamedInstance(fmu_path("BouncingBall"), logging=True, name="left").initialize()
    right = NamedInstance(fmu_path("BouncingBall"), logging=False, name="right").initialize()
    steps(left, 0.0, 0.01, 60)
    steps(right, 0.0, 0.01, 60)
    provoke_error(right, 0.6)
    assert left.logged_names == ["left"] and len(events(left)) == 1
    assert right.logged_names == ["right"] and events(right) == []
