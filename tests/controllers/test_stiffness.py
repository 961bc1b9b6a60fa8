"""StiffnessSmcRbf (a sampled block, through the native adapter), Eq 36, against hand computation
with Table 3:

V = psi1 W^T H(0.05 e1, 0.05 de1) + psi1 q1 s1 + psi1 eps1 sat(s1/delta1),  s1 = c1 e1 + de1,
e1 = (S_d - S_a)/1e-6 (in 1e-6 N m^2), de1 = (e1(k) - e1(k-1))/dt (0 at the first sample);
per-sample learning W += alpha1 s1 H after the output; output clipped to [0, V_max].
"""

import pytest
from paper_equations import ALPHA1, C1, DELTA1, DT, EPS1, PSI1, Q1, dot, hidden, learned, sat

from smarobot.controllers import StiffnessSmcRbf
from smarobot.cosim.blocks import native

REL = 1e-12
SCALE = 0.05


def make(dt=DT, **params):
    return native(StiffnessSmcRbf, dt, **params)


def weights(c):
    return c.vector("w")


def inp(s_d_micro, s_a_micro):
    return {"S_d": s_d_micro * 1e-6, "S_a": s_a_micro * 1e-6}


def test_defaults_are_table3():
    c = make()
    p = c.params
    assert tuple(p[k] for k in ("c1", "q1", "eps1", "delta1", "psi1", "alpha1")) == \
        (0.21, 0.05, 0.42e-2, 4.0, 1.92e-2, 0.01)
    assert tuple(p[k] for k in ("V_max", "unit", "rbf_input_scale", "sigma")) == (5.0, 1e-6, 0.05, 35.0)


def test_first_sample_written_out():
    c = make()
    out = c.step(0.0, inp(750.0, 700.0))
    # e1 = 50 (1e-6 N m^2), de1 = 0, s1 = 0.21*50 = 10.5, sat(10.5/4) = 1, W = 0
    assert out["V_sma3"] == pytest.approx(0.0192 * 0.05 * 10.5 + 0.0192 * 0.42e-2 * 1.0, rel=REL)
    # the RBF learned at the scaled input X = (0.05*50, 0) = (2.5, 0)
    assert weights(c) == pytest.approx([0.01 * 10.5 * h for h in hidden(2.5, 0.0)], rel=REL)


def test_second_sample_written_out():
    c = make()
    c.step(0.0, inp(750.0, 700.0))
    out = c.step(0.05, inp(750.0, 712.0))
    e, de = 38.0, (38.0 - 50.0) / 0.05          # de = -240
    s = 0.21 * e + de                            # -232.02
    u_rbf = 0.01 * 10.5 * dot(hidden(2.5, 0.0), hidden(0.05 * e, 0.05 * de))
    v = 0.0192 * u_rbf + 0.0192 * 0.05 * s + 0.0192 * 0.42e-2 * -1.0
    assert v < 0.0
    assert out["V_sma3"] == 0.0


def test_sequence_matches_hand_computation():
    c = make()
    seq = [(750.0, 700.0), (750.0, 705.0), (750.0, 701.0), (760.0, 702.0), (760.0, 758.5), (760.0, 759.0),
           (760.0, 760.2)]
    W = [0.0] * 9
    e_prev = None
    outputs = []
    for k, (sd, sa) in enumerate(seq):
        e = (sd * 1e-6 - sa * 1e-6) / 1e-6
        de = (e - e_prev) / DT if e_prev is not None else 0.0
        e_prev = e
        s = C1 * e + de
        H = hidden(SCALE * e, SCALE * de)
        v = PSI1 * dot(W, H) + PSI1 * Q1 * s + PSI1 * EPS1 * sat(s / DELTA1)
        saturated = (v >= 5.0 and s > 0) or (v <= 0.0 and s < 0)
        if not saturated:
            W = learned(W, ALPHA1, s, H)
        outputs.append(min(max(v, 0.0), 5.0))
        got = c.step(0.05 * k, inp(sd, sa))["V_sma3"]
        assert got == pytest.approx(outputs[-1], rel=REL, abs=0.0)
    assert weights(c) == pytest.approx(W, rel=REL)
    assert any(o == 0.0 for o in outputs) and any(o > 0.0 for o in outputs)


