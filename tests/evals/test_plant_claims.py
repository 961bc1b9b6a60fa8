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
from smarobot.cosim.calibration import calibrate_actuator, eq14_constants
from smarobot.tools.figures import CURRENTS, bending_force, heating_span, on_off_heating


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


@pytest.mark.parametrize("fit", ["transformation", "every_sample"])
def test_eq14_matches_table_3(actuator, fit):
    """All four printed constants of Eq 14 (Table 3: n1 = 4.4, m1 = 3.7 V, n2 = m2 = 5 V/N^3), on either
    fit of the plant's triangle (docs/model.md, "SMA-2: calibrated to Eq 14")."""
    c = actuator if fit == "transformation" else eq14_constants(actuator["loop"], plateaus=True)
    assert c["n1"] == pytest.approx(4.4, abs=0.2)
    assert c["m1"] == pytest.approx(3.7, abs=0.2)
    assert 5.0 / 1.5 <= c["n2"] <= 5.0 * 1.5
    assert 5.0 / 1.5 <= c["m2"] <= 5.0 * 1.5
    # the constants the paper omits: 0 < n3, m3 < F_max; V(F = 0) >= 0 needs n3 <= (n1/n2)^(1/3)
    for a, b, k in ((c["n1"], c["n2"], c["n3"]), (c["m1"], c["m2"], c["m3"])):
        assert 0 < k < actuator["F_max"] and b > 0
        assert a - b * k**3 >= 0


def test_one_pwm_count_moves_the_tip_by_under_a_millimetre(actuator):
    """The heating branch crosses the working range, 10 -> 60 mm, over the voltage span of Table 3's
    Eq 14 (1.5-2.5 V for n3 in 0.78-0.96 N), so one 8-bit count (6 V/255) is under 1 mm of x on average."""
    (v10, _), (v60, _) = heating_span(actuator["loop"])
    assert 1.5 <= v60 - v10 <= 2.5
    assert 50.0 / (v60 - v10) * 6.0 / 255 < 1.0


def test_hysteresis_heating_above_cooling(actuator):
    loop = actuator["loop"]
    up, down = loop["rising"], ~loop["rising"]
    for x_level in (20.0, 40.0, 60.0):
        v_up = loop["V"][up][np.argmax(loop["x"][up] >= x_level)]
        v_down = loop["V"][down][np.argmax(loop["x"][down] <= x_level)]
        assert v_up - v_down > 0.4


def held_voltage_run(plant, segments, start=None, dt=0.05, names=("x",)):
    """Each (duration, inputs) segment held in turn, from rest; the trace of `names` (of x alone by
    default) after every step."""
    plant.reset(start)
    rows = []
    for duration, inputs in segments:
        for _ in range(int(round(duration / dt))):
            plant.set(inputs)
            plant.step(dt)
            rows.append(plant.get(list(names)))
    rows = np.array(rows)
    return rows[:, 0] if len(names) == 1 else rows.T


def wire_and_backbone_stiffness(plant):
    """(k_tr, k_b min, k_b max) at the tendon [N/m]: the wire along its heating branch at the band's
    middle, 4 A_c C/(l_leg eps_L a_A) with a_A = pi/(A_f - A_s) (docs/model.md), and the backbone's
    S_b/(L d^2) over Table 1's stiffness range."""
    d2, L2, C, A_s, A_f, eps_L, n_legs, d, L = plant.get(
        ["tendon_heat.d", "tendon_heat.L", "tendon_phase.C", "tendon_phase.A_s", "tendon_phase.A_f",
         "tendon_phase.eps_L", "tendon.n_legs", "tendon.d", "bend.L"])
    a_A = np.pi / (A_f - A_s)
    k_tr = 4 * (np.pi * d2**2 / 4) * C / (L2 / n_legs * eps_L * a_A)
    return k_tr, 662.7e-6 / (L * d**2), 895.7e-6 / (L * d**2)


