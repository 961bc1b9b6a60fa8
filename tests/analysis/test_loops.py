"""Loop analysis: Eq 31, the discrete TDE loop, the controllers' linear models against their
time-domain implementations, the plant linearised from its FMU, and analysis against simulation."""

import math
import subprocess
import sys
from pathlib import Path

import control as ct
import numpy as np
import pytest
from scipy.optimize import brentq

from smarobot.analysis import loops as an
from smarobot.analysis import tde as tde_loop
from smarobot.analysis.linearize import OperatingPointError, linearize, operating_point, second_order
from smarobot.controllers import FlexSensorReader
from smarobot.cosim.blocks import native
from smarobot.cosim.plant import FmuPlant
from smarobot.fmu.build import build_fmu
from smarobot.models.soft_robot import HELD_BRANCH, SoftRobot

ROOT = Path(__file__).resolve().parents[2]


def test_eq31_error_dynamics():
    r = an.error_dynamics(0.5, 0.2)
    assert sorted(p.real for p in r["poles"]) == pytest.approx([-0.5, -0.2])
    assert (r["K_D"], r["K_P"]) == (pytest.approx(0.7), pytest.approx(0.1))
    assert r["natural_frequency"] == pytest.approx(math.sqrt(0.1))              # w_n^2 = lambda zeta
    assert r["damping_ratio"] == pytest.approx(0.7 / (2 * math.sqrt(0.1)))      # 1.107: overdamped
    # step response of 0.1/((s + 0.5)(s + 0.2)): 1 - (5/3) e^-0.2t + (2/3) e^-0.5t
    y = lambda t: 1 - 5 / 3 * math.exp(-0.2 * t) + 2 / 3 * math.exp(-0.5 * t)  # noqa: E731
    for key, band in (("settling_time_2pct", 0.02), ("settling_time_5pct", 0.05)):
        exact = brentq(lambda t: 1 - y(t) - band, 1.0, 100.0)
        assert r[key] == pytest.approx(exact, abs=0.5)


def test_tde_error_recursion_condition():
    assert [tde_loop.tde_error_recursion(g)["bounded"] for g in (0.01, 1.0, 1.99, 2.01, -0.1)] == \
        [True, True, True, False, False]


@pytest.mark.parametrize("L, lo, hi", [(0.001, 0.001, 1.998), (0.1, 0.015, 1.863), (0.5, 0.082, 1.381),
                                       (1.0, 0.213, 0.855)])
def test_sampled_tde_stable_gamma_range(L, lo, hi):
    """docs/reading.md section 3's sampled-data check of the ZOH double integrator (the TDE law from its
    declaration)."""
    g = tde_loop.tde_gamma_range(L, {"lam": 0.5, "zeta": 0.2})
    assert g[0] == pytest.approx(lo, abs=2e-3) and g[1] == pytest.approx(hi, abs=2e-3)


@pytest.mark.parametrize("L", [0.001, 0.05, 0.5])
def test_tde_law_from_the_declaration_is_eq32(L):
    """The linearised declaration equals Eq 32 written out: B_bar [(z-1)^2 + K_D L z(z-1) + K_P L^2 z^2]/(L^2 z(z-1)),
    and the ZOH double-integrator polynomial z(z-1)^3 + (gamma/2)(z+1)[...]."""
    lam, zeta = 0.3, 0.7
    K_D, K_P = lam + zeta, lam * zeta
    N, D = tde_loop.tde_law(L, {"lam": lam, "zeta": zeta})
    closed = np.array([1.0 + K_D * L + K_P * L**2, -2.0 - K_D * L, 1.0])
    np.testing.assert_allclose(N, closed / L**2, rtol=1e-12)
    np.testing.assert_allclose(D, [1.0, -1.0, 0.0], atol=1e-15)
    p = tde_loop.tde_characteristic_polynomial(0.8, L, {"lam": lam, "zeta": zeta})
    by_hand = np.array([1.0, -3.0, 3.0, -1.0, 0.0]) + 0.8 * np.concatenate([[0.0], 0.5 * np.polymul([1, 1], closed)])
    np.testing.assert_allclose(p / p[0], by_hand, rtol=1e-9, atol=1e-12)
    # linear in B_bar: the law at 0.3 is 0.3 times the law at 1
    c3 = an.controller_tf("tde", L, {"B": 0.3, "lam": lam, "zeta": zeta})
    np.testing.assert_allclose(np.squeeze(c3.num[0][0]) / np.squeeze(c3.den[0][0])[0], 0.3 * N, rtol=1e-12)


