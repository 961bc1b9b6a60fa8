"""IncrementalPI (a sampled block, through the native adapter), Eq 33 on PWM counts clamped to [0, 255]:
the velocity form PWM(k) = PWM(k-1) + kp (e - e_prev) + ki dt e + kd (de - de_prev) by default, and
the printed PWM(k) = PWM(k-1) + kp e + ki I + kd de, I = sum e dt, with velocity = 0."""

import pytest

from smarobot.controllers import IncrementalPI
from smarobot.cosim.blocks import native

REL = 1e-12


def make(dt=0.05, **params):
    return native(IncrementalPI, dt, **params)


def printed(dt=0.05, **params):
    """Eq 33 as printed, with Table 3's gains."""
    return native(IncrementalPI, dt, **{"velocity": 0.0, "kp": 0.16, "ki": 0.01, **params})


def inp(x_ref, x, xd=0.0):
    return {"x_ref": x_ref, "x_ref_dot": xd, "x_meas": x}


def test_defaults_are_the_simc_tuning():
    """k_p, k_i from analysis.loops.simc_pi on the linearised heating branch (tests/analysis/test_loops.py
    checks them against the plant); the velocity form by default."""
    c = make()
    p = c.params
    assert (p["kp"], p["ki"], p["kd"], p["period"], p["pwm_max"], p["velocity"]) == (4.58, 1.09, 0.0, 0.05, 255.0, 1.0)


def test_velocity_form_matches_hand_computation():
    """The increments of the positional PI kp e + ki sum(e dt) + kd de/dt (e_prev = 0 at the start)."""
    c = make(kp=0.5, ki=0.2, kd=0.0)
    # k0: e = 30: PWM = 0 + 0.5*30 + 0.2*0.05*30 = 15.3
    assert c.step(0.0, inp(30.0, 0.0))["PWM_sma2"] == pytest.approx(15.3, rel=REL)
    # k1: e = 29: PWM = 15.3 + 0.5*(29 - 30) + 0.01*29 = 15.09
    assert c.step(0.05, inp(30.0, 1.0))["PWM_sma2"] == pytest.approx(15.09, rel=REL)
    # k2: e = -5: PWM = 15.09 + 0.5*(-34) + 0.01*(-5) = -1.96 -> 0 (clamped; the clamp is the anti-windup)
    assert c.step(0.10, inp(30.0, 35.0))["PWM_sma2"] == 0.0
    # k3: e = 2: PWM = 0 + 0.5*7 + 0.02 = 3.52 (from the clamped 0: no wound-up integral)
    assert c.step(0.15, inp(30.0, 28.0))["PWM_sma2"] == pytest.approx(3.52, rel=REL)
    assert c.memories()["e_prev"] == 2.0


def test_velocity_form_settles_on_a_first_order_plant():
    """On x(k+1) = 0.9 x(k) + 0.1 G PWM(k) it reaches x_d without offset (integral action)."""
    c = make(kp=0.5, ki=1.0)
    x, G = 0.0, 0.5
    for k in range(4000):
        pwm = c.step(0.05 * k, inp(40.0, x))["PWM_sma2"]
        x = 0.9 * x + 0.1 * G * pwm
    assert x == pytest.approx(40.0, abs=1e-6)


def test_sequence_matches_hand_computation():
    c = printed()
    # k0: e = 30, I = 1.5,  PWM = 0 + 0.16*30 + 0.01*1.5 = 4.815
    assert c.step(0.0, inp(30.0, 0.0))["PWM_sma2"] == pytest.approx(4.815, rel=REL)
    # k1: e = 29, I = 2.95, PWM = 4.815 + 4.64 + 0.0295 = 9.4845
    assert c.step(0.05, inp(30.0, 1.0))["PWM_sma2"] == pytest.approx(9.4845, rel=REL)
    # k2: e = 27.5, I = 4.325, PWM = 9.4845 + 4.4 + 0.04325 = 13.92775
    assert c.step(0.10, inp(30.0, 2.5))["PWM_sma2"] == pytest.approx(13.92775, rel=REL)
    # k3: e = -5, I = 4.075, PWM = 13.92775 - 0.8 + 0.04075 = 13.1685
    assert c.step(0.15, inp(30.0, 35.0))["PWM_sma2"] == pytest.approx(13.1685, rel=REL)
    assert c.memories()["integral"] == pytest.approx(4.075, rel=REL)


