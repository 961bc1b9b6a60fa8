"""EstimatedForceController (Eqs 10, 13, 14, 16-24), a sampled block run through the native
adapter, against hand computation with Table 3.

V = f2(F_d) + psi (W^T H + q s + eps sat(s/delta)), s = c e + de, e = x_d - x,
de = dx_d/dt - (x(k) - x(k-1))/dt (0 for the measured part at the first sample);
W <- W + alpha s H after the output of the sample is formed.
"""

import math

import pytest
from paper_equations import (ALPHA, CENTRES, DELTA, DT, EPS, PSI, Q, C, dot, force, hidden, learned, sat, v_cool,
                             v_heat)

from smarobot.controllers import EstimatedForceController
from smarobot.cosim.blocks import native

REL = 1e-12
S_MIN = 662.7e-6       # S_b with all SMA-3 martensite [N m^2]


def make(dt=DT, **params):
    """The block with Eq 24 learning once per sample (W <- W + alpha s H), which the hand
    computations below write out; the default, the rate times dt, is test_default_learning_is_the_rate."""
    return native(EstimatedForceController, dt, **{"rbf_continuous": 0.0, **params})


def weights(c):
    return c.vector("w")


def inp(x_ref, x_ref_dot, x_meas, s_b=S_MIN):
    return {"x_ref": x_ref, "x_ref_dot": x_ref_dot, "x_meas": x_meas, "S_b_est": s_b}


def test_defaults_are_table3():
    p = make().params
    assert tuple(p[k] for k in ("p3", "p2", "p1", "p0")) == (0.1e-3, -0.70e-2, 1.277, -0.533)
    assert tuple(p[k] for k in ("n1", "n2", "m1", "m2")) == (4.4, 5.0, 3.7, 5.0)
    assert tuple(p[k] for k in ("psi", "delta", "q", "eps", "c", "alpha", "sigma")) == \
        (1.458e-2, 4.0, 3.7, 0.01, 5.0, 0.01, 35.0)
    assert (p["L"], p["d"], p["period"]) == (0.1, 8e-3, 0.05)
    assert [(p[f"D_e_{i}"], p[f"D_de_{i}"]) for i in range(9)] == CENTRES


def bending_angle(x_d):
    """Eq 13 read off the block: F_d = beta S_b/(L d) (Eq 10) with S_b = L d."""
    return make().step(0.0, inp(x_d, 0.0, x_d, s_b=0.1 * 8e-3))["F_d_est"]


def test_bending_angle_eq13_in_rad():
    # x = 50 mm: 0.1e-3*125000 - 0.7e-2*2500 + 1.277*50 - 0.533 = 12.5 - 17.5 + 63.85 - 0.533 = 58.317 deg
    assert bending_angle(50.0) == pytest.approx(58.317 * math.pi / 180, rel=REL)
    # x = 0: p0 = -0.533 deg
    assert bending_angle(0.0) == pytest.approx(-0.533 * math.pi / 180, rel=REL)


def test_feed_forward_eq14():
    """V_ff for a force of 1.2 N on either branch (heating at the first sample; cooling after a fall)."""
    s_b = 1.2 / force(50.0, 1.0)                 # the stiffness that makes F_d = 1.2 N at x_d = 50 mm
    c = make(branch_by=0.0)
    assert c.step(0.0, inp(50.0, 0.0, 50.0, 2 * s_b))["V_ff"] == pytest.approx(4.4 + 5 * (2.4 - 0.806) ** 3,
                                                                               rel=REL)
    assert c.step(0.05, inp(50.0, 0.0, 50.0, s_b))["V_ff"] == pytest.approx(3.7 + 5 * (1.2 - 0.768) ** 3, rel=REL)
    c = make()
    assert c.step(0.0, inp(50.0, 0.0, 50.0, s_b))["V_ff"] == pytest.approx(4.4 + 5 * (1.2 - 0.806) ** 3, rel=REL)