def _native_step(name, dt, lin, signal, scale, V_op, step, n=60, k_step=5):
    """The controller run natively (cosim/blocks.py) from its operating point, x_meas stepped by `step`
    at sample k_step: the command (in volts) minus its value at the operating point."""
    cls, params = an._controller_class(name)
    if "u_start" in cls.params:           # TDE takes u(k-1) of its first sample from a parameter
        params["u_start"] = V_op
    c = native(cls(start=lin.memories), dt, **params)
    out = []
    for k in range(n):
        u = dict(lin.values)
        if k >= k_step:
            u["x_meas"] += step
        out.append(c.step(k * dt, u)[signal] * scale)
    out = np.array(out)
    return out - out[0]


@pytest.mark.parametrize("name", ["tde", "tde_filtered", "estimated_force_smc", "estimated_force", "pi"])
def test_linearisation_against_simulation(name):
    """A small step on x_meas through the native adapter against the linear model's step response, at
    the operating point (x = 35 mm, the command at 3.5 V), with every saturation as declared (inactive
    there); the transfer function in lowest terms has the same response as the full state-space model."""
    dt, n, k0, step = 0.05, 60, 5, 1e-4
    lin, signal, scale = an.controller_linearisation(name, dt, x_op=35.0, V_op=3.5)
    nonlin = _native_step(name, dt, lin, signal, scale, 3.5, step, n, k0)
    assert np.all(nonlin[:k0] == 0.0)                              # the operating point is a steady state
    t = dt * np.arange(n - k0)
    full = ct.forced_response(lin.siso("x_meas", signal, scale), T=t, U=np.full(n - k0, step)).outputs
    np.testing.assert_allclose(nonlin[k0:], full, rtol=1e-6, atol=1e-9 * np.max(np.abs(full)))
    tf = lin.tf("x_meas", signal, scale)
    reduced = ct.forced_response(tf, T=t, U=np.full(n - k0, step)).outputs
    np.testing.assert_allclose(reduced, full, rtol=1e-9, atol=1e-12 * np.max(np.abs(full)))
    assert abs(nonlin[-1]) > 1e-6                                  # the step moved the command


def test_transfer_functions_in_lowest_terms():
    """Uncontrollable and unobservable memories are cancelled exactly: the estimated-force controller's
    memories (9 RBF weights) leave the RBF's integrator at 1 and the low-pass's double pole (0 without it); the PI's pole at 1 (and
    the printed Eq 33's double pole) is exact; without learning (alpha = 0) the weights drop out."""
    a = 0.075 / (0.075 + 0.05)                 # the two stages of the low-pass on x_meas for de/dt
    ef = an.controller_tf("estimated_force", 0.05)
    np.testing.assert_allclose(np.squeeze(ef.den[0][0]), np.polymul([1.0, -1.0], [1.0, -2 * a, a * a]), atol=1e-12)
    printed = an.controller_tf("estimated_force", 0.05, {"tau_f": 0.0})
    np.testing.assert_allclose(np.squeeze(printed.den[0][0]), [1.0, -1.0, 0.0], atol=1e-15)
    smc = an.controller_tf("estimated_force_smc", 0.05, {"tau_f": 0.0})
    np.testing.assert_allclose(np.squeeze(smc.den[0][0]), [1.0, 0.0], atol=1e-15)
    pi = an.controller_tf("pi", 0.05)       # the velocity form: one integrator, k_p + k_i dt, -k_p
    np.testing.assert_allclose(np.squeeze(pi.den[0][0]), [1.0, -1.0], atol=1e-15)
    kp, ki = (an.controller_params("pi", 0.05).kp, an.controller_params("pi", 0.05).ki)
    num = np.squeeze(pi.num[0][0])                   # in V per mm (V_supply/255 per count)
    assert num[0] / num[1] == pytest.approx(-(kp + ki * 0.05) / kp, rel=1e-12)
    printed = an.controller_tf("pi", 0.05, {"velocity": 0.0})     # Eq 33 as printed: a double integrator
    np.testing.assert_allclose(np.squeeze(printed.den[0][0]), [1.0, -2.0, 1.0], atol=1e-15)
    c = an.controller_params("estimated_force", 0.05)
    # the SMC part of Eq 21 inside the boundary layer with de/dt by a backward difference
    gain = c.psi * (c.q + c.eps / c.delta)
    np.testing.assert_allclose(np.squeeze(smc.num[0][0]), [gain * (c.c + 1 / 0.05), -gain / 0.05], rtol=1e-12)


def test_linearisation_refuses_a_saturated_operating_point():
    with pytest.raises(an.AnalysisError, match="TimeDelayController: the operating point sits on the kink"):
        an.controller_tf("tde", 0.05, V_op=6.0)                  # the command at V_max
    assert an.controller_tf("tde", 0.05, V_op=5.9) is not None     # just inside: fine