@pytest.mark.parametrize("k_sma3", [0.0, None])
def test_stiffer_backbone_lowers_the_tip_on_a_heating_path(plant, k_sma3):
    """From cold at a held 4.3 V (a monotone heating path), with SMA-3 heated to full austenite first
    (S_b at its maximum) against not heated (S_b at its minimum). The wire along its branch and the
    backbone are two springs: the tip drops by about 1 - (k_tr + k_b)/(k_tr + k_b') of x, 4.3 % (1.9 mm)
    with the calibrated wire's k_tr of 660 N/m against 104 -> 140 N/m. Measured: 43.6 -> 41.4 mm
    without thermal coupling; 43.6 -> 42.3 mm with the default coupling (the hot SMA-3 wires also warm
    the tendon's surroundings by 0.3 K, which heats it along its branch)."""
    start = {} if k_sma3 is None else {"tendon_heat.k_sma3": k_sma3}
    soft = held_voltage_run(plant, [(30.0, {"i_sma3": 0.0}), (120.0, {"V_sma2": 4.3})], start)
    stiff = held_voltage_run(plant, [(30.0, {"i_sma3": 1.2}), (120.0, {"V_sma2": 4.3, "i_sma3": 1.2})], start)
    assert plant.get(["S_b"])[0] == pytest.approx(895.7e-6, abs=0.1e-6)
    k_tr, k_soft, k_stiff = wire_and_backbone_stiffness(plant)
    estimate = soft[-1] * (1 - (k_tr + k_soft) / (k_tr + k_stiff))
    drop = soft[-1] - stiff[-1]
    if k_sma3 == 0.0:
        assert drop == pytest.approx(estimate, rel=0.3)
    else:
        assert 0.3 * estimate < drop < estimate
    assert 35.0 < soft[-1] < 50.0


def pulse_response(plant, current, start=None, volts=4.4, dt=0.05):
    """x - x(150 s) during a 20 s SMA-3 pulse after 150 s at a held voltage and in the 100 s after it,
    x(150 s), and the largest S_b of the pulse."""
    x, s_b = held_voltage_run(plant, [(seconds, {"V_sma2": volts, "i_sma3": i})
                                      for seconds, i in ((150.0, 0.0), (20.0, current), (100.0, 0.0))],
                              start, dt, names=("x", "S_b"))
    k0, k1 = int(150.0 / dt) - 1, int(170.0 / dt)
    return x[k0 + 1:k1] - x[k0], x[k1:] - x[k0], x[k0], s_b.max()


@pytest.mark.parametrize("current", [1.2, 0.8, 0.6])
def test_a_stiffness_pulse_at_a_held_voltage_is_a_reversal(plant, current):
    """At a held 4.4 V (x = 47.0 mm) the wire sits at a reversal point of its heating branch. A 20 s SMA-3
    pulse raises the tendon stress, which lowers theta by about 1 K: a reversal, and the major cooling
    branch is 7 K away (tendon_phase.minor_gap = 1), so xi2 stays frozen and x moves by the elastic
    compliance of wire and backbone, x dk_b/(k_wire + k_b) (measured -0.21 / -0.15 / -0.05 mm); the same
    wire with its branch held both ways (the most a branch can give) moves 9 times as far (-1.87 / -1.37 /
    -0.43 mm). When the stiffness falls again, theta returns to its extreme: x ends within 0.1 mm."""
    during, after, x0, s_peak = pulse_response(plant, current)
    held_during, _, _, _ = pulse_response(plant, current, {"tendon_phase.hold_branch": 1.0})
    d2, L2, E_M, E_A, n_legs, d, L = plant.get(["tendon_heat.d", "tendon_heat.L", "tendon_phase.E_M",
                                                "tendon_phase.E_A", "tendon.n_legs", "tendon.d", "bend.L"])
    xi = held_voltage_run(plant, [(150.0, {"V_sma2": 4.4, "i_sma3": 0.0})], names=("xi2",))[-1]   # where the pulse finds it
    k_wire = n_legs * (xi * E_M + (1 - xi) * E_A) * np.pi * d2**2 / 4 / (L2 / n_legs)
    k_b, dk_b = 662.7e-6 / (L * d**2), (s_peak - 662.7e-6) / (L * d**2)
    elastic = x0 * dk_b / (k_wire + k_b)
    assert -during.min() == pytest.approx(elastic, rel=0.35)
    assert held_during.min() < 4 * during.min()
    assert abs(after[-1]) < 0.1