def test_first_sample_values():
    c = make()
    out = c.step(0.0, inp(50.0, 0.0, 49.9))
    # Eq 13 + 10: beta = 58.317 deg, F = beta 662.7e-6/(0.1*8e-3)
    F = 58.317 * math.pi / 180 * 662.7e-6 / 8e-4
    v_ff = 4.4 + 5.0 * (F - 0.806) ** 3           # heating at start
    e = 50.0 - 49.9
    s = 5.0 * e + 0.0                             # no past sample: de = dx_d/dt = 0
    v = v_ff + 1.458e-2 * (0.0 + 3.7 * s + 0.01 * (s / 4.0))   # W = 0 on the first sample
    assert out["F_d_est"] == pytest.approx(F, rel=REL)
    assert out["V_ff"] == pytest.approx(v_ff, rel=REL)
    assert out["V_sma2"] == pytest.approx(v, rel=REL)


def test_learning_happens_after_the_output():
    """The first output uses W = 0; the weights afterwards are alpha s H of that sample."""
    c = make()
    out = c.step(0.0, inp(30.0, 0.2, 29.5))
    e, de = 0.5, 0.2
    s = C * e + de
    F = force(30.0, S_MIN)
    assert out["V_sma2"] == pytest.approx(v_heat(F) + PSI * (Q * s + EPS * sat(s / DELTA)), rel=REL)
    assert weights(c) == pytest.approx([ALPHA * s * h for h in hidden(e, de)], rel=REL)


def test_sequence_matches_hand_computation():
    c = make(tau_f=0.0)                           # the printed law: de/dt from the raw x_meas
    seq = [  # t, x_ref, x_ref_dot, x_meas, S_b
        (0.00, 50.0, 0.0, 49.9, S_MIN),
        (0.05, 50.0, 0.0, 49.95, S_MIN),     # de = -(0.05/0.05) = -1, force held
        (0.10, 50.5, 1.0, 50.0, S_MIN),      # force rises: heating
        (0.15, 49.0, -2.0, 49.9, S_MIN),     # force falls: cooling, |s/delta| > 1
        (0.20, 49.0, 0.0, 49.8, 700e-6),     # stiffness rises, x_d held: still cooling (branch by x_d)
        (0.25, 49.5, 0.0, 49.8, 700e-6),     # x_d rises: heating again
    ]
    W = [0.0] * 9
    x_prev = None
    heating = True
    xr_prev = None
    for t, xr, xrd, xm, sb in seq:
        out = c.step(t, inp(xr, xrd, xm, sb))
        F = force(xr, sb)
        if xr_prev is not None:
            heating = True if xr > xr_prev + 1e-6 else False if xr < xr_prev - 1e-6 else heating
        xr_prev = xr
        v_ff = v_heat(F) if heating else v_cool(F)
        e = xr - xm
        de = xrd - ((xm - x_prev) / DT if x_prev is not None else 0.0)
        x_prev = xm
        s = C * e + de
        H = hidden(e, de)
        v = v_ff + PSI * (dot(W, H) + Q * s + EPS * sat(s / DELTA))
        assert 0.0 < v < 6.0                      # no saturation in this sequence
        assert out["F_d_est"] == pytest.approx(F, rel=REL)
        assert out["V_ff"] == pytest.approx(v_ff, rel=REL)
        assert out["V_sma2"] == pytest.approx(v, rel=REL)
        W = learned(W, ALPHA, s, H)
    assert weights(c) == pytest.approx(W, rel=REL)
    assert heating is True


def test_explicit_second_sample():
    """The second sample written out: de from the measured motion, u_RBF = alpha s0 H0 . H1."""
    c = make(tau_f=0.0)
    c.step(0.0, inp(50.0, 0.0, 49.9))
    out = c.step(0.05, inp(50.0, 0.0, 49.95))
    s0 = 5.0 * 0.1
    e1 = 50.0 - 49.95
    de1 = 0.0 - (49.95 - 49.9) / 0.05
    s1 = 5.0 * e1 + de1
    u_rbf = 0.01 * s0 * dot(hidden(0.1, 0.0), hidden(e1, de1))
    F = force(50.0, S_MIN)
    v = 4.4 + 5.0 * (F - 0.806) ** 3 + 1.458e-2 * (u_rbf + 3.7 * s1 + 0.01 * (s1 / 4.0))
    assert out["V_sma2"] == pytest.approx(v, rel=REL)