def test_unknown_controller_and_bad_dt():
    with pytest.raises(an.AnalysisError, match="no linear model for controller 'lqr'"):
        an.controller_tf("lqr", 0.05)
    with pytest.raises(an.AnalysisError, match="dt must be a positive number of seconds, got 0"):
        an.controller_tf("tde", 0)
    with pytest.raises(an.AnalysisError, match="FlexSensorReader.*not a sampled block"):
        an.controller_tf(FlexSensorReader, 0.05)


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    with FmuPlant(build_fmu(SoftRobot(), tmp_path_factory.mktemp("a") / "SoftRobot.fmu")) as p:
        yield p


@pytest.fixture(scope="module")
def points(plant):
    return {b: operating_point(plant, 35.0, b) for b in ("heating", "cooling", "minor")}


@pytest.fixture(scope="module")
def heating(plant, points):
    """The plant linearised at the heating point, V_sma2 -> x_meas."""
    return linearize(plant, points["heating"])


def test_operating_points_sit_on_their_branches(points):
    h, c, m = points["heating"], points["cooling"], points["minor"]
    assert h.x == pytest.approx(35.0, abs=0.05) and c.x == pytest.approx(35.0, abs=0.05)
    assert h.values["tendon_phase.branch"] == 1.0 and c.values["tendon_phase.branch"] == 0.0
    assert m.values["tendon_phase.branch"] == 0.0 and m.V < h.V
    assert h.V - c.V > 0.4                               # the hysteresis: the same x at two voltages


def test_linearisation(plant, points):
    P = linearize(plant, points["heating"], outputs={"x_meas": "flex.x_f", "x": "x"})
    assert P.C[0, P.state_labels.index("flex_x_f")] == 1.0 and np.count_nonzero(P.C[0]) == 1   # a state as output
    assert P.D[0, 0] == 0.0
    r = second_order(P[0, 0])
    assert second_order(P[1, 0])["K_x"] == pytest.approx(r["K_x"], rel=1e-6)   # the sensor lag has unit gain
    assert 20 < r["K_x"] < 60 and r["tau2"] == pytest.approx(0.5, rel=1e-6)     # tau2: the sensor lag
    assert 2 < r["tau1"] < 8                             # the wire's thermal time constant (3.3 s and its R feedback)
    minor = second_order(linearize(plant, points["minor"]))
    assert abs(minor["K_x"]) < 1e-6                      # no gain inside the minor loop


def test_operating_point_outside_the_range(plant):
    with pytest.raises(OperatingPointError, match="x = 90 mm is outside the plant's range on the heating branch"):
        operating_point(plant, 90.0, "heating")


def test_analysis_predicts_simulation(plant, points, heating):
    """B_bar at half the largest stable value converges; at twice it the loop runs away (held on its branch)."""
    P = heating
    b_max = tde_loop.largest_stable_B(P, 0.05)
    assert 0.02 < b_max < 0.2
    pd = an.discretize(P, 0.05)
    assert an.closed_loop(pd, an.controller_tf("tde", 0.05, {"B": 0.5 * b_max}))["stable"]
    assert not an.closed_loop(pd, an.controller_tf("tde", 0.05, {"B": 2.0 * b_max}))["stable"]
    held = HELD_BRANCH
    good = tde_loop.simulate_tde(plant, points["heating"], 0.5 * b_max, 0.05, start=held)
    bad = tde_loop.simulate_tde(plant, points["heating"], 2.0 * b_max, 0.05, start=held)
    assert good["tail_rms_error"] < 0.05 and good["tail_voltage_peak_to_peak"] < 0.01
    assert bad["tail_rms_error"] > 5.0 or bad["tail_voltage_peak_to_peak"] > 1.0


def test_characteristic_polynomial_verdicts_equal_the_transfer_function_poles(heating):
    """The fast stability verdict (two fixed polynomials) against ct.feedback's poles on 121 gains."""
    P = heating
    for dt in (0.02, 0.05, 0.2):
        pd = an.discretize(P, dt)
        fast = tde_loop.tde_loop_stability(pd, dt)
        law = an.controller_tf("tde", dt, {"B": 1.0})               # linear in B (test_tde_law_from_the_declaration)
        for B in np.geomspace(1e-4, 1e-1, 121):
            loop = B * law * pd
            slow = np.max(np.abs(ct.poles(ct.feedback(loop, 1)))) < 1.0
            assert fast(B) == slow, (dt, B)


@pytest.mark.parametrize("args, status, message", [
    (["--dt", "0"], 2, "smarobot analyse: argument --dt: expected a positive number, got '0'"),   # a usage error
    (["--x", "90"], 1, "smarobot: error: operating point x = 90 mm is outside the plant's range"),
])
def test_cli_errors_are_one_line(args, status, message):
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "analyse", *args], capture_output=True, text=True,
                       cwd=ROOT)
    assert p.returncode == status and p.stderr.startswith(message) and len(p.stderr.strip().splitlines()) == 1, \
        p.stderr


