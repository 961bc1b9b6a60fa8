"""IncrementalPI (a sampled block, through the native adapter), Eq 33: PWM(k) = PWM(k-1) + kp e + ki I + kd de, I = sum e dt, clamped to [0, 255]."""

import pytest

from smarobot.controllers import IncrementalPI
from smarobot.cosim.blocks import native

REL = 1e-12


def make(dt=0.05, **params):
    return native(IncrementalPI, dt, **params)


def inp(x_ref, x, xd=0.0):
    return {"x_ref": x_ref, "x_ref_dot": xd, "x_meas": x}


def test_defaults_are_table3():
    c = make()
    p = c.params
    assert (p["kp"], p["ki"], p["kd"], p["period"], p["pwm_max"]) == (0.16, 0.01, 0.0, 0.05, 255.0)


def test_sequence_matches_hand_computation():
    c = make()
    # k0: e = 30, I = 1.5,  PWM = 0 + 0.16*30 + 0.01*1.5 = 4.815
    assert c.step(0.0, inp(30.0, 0.0))["PWM_sma2"] == pytest.approx(4.815, rel=REL)
    # k1: e = 29, I = 2.95, PWM = 4.815 + 4.64 + 0.0295 = 9.4845
    assert c.step(0.05, inp(30.0, 1.0))["PWM_sma2"] == pytest.approx(9.4845, rel=REL)
    # k2: e = 27.5, I = 4.325, PWM = 9.4845 + 4.4 + 0.04325 = 13.92775
    assert c.step(0.10, inp(30.0, 2.5))["PWM_sma2"] == pytest.approx(13.92775, rel=REL)
    # k3: e = -5, I = 4.075, PWM = 13.92775 - 0.8 + 0.04075 = 13.1685
    assert c.step(0.15, inp(30.0, 35.0))["PWM_sma2"] == pytest.approx(13.1685, rel=REL)
    assert c.memories()["integral"] == pytest.approx(4.075, rel=REL)


def test_derivative_term():
    c = make(kd=2.0)
    # k0: de = x_ref_dot = 1 (no past sample): PWM = 0.16*10 + 0.01*0.5 + 2*1 = 3.605
    assert c.step(0.0, inp(20.0, 10.0, 1.0))["PWM_sma2"] == pytest.approx(3.605, rel=REL)
    # k1: e = 9.5, I = 0.975, de = 1 - 0.5/0.05 = -9: PWM = 3.605 + 1.52 + 0.00975 - 18 < 0 -> 0
    assert c.step(0.05, inp(20.0, 10.5, 1.0))["PWM_sma2"] == 0.0
    # k2: e = 9.5, I = 1.45, de = 1: PWM = 0 + 1.52 + 0.0145 + 2 = 3.5345
    assert c.step(0.10, inp(20.0, 10.5, 1.0))["PWM_sma2"] == pytest.approx(3.5345, rel=REL)


def test_clamped_at_zero():
    c = make()
    assert c.step(0.0, inp(0.0, 10.0))["PWM_sma2"] == 0.0          # e = -10
    # e = 1, I = -0.5 + 0.05 = -0.45: PWM = 0 + 0.16 - 0.0045 = 0.1555 (from 0, not from a negative)
    assert c.step(0.05, inp(11.0, 10.0))["PWM_sma2"] == pytest.approx(0.1555, rel=REL)


def test_clamped_at_255():
    c = make(kp=10.0, ki=0.0)
    assert c.step(0.0, inp(30.0, 0.0))["PWM_sma2"] == 255.0        # 300 -> 255
    assert c.step(0.05, inp(0.0, 1.0))["PWM_sma2"] == pytest.approx(245.0, rel=REL)


def test_reset_restores_initial_state():
    seq = [inp(30.0, 0.0), inp(30.0, 2.0), inp(30.0, 5.0)]
    c = make()
    first = [c.step(0.05 * k, u) for k, u in enumerate(seq)]
    c.reset()
    assert c.memories() == {"pwm": 0.0, "integral": 0.0, "x_prev": 0.0, "n_samples": 0.0}
    assert [c.step(0.05 * k, u) for k, u in enumerate(seq)] == first


def test_declares_pwm_mode_and_its_plot_scale():
    """The runner switches the driver to PWM and plots counts as volts: V_supply/255 per count."""
    from smarobot.models.sensors import PwmDriver

    assert IncrementalPI.plant_settings == {"driver.mode": 1.0}
    signal, scale, _ = IncrementalPI.plots["input"]
    assert signal == "PWM_sma2" and scale() == pytest.approx(PwmDriver.params["V_supply"].value / 255, rel=REL)
