"""RbfNetwork: Eqs 16-19 and 24 against the written-out Gaussian and update."""

import math

import pytest
from paper_equations import ALPHA, CENTRES, dot, hidden

from smarobot.controllers.rbf import RbfNetwork

REL = 1e-12


def test_table3_centres_and_width():
    net = RbfNetwork()
    assert [tuple(c) for c in net.centres] == CENTRES
    assert net.inv_2s2 == pytest.approx(1.0 / (2 * 35.0**2), rel=REL)
    assert net.W == [0.0] * 9


def test_hidden_layer_is_squared_norm_gaussian():
    net = RbfNetwork()
    H = net.hidden(1.0, 2.0)
    # h_1: ||(1, 2) - (-5, -5)||^2 = 36 + 49 = 85
    assert H[0] == pytest.approx(math.exp(-85.0 / 2450.0), rel=REL)
    # h_5: ||(1, 2)||^2 = 5 ; h_9: ||(1, 2) - (5, 5)||^2 = 16 + 9 = 25
    assert H[4] == pytest.approx(math.exp(-5.0 / 2450.0), rel=REL)
    assert H[8] == pytest.approx(math.exp(-25.0 / 2450.0), rel=REL)
    assert H == pytest.approx(hidden(1.0, 2.0), rel=REL)
    assert net.hidden(0.0, 0.0)[4] == 1.0


def test_hidden_layer_other_width():
    net = RbfNetwork(width=2.0)
    # h_8 at X = (0, 0): ||(-2.5, -2.5)||^2 = 12.5, 2 sigma^2 = 8
    assert net.hidden(0.0, 0.0)[7] == pytest.approx(math.exp(-12.5 / 8.0), rel=REL)


def test_per_sample_learning_and_output():
    net = RbfNetwork(rate=ALPHA)
    H = hidden(0.3, -1.2)
    assert net.output(H) == 0.0
    s = 2.5
    net.learn(s, H, 0.05)                  # W = alpha s H (no dt)
    assert net.W == pytest.approx([0.01 * 2.5 * h for h in H], rel=REL)
    H2 = hidden(-0.7, 0.4)
    assert net.output(H2) == pytest.approx(0.025 * dot(H, H2), rel=REL)
    net.learn(-1.0, H2, 0.05)
    expected = [0.025 * a - 0.01 * b for a, b in zip(H, H2)]
    assert net.W == pytest.approx(expected, rel=REL)


def test_continuous_learning_scales_by_dt():
    net = RbfNetwork(rate=ALPHA, update="continuous")
    H = hidden(1.0, 1.0)
    net.learn(4.0, H, 0.05)
    assert net.W == pytest.approx([0.01 * 4.0 * 0.05 * h for h in H], rel=REL)


def test_limit_scales_weights_back():
    net = RbfNetwork(rate=1.0, limit=0.5)
    H = hidden(0.0, 0.0)
    net.learn(10.0, H, 0.05)               # unlimited: W = 10 H, output 10 sum(H^2) > 0.5
    raw = [10.0 * h for h in H]
    scale = 0.5 / dot(raw, H)
    assert net.W == pytest.approx([w * scale for w in raw], rel=REL)
    assert net.output(H) == pytest.approx(0.5, rel=REL)


def test_limit_not_reached_leaves_weights():
    net = RbfNetwork(rate=0.01, limit=100.0)
    H = hidden(0.0, 0.0)
    net.learn(1.0, H, 0.05)
    assert net.W == pytest.approx([0.01 * h for h in H], rel=REL)


def test_reset_zeroes_weights():
    net = RbfNetwork()
    net.learn(3.0, hidden(0.0, 0.0), 0.05)
    assert any(net.W)
    net.reset()
    assert net.W == [0.0] * 9


def test_unknown_update_mode():
    with pytest.raises(ValueError, match="'sometimes'"):
        RbfNetwork(update="sometimes")
