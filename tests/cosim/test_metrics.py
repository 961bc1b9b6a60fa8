"""Scenario metrics: on the true position x (x_meas as a second metric), settling that never comes,
and the tie band of one ADC step of the flex-sensor reading."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from smarobot.cosim import metrics as M
from smarobot.cosim.master import Result

DT = 0.05
SENSOR = {"flex.adc_bits": 12.0, "flex.adc_ref": 5.0, "flex.V_min": 2.66, "flex.V_max": 2.32, "flex.N1": 9.5,
          "flex.N2": 1.55, "flex.x_s": 74.0}           # models/sensors.py FlexSensor's defaults


def settle(e, window=(0.0, 70.0), tol=2.0):
    t = DT * np.arange(int(round((window[1] - window[0]) / DT))) + window[0]
    return M.settling_time(t, np.abs(e(t - window[0])), tol, window)


def test_settling_is_the_time_after_which_the_error_stays_in_its_band():
    assert settle(lambda t: 20 * np.exp(-t / 5)) == pytest.approx(5 * math.log(10) + DT, abs=DT)
    assert settle(lambda t: 0.5 + 0 * t) == 0.0


def test_settling_that_never_comes_is_never_not_the_windows_end():
    """Issue 15: Fig. 7's settling was 69.75 s in a 70 s window (the reading entered the band for the
    last 5 samples). Outside the band at the end, or inside only for the last tenth: never."""
    assert settle(lambda t: 3.0 + 0 * t) == math.inf
    assert settle(lambda t: np.where(t < 69.75, 3.0, 1.0)) == math.inf
    assert settle(lambda t: np.where(t < 63.5, 3.0, 1.0)) == math.inf          # 6.5 s < 7 s, a tenth
    assert settle(lambda t: np.where(t < 62.5, 3.0, 1.0)) == pytest.approx(62.5)
    assert settle(lambda t: np.where(t > 60, 3.0, 1.0)) == math.inf            # leaves the band at the end
    assert settle(lambda t: np.where(t > 30, np.nan, 1.0)) == math.inf


def test_one_adc_step_in_mm_follows_the_sensors_slope():
    """LSB 5 V / 4096 over |dV/dx| of V = V_min + (V_max - V_min) tan(N2 x/x_s)/N1: about 1.07 mm
    at 30 mm (docs/claims.md: 'about 1 mm'), 0.16 mm at 60 mm; four times that at 10 bits."""
    def volts(x):                                          # the sensor's forward Eq 34
        return 2.66 + (2.32 - 2.66) * np.tan(1.55 * x / 74.0) / 9.5
    for x, expected in ((30.0, 1.0657), (60.0, 0.1554)):
        slope = abs(volts(x + 1e-4) - volts(x - 1e-4)) / 2e-4
        assert M.adc_step(SENSOR, x) == pytest.approx(5.0 / 4096 / slope, rel=1e-6)
        assert M.adc_step(SENSOR, x) == pytest.approx(expected, rel=1e-3)
    assert M.adc_step({**SENSOR, "flex.adc_bits": 10.0}, 30.0) == pytest.approx(4 * 1.0657, rel=1e-3)
    assert M.adc_step({**SENSOR, "flex.adc_bits": 0.0}, [30.0]).tolist() == [0.0]


class FakePlant:
    vr = dict.fromkeys(M.SENSOR_VARIABLES)

    def get(self, names):
        return np.array([SENSOR[n] for n in names])


def test_metrics_are_on_the_true_position_and_again_on_the_reading():
    t = DT * np.arange(2001)
    ref = np.where(t >= 10, 30.0, 0.0)
    x = ref - np.where(t >= 10, 20 * np.exp(-(t - 10) / 3), 0.0)
    meas = x + 1.0                                         # the reading one ADC step off
    res = Result(t, {"x": x, "x_meas": meas, "x_ref": ref}, {})
    sc = SimpleNamespace(metrics=[SimpleNamespace(kind="rms_error", window=(60.0, 100.0), name="rms"),
                                  SimpleNamespace(kind="max_min_error", window=(60.0, 100.0), name="mm"),
                                  SimpleNamespace(kind="settling_time", window=(10.0, 100.0), name="s",
                                                  tolerance=0.5)])
    m = M.compute_metrics(sc, res, FakePlant())
    assert m["rms"] == pytest.approx(0.0, abs=1e-6) and m["rms (x_meas)"] == pytest.approx(1.0)
    assert m["mm (x_meas)"] == pytest.approx([1.0, 1.0], abs=1e-5)
    assert m["s"] == pytest.approx(3 * math.log(40) + DT, abs=DT) and m["s (x_meas)"] == math.inf
    ties = M.tie_bands(sc, res, FakePlant())
    assert ties["rms"] == pytest.approx(1.0657, rel=1e-3) and ties["mm"] == pytest.approx([1.0657] * 2, rel=1e-3)
    assert ties["s"]["band"] == pytest.approx(1.0657, rel=1e-3)
    assert ties["s"]["early"] < m["s"] < ties["s"]["late"]
    # far up the sensor's range the step is below the 0.1 mm floor
    high = Result(t, {"x": x + 40, "x_meas": meas + 40, "x_ref": ref + 40}, {})
    assert M.tie_bands(sc, high, FakePlant())["rms"] == pytest.approx(M.TIE_FLOOR)
