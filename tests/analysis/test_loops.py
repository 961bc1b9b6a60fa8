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

from smarobot.controllers import EstimatedForceController, IncrementalPI, TimeDelayController
from smarobot.cosim.blocks import native
from smarobot.fmu.build import build_fmu
from smarobot.cosim.plant import FmuPlant
from smarobot.models.soft_robot import HELD_BRANCH, SoftRobot
from smarobot.analysis import loops as an
from smarobot.analysis.linearize import OperatingPointError, linearize, operating_point, second_order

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
    assert [an.tde_error_recursion(g)["bounded"] for g in (0.01, 1.0, 1.99, 2.01, -0.1)] == \
        [True, True, True, False, False]


@pytest.mark.parametrize("L, lo, hi", [(0.001, 0.001, 1.998), (0.1, 0.015, 1.863), (0.5, 0.082, 1.381),
                                       (1.0, 0.213, 0.855)])
def test_sampled_tde_stable_gamma_range(L, lo, hi):
    """docs/reading.md section 3's sampled-data check of the ZOH double integrator."""
    g = an.tde_gamma_range(L, 0.7, 0.1)
    assert g[0] == pytest.approx(lo, abs=2e-3) and g[1] == pytest.approx(hi, abs=2e-3)


def _respond(controller, x_seq, dt=0.05):
    """The controller's voltage for measured positions x_seq, reference 0 (so e = -x)."""
    controller.reset()
    out = []
    for k, x in enumerate(x_seq):
        u = {"x_ref": 0.0, "x_ref_dot": 0.0, "x_ref_ddot": 0.0, "x_meas": x, "S_b_est": 0.0}
        y = controller.step(k * dt, {p: u[p] for p in controller.inputs})
        out.append(y.get("V_sma2", y.get("PWM_sma2")))
    return np.array(out)


@pytest.mark.parametrize("name", ["tde", "estimated_force_smc", "estimated_force", "pi"])
def test_linear_models_match_the_controllers(name):
    """controller_tf(-x -> V) reproduces the time-domain controller for small signals."""
    dt, n = 0.05, 60
    rng = np.random.default_rng(1)
    x = 1e-3 * np.cumsum(rng.normal(size=n))            # inside the boundary layer, H at its e = 0 value
    if name == "tde":
        c = native(TimeDelayController, dt, V_min=-1e9, V_max=1e9, tau_f=0.0)   # the literal Eq 32 controller_tf models
    elif name == "pi":
        c = native(IncrementalPI, dt)
        x = -abs(x) - 1e-3                              # e > 0 keeps the PWM off its clamp at 0
    else:
        c = native(EstimatedForceController, dt, V_min=-1e9, V_max=1e9, n1=0.0, n2=0.0, m1=0.0, m2=0.0, p0=0.0,
                   p1=0.0, p2=0.0, p3=0.0, **({"alpha": 0.0} if name == "estimated_force_smc" else {}))
    v = _respond(c, x)
    if name == "pi":
        v = v * 6.0 / 255
    # the first sample of the time-domain controllers has no history (x(k-1) = x(k)): compare the
    # difference between two runs that share it, i.e. the response to x minus the response to x[0]
    tf = an.controller_tf(name, dt)
    t = dt * np.arange(n)
    lin = ct.forced_response(tf, T=t, U=-(x - x[0])).outputs
    nonlin = v - _respond(c, np.full(n, x[0])) * (6.0 / 255 if name == "pi" else 1.0)
    np.testing.assert_allclose(nonlin, lin, rtol=1e-3, atol=1e-9 * max(1.0, np.max(np.abs(lin))))


def test_unknown_controller_and_bad_dt():
    with pytest.raises(an.AnalysisError, match="no linear model for controller 'lqr'"):
        an.controller_tf("lqr", 0.05)
    with pytest.raises(an.AnalysisError, match="dt must be a positive number of seconds, got 0"):
        an.controller_tf("tde", 0)


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    with FmuPlant(build_fmu(SoftRobot(), tmp_path_factory.mktemp("a") / "SoftRobot.fmu")) as p:
        yield p


@pytest.fixture(scope="module")
def points(plant):
    return {b: operating_point(plant, 35.0, b) for b in ("heating", "cooling", "minor")}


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
    dc = ct.dcgain(P)
    assert dc[0][0] == pytest.approx(dc[1][0], rel=1e-9)    # the sensor lag has unit gain
    r = second_order(P[0, 0])
    assert 100 < r["K_x"] < 600 and r["tau2"] == pytest.approx(0.5, rel=1e-6)   # tau2: the sensor lag
    assert 5 < r["tau1"] < 15                            # the wire's thermal time constant
    minor = second_order(linearize(plant, points["minor"]))
    assert abs(minor["K_x"]) < 1e-6                      # no gain inside the minor loop


def test_operating_point_outside_the_range(plant):
    with pytest.raises(OperatingPointError, match="x = 90 mm is outside the plant's range on the heating branch"):
        operating_point(plant, 90.0, "heating")


def test_analysis_predicts_simulation(plant, points):
    """B_bar at half the largest stable value converges; at twice it the loop runs away (held on its branch)."""
    P = linearize(plant, points["heating"])
    b_max = an.largest_stable_B(P, 0.05)
    assert 0.002 < b_max < 0.05
    pd = an.discretize(P, 0.05)
    assert an.closed_loop(pd, an.controller_tf("tde", 0.05, {"B": 0.5 * b_max}))["stable"]
    assert not an.closed_loop(pd, an.controller_tf("tde", 0.05, {"B": 2.0 * b_max}))["stable"]
    held = HELD_BRANCH
    good = an.simulate_tde(plant, points["heating"], 0.5 * b_max, 0.05, start=held)
    bad = an.simulate_tde(plant, points["heating"], 2.0 * b_max, 0.05, start=held)
    assert good["tail_rms_error"] < 0.05 and good["tail_voltage_peak_to_peak"] < 0.01
    assert bad["tail_rms_error"] > 5.0 or bad["tail_voltage_peak_to_peak"] > 1.0


def test_characteristic_polynomial_verdicts_equal_the_transfer_function_poles(plant, points):
    """The fast stability verdict (two fixed polynomials) against ct.feedback's poles on 121 gains."""
    P = linearize(plant, points["heating"])
    for dt in (0.02, 0.05, 0.2):
        pd = an.discretize(P, dt)
        fast = an.tde_loop_stability(pd, dt)
        for B in np.geomspace(1e-4, 1e-1, 121):
            loop = an.controller_tf("tde", dt, {"B": B}) * pd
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
    assert data["closed_loops"]["minor"]["tde"]["status"] == "marginal"
    assert data["B_max_heating"] == pytest.approx(r["B_max_heating"])
    text = (tmp_path / "analysis.md").read_text()
    assert "## Eq 31" in text and "## Analysis against simulation" in text
    held = [p for p in data["prediction"] if p["plant"] == "branch held"]
    assert held[0]["predicted_stable"] and held[0]["tail_rms_error"] < 0.05
    assert not held[1]["predicted_stable"] and held[1]["tail_rms_error"] > 5.0