def test_de_from_the_filtered_position():
    """The default: de/dt from x_meas through two backward-Euler stages (a = tau_f/(tau_f + dt)),
    started at the first measurement; e from the raw x_meas."""
    c = make()
    a = 0.075 / (0.075 + DT)
    c.step(0.0, inp(50.0, 0.0, 49.9))                   # xs = xf = 49.9
    out = c.step(DT, inp(50.0, 0.0, 50.31))             # one 12-bit ADC step up
    xs = a * 49.9 + (1 - a) * 50.31
    xf = a * 49.9 + (1 - a) * xs
    de = -(xf - 49.9) / DT
    assert de == pytest.approx(-8.2 * (1 - a) ** 2, rel=1e-9)     # the raw difference, -8.2 mm/s, times (1-a)^2
    s0, e1 = 5.0 * 0.1, 50.0 - 50.31
    s1 = 5.0 * e1 + de
    u_rbf = 0.01 * s0 * dot(hidden(0.1, 0.0), hidden(e1, de))
    v = v_heat(force(50.0, S_MIN)) + PSI * (u_rbf + Q * s1 + EPS * sat(s1 / DELTA))
    assert out["V_sma2"] == pytest.approx(v, rel=REL)
    assert c.memories()["x_prev"] == pytest.approx(xf, rel=REL)


def test_sign_function_saturates_beyond_delta():
    c = make()
    out = c.step(0.0, inp(40.0, 0.0, 41.0))      # e = -1, s = -5, s/delta = -1.25 -> sat = -1
    F = force(40.0, S_MIN)
    assert out["V_sma2"] == pytest.approx(v_heat(F) + PSI * (Q * -5.0 - EPS), rel=REL)


def test_output_clipped_to_driver_range():
    c = make()
    assert c.step(0.0, inp(70.0, 0.0, 0.0))["V_sma2"] == 6.0
    c.reset()
    assert c.step(0.0, inp(0.0, 0.0, 60.0))["V_sma2"] == 0.0
    c = make(V_max=5.5)
    assert c.step(0.0, inp(70.0, 0.0, 0.0))["V_sma2"] == 5.5


def test_anti_windup_no_learning_when_saturated_high_with_positive_s():
    c = make()
    c.step(0.0, inp(70.0, 0.0, 0.0))            # s = 350 > 0, v >> V_max
    assert weights(c) == [0.0] * 9


def test_anti_windup_no_learning_when_saturated_low_with_negative_s():
    c = make()
    c.step(0.0, inp(0.0, 0.0, 60.0))            # s = -300 < 0, v << 0
    assert weights(c) == [0.0] * 9


def test_learning_when_saturated_against_s():
    """Saturated high (feed-forward alone is > 6 V) but s < 0: the RBF does learn."""
    S_MAX = 895.7e-6
    F = force(70.0, S_MAX)
    assert v_heat(F) > 6.5
    c = make()
    out = c.step(0.0, inp(70.0, 0.0, 70.1, S_MAX))
    assert out["V_sma2"] == 6.0
    s = C * -0.1
    assert weights(c) == pytest.approx([ALPHA * s * h for h in hidden(-0.1, 0.0)], rel=REL)


def test_without_anti_windup_learns_while_saturated():
    c = make(anti_windup=0.0)
    c.step(0.0, inp(70.0, 0.0, 0.0))
    assert weights(c) == pytest.approx([ALPHA * 350.0 * h for h in hidden(70.0, 0.0)], rel=REL)


