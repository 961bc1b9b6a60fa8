"""A loop with no gain is open, not "stable": the plant's gain on a held branch or inside a minor
loop is rounding noise, and a controller linearised inside its deadband has none (issue 17)."""

import control as ct
import numpy as np
import pytest

from smarobot.analysis import loops as an

DT = 0.05
PLANT = ct.c2d(ct.tf([35.0], [2.0, 2.5, 1.0]), DT, "zoh")        # K_x = 35 mm/V, two lags


@pytest.mark.parametrize("gain", [0.0, -1.88e-16, 3e-10, float("nan")])
def test_a_plant_with_no_gain_leaves_the_loop_open(gain):
    r = an.loop_verdict(PLANT, ct.tf([0.05], [1.0], DT), gain)
    assert r == {"status": "open", "stable": False, "note": an.OPEN_PLANT}


def test_the_plant_gain_is_its_peak_not_its_dc_gain():
    """Rounding noise has none; two lags have their DC gain; an integrator (DC gain infinite, which
    linearize.second_order reports as K_x = 0) has a gain."""
    assert not an.plant_has_gain(an.peak_gain(ct.ss(ct.tf([-1.88e-16], [4.0, 4.5, 1.0]))))
    assert an.peak_gain(ct.ss(ct.tf([35.0], [2.0, 2.5, 1.0]))) == pytest.approx(35.0, rel=1e-3)
    integrator = ct.ss(ct.tf([2.0], [1.0, 0.0]))
    assert an.plant_has_gain(an.peak_gain(integrator)) and an.peak_gain(integrator) == pytest.approx(2e3, rel=1e-9)


def test_a_controller_with_no_gain_leaves_the_loop_open():
    r = an.loop_verdict(PLANT, ct.tf([0.0], [1.0, -1.0], DT), 35.0)
    assert r == {"status": "open", "stable": False, "note": an.OPEN_CONTROLLER}


def test_a_closed_loop_gets_its_verdict_and_margins():
    r = an.loop_verdict(PLANT, ct.tf([0.05], [1.0], DT), 35.0)
    assert r["status"] == "stable" and 0 < r["spectral_radius"] < 1 and np.isfinite(r["phase_margin_deg"])
    # the same verdict as the characteristic polynomial's, and unstable far above the gain margin
    assert an._stable(PLANT, ct.tf([0.05], [1.0], DT))
    gain = 0.05 * 10 ** (r["gain_margin_db"] / 20)
    assert an.loop_verdict(PLANT, ct.tf([1.5 * gain], [1.0], DT), 35.0)["status"] == "unstable"
    assert not an._stable(PLANT, ct.tf([1.5 * gain], [1.0], DT))


def test_a_stable_range_is_none_when_nothing_is_stable():
    assert an.stable_range([1.0, 2.0, 3.0], [False, None, False]) is None
    assert an.stable_range([1.0, 2.0, 3.0], [True, True, None]) == (1.0, 2.0)


def test_what_the_report_does_with_each_kind_of_controller():
    """A sampled block is linearised (its first free gain swept); a plain-Python controller and a
    block that is not sampled are listed with the reason."""
    from smarobot.analysis.report import PLAIN, _describe
    from smarobot.controllers import Controller, TimeDelayController
    from smarobot.controllers.references import StepReference

    class Gain(Controller):
        inputs, outputs = ("x_meas",), ("V_sma2",)

    assert _describe(TimeDelayController) == {"class": "TimeDelayController", "origin": "TimeDelayController",
                                              "linearisable": True, "note": None, "gain": "B"}
    assert _describe(Gain)["note"] == PLAIN == "not linearisable (a plain-Python controller)"
    assert _describe(StepReference)["note"] == "not linearisable (a block that is not a sampled block)"