def test_velocity_form_derivative_term():
    c = make(kp=0.0, ki=0.0, kd=2.0)
    # k0: de = x_ref_dot = 1 (no past sample), de_prev = 0: PWM = 2*1 = 2
    assert c.step(0.0, inp(20.0, 10.0, 1.0))["PWM_sma2"] == pytest.approx(2.0, rel=REL)
    # k1: de = 1 - 0.5/0.05 = -9: PWM = 2 + 2*(-10) < 0 -> 0
    assert c.step(0.05, inp(20.0, 10.5, 1.0))["PWM_sma2"] == 0.0
    # k2: de = 1: PWM = 0 + 2*(1 + 9) = 20
    assert c.step(0.10, inp(20.0, 10.5, 1.0))["PWM_sma2"] == pytest.approx(20.0, rel=REL)


def test_derivative_term():
    c = printed(kd=2.0)
    # k0: de = x_ref_dot = 1 (no past sample): PWM = 0.16*10 + 0.01*0.5 + 2*1 = 3.605
    assert c.step(0.0, inp(20.0, 10.0, 1.0))["PWM_sma2"] == pytest.approx(3.605, rel=REL)
    # k1: e = 9.5, I = 0.975, de = 1 - 0.5/0.05 = -9: PWM = 3.605 + 1.52 + 0.00975 - 18 < 0 -> 0
    assert c.step(0.05, inp(20.0, 10.5, 1.0))["PWM_sma2"] == 0.0
    # k2: e = 9.5, I = 1.45, de = 1: PWM = 0 + 1.52 + 0.0145 + 2 = 3.5345
    assert c.step(0.10, inp(20.0, 10.5, 1.0))["PWM_sma2"] == pytest.approx(3.5345, rel=REL)


def test_clamped_at_zero():
    c = printed()
    assert c.step(0.0, inp(0.0, 10.0))["PWM_sma2"] == 0.0          # e = -10
    # e = 1, I = -0.5 + 0.05 = -0.45: PWM = 0 + 0.16 - 0.0045 = 0.1555 (from 0, not from a negative)
    assert c.step(0.05, inp(11.0, 10.0))["PWM_sma2"] == pytest.approx(0.1555, rel=REL)


def test_clamped_at_255():
    c = printed(kp=10.0, ki=0.0)
    assert c.step(0.0, inp(30.0, 0.0))["PWM_sma2"] == 255.0        # 300 -> 255
    assert c.step(0.05, inp(0.0, 1.0))["PWM_sma2"] == pytest.approx(245.0, rel=REL)


def test_reset_restores_initial_state():
    seq = [inp(30.0, 0.0), inp(30.0, 2.0), inp(30.0, 5.0)]
    c = make()
    first = [c.step(0.05 * k, u) for k, u in enumerate(seq)]
    c.reset()
    assert c.memories() == {"pwm": 0.0, "integral": 0.0, "x_prev": 0.0, "e_prev": 0.0, "de_prev": 0.0,
                            "n_samples": 0.0}
    assert [c.step(0.05 * k, u) for k, u in enumerate(seq)] == first


def test_declares_pwm_mode_and_its_plot_scale():
    """The runner switches the driver to PWM and plots counts as volts: V_supply/255 per count."""
    from smarobot.models.sensors import PwmDriver

    assert IncrementalPI.plant_settings == {"driver.mode": 1.0}
    signal, scale, _ = IncrementalPI.plots["input"]
    assert signal == "PWM_sma2" and scale() == pytest.approx(PwmDriver.params["V_supply"].value / 255, rel=REL)