def test_rbf_input_scaling():
    c = make(rbf_input_scale=0.1)
    c.step(0.0, inp(800.0, 700.0))               # e1 = 100, s1 = 21, X = (10, 0)
    assert weights(c) == pytest.approx([0.01 * 21.0 * h for h in hidden(10.0, 0.0)], rel=REL)


def test_unit_parameter():
    c = make(unit=1e-3)
    out = c.step(0.0, {"S_d": 0.75, "S_a": 0.70})   # e1 = 50 in the unit 1e-3
    assert out["V_sma3"] == pytest.approx(0.0192 * 0.05 * 10.5 + 0.0192 * 0.42e-2, rel=REL)


def test_small_error_inside_boundary_layer():
    c = make()
    out = c.step(0.0, inp(750.0, 740.0))         # s1 = 2.1, sat(2.1/4) = 0.525
    assert out["V_sma3"] == pytest.approx(0.0192 * (0.05 * 2.1 + 0.42e-2 * 0.525), rel=REL)


def test_anti_windup_high():
    c = make()
    c.step(0.0, inp(760.0, 760.0))               # e1 = 0: s = 0, W stays 0
    out = c.step(0.05, inp(760.0, 460.0))        # e1 = 300, de1 = 6000: v = 0.0192*(0.05*6063 + ...) > 5
    assert out["V_sma3"] == 5.0
    assert weights(c) == [0.0] * 9


def test_anti_windup_low():
    c = make()
    out = c.step(0.0, inp(700.0, 800.0))         # e1 = -100, s1 = -21 < 0, v < 0
    assert out["V_sma3"] == 0.0
    assert weights(c) == [0.0] * 9


def test_without_anti_windup_learns_while_saturated():
    c = make(anti_windup=0.0)
    c.step(0.0, inp(700.0, 800.0))
    assert weights(c) == pytest.approx([0.01 * -21.0 * h for h in hidden(-5.0, 0.0)], rel=REL)


def test_learning_when_saturated_against_s():
    """Saturated at 0 V with s1 > 0 (a large negative RBF output): the RBF keeps learning."""
    c = make(anti_windup=0.0)
    c.step(0.0, inp(0.0, 1000.0))                # e1 = -1000: W = -2.1 H(-50, 0)
    W0 = weights(c)
    # anti-windup on, from these weights and no past sample
    c = native(StiffnessSmcRbf(start={f"w_{i}": w for i, w in enumerate(W0)}), DT)
    out = c.step(0.05, inp(760.0, 750.0))        # e1 = 10, de1 = 0 (no past sample), s1 = 2.1
    H = hidden(0.5, 0.0)
    v = 0.0192 * dot(W0, H) + 0.0192 * (0.05 * 2.1 + 0.42e-2 * 2.1 / 4)
    assert v < 0.0 and out["V_sma3"] == 0.0
    assert weights(c) == pytest.approx(learned(W0, 0.01, 2.1, H), rel=REL)


def test_reset_restores_initial_state():
    seq = [inp(750.0, 700.0), inp(750.0, 705.0), inp(750.0, 701.0)]
    c = make()
    first = [c.step(0.05 * k, u) for k, u in enumerate(seq)]
    continued = c.step(0.15, seq[0])
    c.reset()
    assert weights(c) == [0.0] * 9 and c.memories()["n_samples"] == 0.0
    assert [c.step(0.05 * k, u) for k, u in enumerate(seq)] == first
    assert continued != first[0]


def test_declares_voltage_drive_of_sma3():
    assert StiffnessSmcRbf.plant_settings == {"stiffness_heat.drive": 1.0}