def test_analyse_writes_report_plots_and_json(tmp_path):
    import json

    from smarobot.analysis.report import analyse
    from smarobot.cosim.scenario import load

    r = analyse(load(ROOT / "scenarios" / "fig09_step_stiffness.toml"), tmp_path)
    for name in ("analysis.md", "analysis.json", "bode.png", "nyquist.png", "stability_map.png", "prediction.png"):
        assert (tmp_path / name).stat().st_size > 500, name
    data = json.loads((tmp_path / "analysis.json").read_text())
    assert data["closed_loops"]["heating"]["estimated_force"]["status"] == "stable"
    # inside the minor loop the plant has no gain: the loop is open, with no made-up verdict (issue 17)
    assert data["closed_loops"]["minor"]["tde"] == {"status": "open", "stable": False, "note": an.OPEN_PLANT}
    assert "nan" not in (tmp_path / "analysis.json").read_text() and "nan" not in (tmp_path / "analysis.md").read_text()
    assert data["B_max_heating"] == pytest.approx(r["B_max_heating"])
    # the TDE's default B_bar is half the largest stable value of the law as it runs (a 6 dB gain margin)
    from smarobot.controllers import TimeDelayController
    assert data["B_max_heating_filtered"] < data["B_max_heating"]               # the low-pass's lag costs margin
    assert TimeDelayController.params["B"].value == pytest.approx(data["B_max_heating_filtered"] / 2, rel=0.01)
    filtered = data["closed_loops"]["heating"]["tde"]           # the scenario's TDE: its declaration as it runs
    assert filtered["status"] == "stable" and filtered["gain_margin_db"] == pytest.approx(6.0, abs=0.2)
    # the estimated-force controller's low-pass keeps far more than 6 dB on the calibrated plant (docs/controllers.md)
    assert data["closed_loops"]["heating"]["estimated_force"]["gain_margin_db"] > 18.0
    text = (tmp_path / "analysis.md").read_text()
    assert "## Eq 31" in text and "## Analysis against simulation" in text
    held = [p for p in data["prediction"] if p["plant"] == "branch held"]
    assert held[0]["predicted_stable"] and held[0]["tail_rms_error"] < 0.05
    assert not held[1]["predicted_stable"] and held[1]["tail_rms_error"] > 5.0


def test_pi_defaults_are_the_simc_tuning_of_the_heating_branch(heating):
    """controllers/pi.py's k_p, k_i are SIMC's (tau_c = 3 theta) on the linearised heating branch, in
    PWM counts: K = K_x V_supply/255; the tight tuning (tau_c = theta) is twice as fast and stiffer."""
    from smarobot.controllers import IncrementalPI
    from smarobot.controllers.pi import volts_per_count

    r = second_order(heating)
    simc = an.simc_pi(r["K_x"] * volts_per_count(), r["tau1"], r["tau2"], 0.05)
    assert simc["theta"] == pytest.approx(0.275, rel=1e-6) and simc["tau_c"] == pytest.approx(0.825, rel=1e-6)
    assert IncrementalPI.params["kp"].value == pytest.approx(simc["kp"], rel=0.01)
    assert IncrementalPI.params["ki"].value == pytest.approx(simc["ki"], rel=0.01)
    tight = an.simc_pi(r["K_x"] * volts_per_count(), r["tau1"], r["tau2"], 0.05, tau_c=simc["theta"])
    assert tight["kp"] == pytest.approx(2 * simc["kp"], rel=1e-9) and tight["ki"] > 3 * simc["ki"]
    with pytest.raises(an.AnalysisError, match="SIMC needs K, tau1, dt > 0"):
        an.simc_pi(0.0, r["tau1"], r["tau2"], 0.05)           # inside a minor loop: no gain to tune on


def test_estimated_force_filter_keeps_6_db(points, heating):
    """tau_f = 0.075 s was the largest keeping a 6 dB gain margin on the first plant's heating loop. On the
    plant calibrated to Eq 14 (10 times less gain from V to x) every tau_f keeps it: the margin is 21 dB at
    0.075 s and at least 18 dB up to 1 s, so the rule no longer binds and tau_f stays."""
    op = points["heating"]
    pd = an.discretize(heating, 0.05)

    def margin(tau_f):
        c = an.controller_tf("estimated_force", 0.05, {"tau_f": tau_f}, x_op=op.x, V_op=op.V)
        return an.closed_loop(pd, c)["gain_margin_db"]
    assert margin(0.075) > 6.0 + 12.0 and min(margin(t) for t in (0.1, 0.2, 0.5, 1.0)) > 6.0 + 12.0
    assert margin(0.0) > margin(0.05)                      # the filter costs margin: it is sized, not free
