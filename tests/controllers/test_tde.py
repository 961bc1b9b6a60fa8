"""TimeDelayController (a sampled block, run through the native adapter), Eq 32, against hand computation with Table 3 (B = 2.2e-2, lambda = 0.5, zeta = 0.2).

u(k) = B (xdd_d + (lam + zeta) de + lam zeta e) + u(k-1) - B xdd(k-1),
xdd(k-1) = (x_k - 2 x_{k-1} + x_{k-2})/dt^2, de = dx_d/dt - (x_k - x_{k-1})/dt, e = x_d - x;
missing past samples equal the current one; u(k-1) is the clipped output, 0 before the first.
The hand computations run the literal law (tau_f = 0, Table 3's B), passed explicitly; the
defaults filter x_meas (docs/controllers.md, "TDE").
"""

import numpy as np
import pytest

from smarobot.controllers import TimeDelayController
from smarobot.cosim.blocks import native

REL = 1e-12
B, LAM, ZETA, DT = 2.2e-2, 0.5, 0.2, 0.05


LITERAL = {"B": B, "tau_f": 0.0}          # Eq 32 as printed, Table 3's B


def make(dt=0.05, **params):
    return native(TimeDelayController, dt, **{**LITERAL, **params})


def inp(x_ref, xd, xdd, x):
    return {"x_ref": x_ref, "x_ref_dot": xd, "x_ref_ddot": xdd, "x_meas": x}


def test_defaults():
    """Table 3's reaching law; B_bar below the linearised heating loop's limit; x_meas filtered."""
    p = native(TimeDelayController, 0.05).params
    assert (p["lam"], p["zeta"], p["V_min"], p["V_max"], p["period"]) == (0.5, 0.2, 0.0, 6.0, 0.05)
    assert (p["B"], p["tau_f"], p["filter_u"]) == (0.0273, 0.1, 0.0)


def test_filtered_second_sample_written_out():
    """Two backward-Euler stages, a = tau_f/(tau_f + dt), started at the first measurement."""
    c = native(TimeDelayController, 0.05, B=B, tau_f=0.1, u_start=3.0)
    u0 = c.step(0.0, inp(20.0, 0.5, 0.1, 10.0))["V_sma2"]
    assert u0 == pytest.approx(3.0 + B * (0.1 + 0.7 * 0.5 + 0.1 * 10.0), rel=REL)   # no past: as the literal law
    a = 0.1 / 0.15
    xs = a * 10.0 + (1 - a) * 10.3
    xf = a * 10.0 + (1 - a) * xs
    xdd = (xf - 10.0) / DT**2
    de = 0.5 - (xf - 10.0) / DT
    expected = B * (0.1 + 0.7 * de + 0.1 * (20.0 - 10.3)) + u0 - B * xdd
    assert 0.0 < expected < 6.0
    assert c.step(0.05, inp(20.0, 0.5, 0.1, 10.3))["V_sma2"] == pytest.approx(expected, rel=REL)


def test_filter_u_filters_the_applied_command():
    c = native(TimeDelayController, 0.05, B=B, tau_f=0.1, filter_u=1.0, u_start=1.0)
    u0 = c.step(0.0, inp(10.0, 0.0, 0.0, 10.0))["V_sma2"]                   # e = 0, no motion: u0 = uf = 1
    assert u0 == pytest.approx(1.0, rel=REL)
    c.step(0.05, inp(20.0, 0.0, 0.0, 10.0))                                 # u1 = 1 + B*0.1*10 = 1.022
    a = 0.1 / 0.15
    us = a * 1.0 + (1 - a) * 1.022
    uf = a * 1.0 + (1 - a) * us
    out = c.step(0.10, inp(20.0, 0.0, 0.0, 10.0))
    assert out["V_sma2"] == pytest.approx(B * 0.1 * 10.0 + uf, rel=REL)