def test_feed_forward_branch_switch_by_the_force():
    c = make(branch_by=0.0)
    xs = [50.0, 49.0, 49.001, 48.999, 50.0, 50.002, 49.9995]
    F = [force(x, S_MIN) for x in xs]
    # the small moves change F by less than branch_band = 1e-4 N, the large ones by more
    assert abs(F[2] - F[1]) < 1e-4 and abs(F[3] - F[2]) < 1e-4
    assert abs(F[5] - F[4]) < 1e-4 and abs(F[6] - F[5]) < 1e-4
    assert F[1] < F[0] - 1e-4 and F[4] > F[3] + 1e-4
    expected = [v_heat(F[0]),    # start: heating
                v_cool(F[1]),    # falls by more than the band: cooling
                v_cool(F[2]),    # rises within the band: held
                v_cool(F[3]),    # falls within the band: held
                v_heat(F[4]),    # rises by more than the band: heating
                v_heat(F[5]),    # held
                v_heat(F[6])]    # falls within the band: held
    got = [c.step(0.05 * k, inp(x, 0.0, x))["V_ff"] for k, x in enumerate(xs)]
    assert got == pytest.approx(expected, rel=REL)


def test_branch_band_parameter():
    c = make(branch_by=0.0, branch_band=0.05)
    F0, F1 = force(50.0, S_MIN), force(49.0, S_MIN)
    assert 1e-4 < F0 - F1 < 0.05
    c.step(0.0, inp(50.0, 0.0, 50.0))
    assert c.step(0.05, inp(49.0, 0.0, 49.0))["V_ff"] == pytest.approx(v_heat(F1), rel=REL)


def test_feed_forward_branch_by_the_reference():
    """The default: the branch follows x_d; a stiffness change at a held x_d moves F_d along the
    branch it is on (no jump of n1 - m1), a fall of x_d by more than branch_band_x switches."""
    c = make()
    S = [S_MIN, 1.3 * S_MIN, S_MIN, S_MIN, S_MIN, 1.3 * S_MIN]
    xs = [50.0, 50.0, 50.0, 49.0, 49.0 + 5e-7, 49.0]
    F = [force(x, s) for x, s in zip(xs, S)]
    expected = [v_heat(F[0]),    # start: heating
                v_heat(F[1]),    # the stiffness rises, x_d held: the heating branch at the new F_d
                v_heat(F[2]),    # the stiffness falls back: still heating (branch_by = 0 would cool)
                v_cool(F[3]),    # x_d falls: cooling
                v_cool(F[4]),    # x_d rises within branch_band_x = 1e-6 mm: held
                v_cool(F[5])]    # the stiffness rises at a held x_d: still cooling
    got = [c.step(0.05 * k, inp(x, 0.0, x, s))["V_ff"] for k, (x, s) in enumerate(zip(xs, S))]
    assert got == pytest.approx(expected, rel=REL)
    by_force = make(branch_by=0.0)
    assert [by_force.step(0.05 * k, inp(x, 0.0, x, s))["V_ff"] for k, (x, s) in enumerate(zip(xs[:3], S[:3]))] == \
        pytest.approx([v_heat(F[0]), v_heat(F[1]), v_cool(F[2])], rel=REL)


def test_reset_restores_initial_state():
    seq = [inp(50.0, 0.0, 49.0), inp(48.0, -1.0, 49.2), inp(48.0, 0.0, 48.5)]
    c = make()
    first = [c.step(0.05 * k, u) for k, u in enumerate(seq)]
    continued = c.step(0.15, seq[0])
    c.reset()
    m = c.memories()
    assert weights(c) == [0.0] * 9 and m["n_samples"] == 0.0 and m["heating"] == 1.0
    again = [c.step(0.05 * k, u) for k, u in enumerate(seq)]
    assert again == first
    assert continued["V_sma2"] != first[0]["V_sma2"]      # the state did matter


def test_continuous_update_mode():
    c = make(rbf_continuous=1.0)
    c.step(0.0, inp(30.0, 0.0, 29.0))
    assert weights(c) == pytest.approx([ALPHA * 5.0 * DT * h for h in hidden(1.0, 0.0)], rel=REL)


def test_default_learning_is_the_rate():
    """Eq 24 is printed as dW/dt = alpha s H: by default the update is that rate times the period."""
    c = native(EstimatedForceController, DT)
    assert c.params["rbf_continuous"] == 1.0
    c.step(0.0, inp(30.0, 0.0, 29.0))
    assert weights(c) == pytest.approx([ALPHA * 5.0 * DT * h for h in hidden(1.0, 0.0)], rel=REL)
