"""The paper's statements about the plant, asserted on the compiled SoftRobot FMU.

Table 1 / section 2: S_b spans 662-895e-6 N m^2; Fig. 3: on-off heating 10-30 s at 0.4-0.8 A
gives minor loops (xi3 never reaches 0), at 1.0 and 1.2 A major loops. Section 2: the working
space is x <= 70 mm. Fig. 5 / Eq 14: inflection voltages n1 = 4.4 V, m1 = 3.7 V. Section 3.3:
a stiffer backbone lowers the tip on a heating path; at a held voltage a stiffness pulse is a
reversal of the wire's hysteresis and moves the tip by its elastic compliance only (docs/reading.md).
"""

import numpy as np
import pytest

from smarobot.fmu.build import build_fmu
from smarobot.cosim.plant import FmuPlant
from smarobot.models.soft_robot import SoftRobot
from smarobot.cosim.calibration import calibrate_actuator
from smarobot.tools.figures import CURRENTS, bending_force, on_off_heating


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    path = build_fmu(SoftRobot(), tmp_path_factory.mktemp("plant") / "SoftRobot.fmu")
    with FmuPlant(path) as p:
        yield p


@pytest.fixture(scope="module")
def heating_runs(plant):
    return {i: on_off_heating(plant, i) for i in CURRENTS}


def test_bending_stiffness_spans_table_1(plant):
    plant.reset()
    s_min = plant.get(["S_b"])[0]
    for _ in range(400):                                  # 1.2 A for 20 s: full austenite
        plant.set({"i_sma3": 1.2})
        plant.step(0.05)
    s_max = plant.get(["S_b"])[0]
    assert s_min == pytest.approx(662.7e-6, abs=0.05e-6)
    assert s_max == pytest.approx(895.7e-6, abs=0.05e-6)


@pytest.mark.parametrize("current", CURRENTS)
def test_fig3_minor_and_major_loops(heating_runs, current):
    r = heating_runs[current]
    xi_min = r["xi3"].min()
    if current <= 0.8:
        assert xi_min > 0.05, "a minor loop never completes the transformation"
    else:
        assert xi_min == 0.0
    after = r["time"] >= 30.0
    assert np.all(np.diff(r["T3"][after]) <= 1e-9)            # cooling once the current is off
    assert r["xi3"][-1] > 0.99                                   # back to martensite by 115 s
    assert r["T3"].max() < 60.0


def test_fig3_temperatures_and_fractions_increase_with_current(heating_runs):
    t_max = [heating_runs[i]["T3"].max() for i in CURRENTS]
    xi_min = [heating_runs[i]["xi3"].min() for i in CURRENTS]
    assert np.all(np.diff(t_max) > 0)
    assert np.all(np.diff(xi_min[:5]) < 0)


def test_fig3_bending_forces_follow_eq10(heating_runs):
    """F_d at 30/60/90 deg is bounded by the stiffness range: 0.434-0.586, 0.867-1.172, 1.301-1.759 N."""
    for beta, (lo, hi) in zip((30, 60, 90), ((0.434, 0.586), (0.867, 1.172), (1.301, 1.759))):
        for r in heating_runs.values():
            f = bending_force(r["S_b"], beta)
            assert lo - 1e-3 <= f.min() and f.max() <= hi + 1e-3
        assert bending_force(heating_runs[1.2]["S_b"], beta).max() == pytest.approx(hi, abs=1e-3)


@pytest.fixture(scope="module")
def actuator(plant):
    return calibrate_actuator(plant)


def test_tip_reaches_the_working_space(actuator):
    assert 65.0 <= actuator["x_max"] <= 72.5      # 70 mm working space; 72.5 mm is the arc's limit