def dither(**params):
    """The tip at rest on an ADC threshold: x_meas toggles by one 12-bit step (0.41 mm at 50 mm)
    every 3 samples around x_d, from the hold voltage 4.4 V."""
    c = native(TimeDelayController, 0.05, u_start=4.4, **params)
    return np.array([c.step(0.05 * k, inp(50.205, 0.0, 0.0, 50.0 + 0.41 * ((k // 3) % 2)))["V_sma2"]
                     for k in range(400)])


def test_literal_law_ratchets_under_a_quantised_input_and_the_default_does_not():
    literal = dither(**LITERAL)
    # each toggle kicks by B dx/dt^2 = 3.6 V; the half beyond a limit is clipped, the other applied
    assert np.mean((literal == 0.0) | (literal == 6.0)) > 0.25
    assert literal.min() == 0.0 and literal.max() == 6.0
    assert abs(literal[-60:].mean() - 4.4) > 1.0
    default = dither()
    assert 3.5 < default.min() and default.max() < 5.0
    assert abs(default[-60:].mean() - 4.4) < 0.2


def test_first_sample():
    c = make()
    out = c.step(0.0, inp(20.0, 0.5, 0.1, 10.0))
    # no past: xdd(k-1) = 0, de = 0.5, e = 10, u(k-1) = 0
    assert out["V_sma2"] == pytest.approx(0.022 * (0.1 + 0.7 * 0.5 + 0.1 * 10.0), rel=REL)   # 0.0319


def test_second_sample_start_up():
    """x(k-2) is missing at the second sample: it equals x(k-1)."""
    c = make()
    u0 = c.step(0.0, inp(20.0, 0.5, 0.1, 10.0))["V_sma2"]
    u1 = c.step(0.05, inp(20.0, 0.5, 0.1, 10.001))["V_sma2"]
    xdd = (10.001 - 2 * 10.0 + 10.0) / DT**2          # = 0.4
    de = 0.5 - (10.001 - 10.0) / DT
    e = 20.0 - 10.001
    assert u1 == pytest.approx(B * (0.1 + (LAM + ZETA) * de + LAM * ZETA * e) + u0 - B * xdd, rel=REL)


def test_sequence_matches_hand_computation():
    c = make()
    seq = [(20.0, 0.5, 0.1, 10.0), (20.1, 0.5, 0.1, 10.001), (20.2, 0.4, -0.2, 10.003),
           (20.3, 0.3, 0.0, 10.004), (20.3, 0.0, 0.0, 10.006)]
    xs = []
    u_prev = 0.0
    for k, (xr, xd, xdd_d, x) in enumerate(seq):
        x1 = xs[-1] if xs else x
        x2 = xs[-2] if len(xs) >= 2 else x1
        xdd = (x - 2 * x1 + x2) / DT**2
        e = xr - x
        de = xd - (x - x1) / DT
        v = B * (xdd_d + (LAM + ZETA) * de + LAM * ZETA * e) + u_prev - B * xdd
        assert 0.0 < v < 6.0
        out = c.step(0.05 * k, inp(xr, xd, xdd_d, x))
        assert out["V_sma2"] == pytest.approx(v, rel=REL)
        xs.append(x)
        u_prev = v


def test_third_sample_written_out():
    c = make()
    c.step(0.0, inp(20.0, 0.0, 0.0, 10.0))            # u0 = 0.022*(0.1*10) = 0.022
    c.step(0.05, inp(20.0, 0.0, 0.0, 10.0))           # no motion: u1 = u0 + 0.022 = 0.044
    out = c.step(0.10, inp(20.0, 0.0, 0.0, 10.001))
    # xdd = (10.001 - 20 + 10)/0.0025 = 0.4 ; de = -0.02 ; e = 9.999
    expected = 0.022 * (0.7 * -0.02 + 0.1 * 9.999) + 0.044 - 0.022 * 0.4
    assert expected > 0.0
    assert out["V_sma2"] == pytest.approx(expected, rel=REL)


def test_clipped_high_and_the_clipped_value_is_u_prev():
    c = make()
    out = c.step(0.0, inp(0.0, 0.0, 300.0, 0.0))       # B*300 = 6.6 V > 6
    assert out["V_sma2"] == 6.0
    out = c.step(0.05, inp(-1.0, 0.0, 0.0, 0.0))       # e = -1: u = 6 + 0.022*0.1*(-1)
    assert out["V_sma2"] == pytest.approx(6.0 - 0.0022, rel=REL)


def test_clipped_low_and_the_clipped_value_is_u_prev():
    c = make()
    assert c.step(0.0, inp(0.0, 0.0, -100.0, 0.0))["V_sma2"] == 0.0
    out = c.step(0.05, inp(1.0, 0.0, 0.0, 0.0))        # u = 0 + 0.022*0.1*1
    assert out["V_sma2"] == pytest.approx(0.0022, rel=REL)


def test_dt_parameter():
    c = make(dt=0.1)
    c.step(0.0, inp(5.0, 0.0, 0.0, 1.0))
    out = c.step(0.1, inp(5.0, 0.0, 0.0, 1.001))
    u0 = 0.022 * 0.1 * 4.0
    xdd = 0.001 / 0.1**2
    de = -0.001 / 0.1
    expected = 0.022 * (0.7 * de + 0.1 * (5.0 - 1.001)) + u0 - 0.022 * xdd
    assert expected > 0.0
    assert out["V_sma2"] == pytest.approx(expected, rel=REL)


def test_reset_restores_initial_state():
    seq = [inp(20.0, 0.5, 0.1, 10.0), inp(20.0, 0.5, 0.1, 10.001), inp(20.0, 0.5, 0.1, 10.003)]
    c = make()
    first = [c.step(0.05 * k, u) for k, u in enumerate(seq)]
    continued = c.step(0.15, seq[0])
    c.reset()
    assert c.memories() == {"x1": 0.0, "x2": 0.0, "xs": 0.0, "u1": 0.0, "uf": 0.0, "us": 0.0, "n_samples": 0.0}
    assert [c.step(0.05 * k, u) for k, u in enumerate(seq)] == first
    assert continued != first[0]


def test_u_start_is_u_prev_at_the_first_sample():
    c = make(u_start=2.0)
    out = c.step(0.0, inp(20.0, 0.5, 0.1, 10.0))
    assert out["V_sma2"] == pytest.approx(2.0 + 0.022 * (0.1 + 0.7 * 0.5 + 0.1 * 10.0), rel=REL)
