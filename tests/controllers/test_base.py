"""Controller base: with_params validation, copies, saturation helpers."""

import math

import pytest

from smarobot.controllers import (POSITION_CONTROLLERS, Controller, ControllerError, EstimatedForceController,
                                  IncrementalPI, StiffnessSmcRbf, TimeDelayController)
from smarobot.controllers.base import sat, saturate


@pytest.mark.parametrize("cls", [EstimatedForceController, TimeDelayController, IncrementalPI, StiffnessSmcRbf])
def test_unknown_parameter_is_named(cls):
    with pytest.raises(ControllerError, match=rf"{cls.__name__} has no parameter 'qq'"):
        cls().with_params(qq=1.0)


def test_unknown_parameter_lists_known_ones():
    with pytest.raises(ControllerError) as info:
        TimeDelayController().with_params(qq=1.0)
    assert "(parameters: dt, B, lam, zeta, V_min, V_max, u_start)" in str(info.value)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_rejected(value):
    with pytest.raises(ControllerError, match=r"EstimatedForceController\.q: expected a finite number"):
        EstimatedForceController().with_params(q=value)


@pytest.mark.parametrize("value", ["3.7", None, True, [1.0]])
def test_non_number_rejected(value):
    with pytest.raises(ControllerError, match=r"TimeDelayController\.B"):
        TimeDelayController().with_params(B=value)


def test_tuple_parameter_needs_a_list():
    with pytest.raises(ControllerError, match=r"EstimatedForceController\.centres: expected a list"):
        EstimatedForceController().with_params(centres=5)


def test_with_params_returns_a_changed_copy():
    c = TimeDelayController()
    d = c.with_params(B=0.01, lam=2)
    assert (c.B, c.lam) == (2.2e-2, 0.5)
    assert (d.B, d.lam) == (0.01, 2)
    # d's first output: 0.01*(lam zeta e) = 0.01*(2*0.2*10)
    assert d.step(0.0, {"x_ref": 10.0, "x_ref_dot": 0.0, "x_ref_ddot": 0.0, "x_meas": 0.0})["V_sma2"] == \
        pytest.approx(0.04, rel=1e-12)


def test_with_params_converts_lists_to_tuples():
    c = EstimatedForceController().with_params(centres=[[0.0, 0.0], [1.0, 1.0]])
    assert c.centres == ((0.0, 0.0), (1.0, 1.0))
    assert len(c.rbf.W) == 2


def test_with_params_copy_has_fresh_state():
    c = IncrementalPI()
    c.step(0.0, {"x_ref": 30.0, "x_ref_dot": 0.0, "x_meas": 0.0})
    d = c.with_params(kd=0.0)
    assert (d.pwm, d.integral, d.x_prev) == (0.0, 0.0, None)


def test_position_controllers_registry():
    assert POSITION_CONTROLLERS == {"estimated_force": EstimatedForceController, "tde": TimeDelayController,
                                    "pi": IncrementalPI}


def test_parameter_names():
    assert IncrementalPI.parameter_names() == ["dt", "kp", "ki", "kd"]


def test_base_step_not_implemented():
    with pytest.raises(NotImplementedError):
        Controller().step(0.0, {})


def test_saturate_and_sat():
    assert [saturate(v, 0.0, 6.0) for v in (-1.0, 0.0, 3.2, 6.0, 7.5)] == [0.0, 0.0, 3.2, 6.0, 6.0]
    assert [sat(v) for v in (-2.0, -0.25, 0.0, 0.75, 1.5)] == [-1.0, -0.25, 0.0, 0.75, 1.0]