def test_eq14_inflection_voltages(actuator):
    assert actuator["n1"] == pytest.approx(4.4, abs=0.1)
    assert actuator["m1"] == pytest.approx(3.7, abs=0.1)
    # the constants the paper omits: 0 < n3, m3 < F_max; V(F = 0) >= 0 needs n3 <= (n1/n2)^(1/3)
    for a, b, c in ((actuator["n1"], actuator["n2"], actuator["n3"]), (actuator["m1"], actuator["m2"], actuator["m3"])):
        assert 0 < c < actuator["F_max"] and b > 0
        assert a - b * c**3 >= 0


def test_hysteresis_heating_above_cooling(actuator):
    loop = actuator["loop"]
    up, down = loop["rising"], ~loop["rising"]
    for x_level in (20.0, 40.0, 60.0):
        v_up = loop["V"][up][np.argmax(loop["x"][up] >= x_level)]
        v_down = loop["V"][down][np.argmax(loop["x"][down] <= x_level)]
        assert v_up - v_down > 0.4


def held_voltage_run(plant, segments, start=None, dt=0.05):
    """x after each (duration, inputs) segment, from rest; returns the x trace."""
    plant.reset(start)
    xs = []
    for duration, inputs in segments:
        for _ in range(int(round(duration / dt))):
            plant.set(inputs)
            plant.step(dt)
            xs.append(plant.get(["x"])[0])
    return np.array(xs)


@pytest.mark.parametrize("k_sma3, lower", [(0.0, 6.0), (None, 2.0)])
def test_stiffer_backbone_lowers_the_tip_on_a_heating_path(plant, k_sma3, lower):
    """From cold at a held 4.3 V (a monotone heating path), with SMA-3 heated to full austenite first
    (S_b at its maximum) against not heated (S_b at its minimum). Measured: 37.7 -> 29.6 mm by the
    stiffness alone (no thermal coupling), 37.7 -> 33.8 mm with the default coupling (the hot SMA-3
    wires also warm the tendon's surroundings by 0.3 K). The stiffness effect is the stress shift of the
    transformation: the same temperature is a lower theta under the stiffer backbone's larger stress."""
    start = {} if k_sma3 is None else {"tendon_heat.k_sma3": k_sma3}
    soft = held_voltage_run(plant, [(30.0, {"i_sma3": 0.0}), (120.0, {"V_sma2": 4.3})], start)
    stiff = held_voltage_run(plant, [(30.0, {"i_sma3": 1.2}), (120.0, {"V_sma2": 4.3, "i_sma3": 1.2})], start)
    assert plant.get(["S_b"])[0] == pytest.approx(895.7e-6, abs=0.1e-6)
    assert lower < soft[-1] - stiff[-1] < 15.0
    assert 30.0 < soft[-1] < 45.0


@pytest.mark.parametrize("current", [1.2, 0.8, 0.6])
def test_a_stiffness_pulse_at_a_held_voltage_is_a_reversal(plant, current):
    """At a held 4.3 V the wire sits at a reversal point of its heating branch. A 20 s SMA-3 pulse
    raises the tendon stress, which lowers theta: a reversal, so xi2 is frozen and x moves only by the
    elastic compliance of wire and backbone while the pulse is on (measured -0.21, -0.14, -0.03 mm).
    When the stiffness falls again theta returns to its extreme, now slightly beyond it because the
    SMA-3 heat has warmed the tendon by 0.08-0.28 K: x ends 0.14-0.30 mm higher. (The old rule,
    branch by the sign of dT/dt, moved x by -7.1, -5.2 and -2.0 mm along the heating branch.)"""
    hold = {"V_sma2": 4.3, "i_sma3": 0.0}
    x = held_voltage_run(plant, [(150.0, hold), (20.0, {"V_sma2": 4.3, "i_sma3": current}), (100.0, hold)])
    k0, k1 = int(150.0 / 0.05) - 1, int(170.0 / 0.05)
    during, after = x[k0 + 1:k1] - x[k0], x[k1:] - x[k0]
    assert -0.5 < during.min() and during.max() < 0.1
    assert 0.0 < after[-1] < 0.5
