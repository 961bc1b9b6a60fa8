"""The references as blocks of time (step, square, sine, expr), the stiffness reference and the
on-off schedule, through the native adapter."""

import math

import pytest

from smarobot.controllers import ControllerError, on_off_stiffness, position_reference, stiffness_reference
from smarobot.cosim.blocks import native

REL = 1e-12


class Ref:
    """A reference block as a function of t: r(t) -> its outputs as a tuple."""

    def __init__(self, block):
        self.native = native(block)

    def step(self, t, u):
        return self.native.step(t, u)

    def __call__(self, t):
        y = self.step(t, {})
        return tuple(y.values()) if len(y) > 1 else next(iter(y.values()))


def PositionReference(**settings):            # noqa: N802  (the former class, for the assertions below)
    return Ref(position_reference(**settings))


def StiffnessReference(segments=(), initial=None):     # noqa: N802
    return Ref(stiffness_reference(segments, initial))


def OnOffStiffness(pulses=()):                 # noqa: N802
    return Ref(on_off_stiffness(pulses))


# -- step ---------------------------------------------------------------------------------------

def test_step_reference():
    r = PositionReference(kind="step", at=10.0, value=50.0, initial=5.0)
    assert r(9.95) == (5.0, 0.0, 0.0)
    assert r(10.0) == (50.0, 0.0, 0.0)
    assert r.step(30.0, {}) == {"x_ref": 50.0, "x_ref_dot": 0.0, "x_ref_ddot": 0.0}


def test_step_defaults():
    r = PositionReference()
    assert (r(9.999)[0], r(10.0)[0]) == (0.0, 50.0)


# -- square -------------------------------------------------------------------------------------

SQUARE = ((10.0, 80.0, 30.0), (80.0, 150.0, 60.0))


def test_square_levels():
    r = PositionReference(kind="square", segments=SQUARE)
    assert r(5.0) == (0.0, 0.0, 0.0)
    assert r(10.0) == (30.0, 0.0, 0.0)
    assert r(79.99) == (30.0, 0.0, 0.0)
    assert r(80.0) == (60.0, 0.0, 0.0)      # a segment's start belongs to it
    assert r(149.99) == (60.0, 0.0, 0.0)


def test_square_end_of_last_segment_is_inclusive():
    r = PositionReference(kind="square", segments=SQUARE)
    assert r(150.0) == (60.0, 0.0, 0.0)
    assert r(150.01) == (0.0, 0.0, 0.0)


def test_square_from_lists():
    r = PositionReference(kind="square", segments=[[0.0, 1.0, 7.0]])
    assert r.native.params == {"start_0": 0.0, "stop_0": 1.0, "level_0": 7.0}
    assert r(0.5)[0] == 7.0 and r(1.0)[0] == 7.0 and r(1.5)[0] == 0.0


# -- sine ---------------------------------------------------------------------------------------

SINE = ((10.0, 100.0, 40.0, 10.0, 1 / 120), (100.0, 200.0, 40.0, 10.0, 1 / 80))


def test_sine_before_first_segment_is_initial():
    r = PositionReference(kind="sine", segments=SINE, initial=20.0)
    assert r(5.0) == (20.0, 0.0, 0.0)


def test_sine_first_segment_and_analytic_derivatives():
    r = PositionReference(kind="sine", segments=SINE, initial=20.0)
    w = 2 * math.pi / 120
    a = w * (50.0 - 10.0)                  # phase 0 at the start of the first segment
    x, dx, ddx = r(50.0)
    assert x == pytest.approx(40.0 + 10.0 * math.sin(a), rel=REL)
    assert dx == pytest.approx(10.0 * w * math.cos(a), rel=REL)
    assert ddx == pytest.approx(-10.0 * w * w * math.sin(a), rel=REL)


def test_sine_phase_continuous_across_segments():
    r = PositionReference(kind="sine", segments=SINE, initial=20.0)
    phase1 = 2 * math.pi / 120 * 90.0      # 1.5 pi accumulated over the first segment
    w2 = 2 * math.pi / 80
    a = phase1 + w2 * (150.0 - 100.0)
    x, dx, ddx = r(150.0)
    assert x == pytest.approx(40.0 + 10.0 * math.sin(a), rel=REL)
    assert dx == pytest.approx(10.0 * w2 * math.cos(a), rel=REL)
    assert ddx == pytest.approx(-10.0 * w2 * w2 * math.sin(a), rel=REL)
    # at the switch: sin(1.5 pi) = -1 on both sides
    assert r(100.0)[0] == pytest.approx(30.0, rel=REL)
    assert r(100.0 - 1e-9)[0] == pytest.approx(30.0, abs=1e-9)


# -- expr ---------------------------------------------------------------------------------------

FIG10 = "45 + 15*sin(0.01*pi*(t - 10))"


@pytest.mark.parametrize("t", [10.0, 35.0, 60.0, 123.4])
def test_expr_reference_and_derivatives(t):
    r = PositionReference(kind="expr", expr=FIG10, start=10.0, initial=30.0)
    w = 0.01 * math.pi
    x, dx, ddx = r(t)
    assert x == pytest.approx(45 + 15 * math.sin(w * (t - 10)), rel=REL)
    assert dx == pytest.approx(15 * w * math.cos(w * (t - 10)), rel=REL, abs=1e-15)
    assert ddx == pytest.approx(-15 * w * w * math.sin(w * (t - 10)), rel=REL, abs=1e-15)


def test_expr_values_written_out():
    r = PositionReference(kind="expr", expr=FIG10, start=10.0, initial=30.0)
    assert r(10.0) == pytest.approx((45.0, 0.15 * math.pi, 0.0), rel=REL, abs=1e-15)
    assert r(60.0) == pytest.approx((60.0, 0.0, -15 * (0.01 * math.pi) ** 2), rel=REL, abs=1e-15)


def test_expr_before_start_is_initial():
    r = PositionReference(kind="expr", expr=FIG10, start=10.0, initial=30.0)
    assert r(9.99) == (30.0, 0.0, 0.0)


def test_expr_with_min_has_derivatives():
    """min/max/abs are allowed in expressions; the reference must still give its derivatives."""
    r = PositionReference(kind="expr", expr="45 + min(t, 3)")
    assert r(1.0) == pytest.approx((46.0, 1.0, 0.0), rel=REL)
    assert r(7.0) == pytest.approx((48.0, 0.0, 0.0), rel=REL)


def test_expr_rejects_code():
    with pytest.raises(ControllerError, match="reference expr: .*is not allowed"):
        PositionReference(kind="expr", expr="__import__('os')")


# -- kinds --------------------------------------------------------------------------------------

def test_unknown_kind():
    with pytest.raises(ControllerError, match="'ramp'"):
        PositionReference(kind="ramp")


def test_segments_of_the_wrong_width():
    with pytest.raises(ControllerError, match=r"reference kind 'square': segments must be .*\[start, stop, level\]"):
        PositionReference(kind="square", segments=[[0.0, 1.0]])


def test_a_formula_is_compiled_once_per_text():
    from smarobot.controllers.references import expr_reference_class

    assert expr_reference_class(FIG10) is expr_reference_class(FIG10)


# -- stiffness ----------------------------------------------------------------------------------

EQ37 = ((10.0, 80.0, "667"), (80.0, 172.0, "750 + 10*sin(0.1*t)"),
        (172.0, 350.0, "750 + 100*sin(0.05*(t - 172))"))


def test_stiffness_reference_eq37_in_n_m2():
    r = StiffnessReference(segments=EQ37)
    assert r(20.0) == pytest.approx(667e-6, rel=REL)
    assert r(100.0) == pytest.approx((750 + 10 * math.sin(10.0)) * 1e-6, rel=REL)
    assert r(172.0) == pytest.approx(750e-6, rel=REL)
    assert r(200.0) == pytest.approx((750 + 100 * math.sin(0.05 * 28.0)) * 1e-6, rel=REL)
    assert r.step(200.0, {}) == {"S_d": r(200.0)}


def test_stiffness_reference_initial_outside_segments():
    r = StiffnessReference(segments=EQ37)
    assert r(5.0) == pytest.approx(662.7e-6, rel=REL)
    assert r(400.0) == pytest.approx(662.7e-6, rel=REL)
    assert StiffnessReference(initial=700.0)(0.0) == pytest.approx(700e-6, rel=REL)


# -- on-off -------------------------------------------------------------------------------------

def test_on_off_pulses():
    r = OnOffStiffness(pulses=((100.0, 120.0, 1.2), (220.0, 240.0, 0.8)))
    assert [r(t) for t in (0.0, 99.99, 100.0, 119.99, 120.0, 230.0, 240.0)] == \
        [0.0, 0.0, 1.2, 1.2, 0.0, 0.8, 0.0]
    assert r.step(110.0, {}) == {"i_sma3": 1.2}
    assert OnOffStiffness()(50.0) == 0.0
