"""The RBF network of Eqs 16-19 and 24 (controllers/rbf.py) against the written-out Gaussian and
update, in a small sampled block run through the native adapter."""

import math

import pytest
from paper_equations import ALPHA, CENTRES, dot, hidden

from smarobot.controllers import rbf
from smarobot.cosim.blocks import native
from smarobot.models import Memory, Param, Port, SampledBlock, assign, elements

REL = 1e-12


class Net(SampledBlock):
    """u_RBF = W^T H(e, de) of the weights after this sample's learning (Eq 24 with s, learning)."""

    params = {"period": Param(0.05, "s", "sample period"), "rate": Param(ALPHA, "1", "learning rate"),
              **rbf.rbf_params("1", "1")}
    inputs = {"e": Port("1"), "de": Port("1"), "s": Port("1"), "learning": Port("1", start=1.0)}
    outputs = {"u": Port("1", "u_RBF"), **{f"h_{i}": Port("1", "hidden unit") for i in range(rbf.N_CENTRES)}}
    memories = rbf.rbf_memories()

    def H(self, u, p):
        return rbf.hidden(u.e, u.de, elements(p, "D_e"), elements(p, "D_de"), p.sigma)

    def update(self, k, x, u, p):
        W = rbf.learn(elements(x, "w"), self.H(u, p), u.s, p.rate, p.period, p.rbf_continuous, p.rbf_limit,
                      u.learning)
        return assign("w", W)

    def output(self, t, x, u, p):
        H = self.H(u, p)
        return {"u": rbf.output(elements(x, "w"), H), **{f"h_{i}": h for i, h in enumerate(H)}}


def net(**params):
    return native(Net, 0.05, **params)


def layer(n, e, de, s=0.0, learning=1.0, t=0.0):
    y = n.step(t, {"e": e, "de": de, "s": s, "learning": learning})
    return [y[f"h_{i}"] for i in range(9)], y["u"]


def test_table3_centres_and_width():
    p = net().params
    assert [(p[f"D_e_{i}"], p[f"D_de_{i}"]) for i in range(9)] == CENTRES
    assert p["sigma"] == 35.0 and net().vector("w") == [0.0] * 9


def test_hidden_layer_is_squared_norm_gaussian():
    H, _ = layer(net(), 1.0, 2.0)
    # h_1: ||(1, 2) - (-5, -5)||^2 = 36 + 49 = 85
    assert H[0] == pytest.approx(math.exp(-85.0 / 2450.0), rel=REL)
    # h_5: ||(1, 2)||^2 = 5 ; h_9: ||(1, 2) - (5, 5)||^2 = 16 + 9 = 25
    assert H[4] == pytest.approx(math.exp(-5.0 / 2450.0), rel=REL)
    assert H[8] == pytest.approx(math.exp(-25.0 / 2450.0), rel=REL)
    assert H == pytest.approx(hidden(1.0, 2.0), rel=REL)
    assert layer(net(), 0.0, 0.0)[0][4] == 1.0


def test_hidden_layer_other_width():
    # h_8 at X = (0, 0): ||(-2.5, -2.5)||^2 = 12.5, 2 sigma^2 = 8
    assert layer(net(sigma=2.0), 0.0, 0.0)[0][7] == pytest.approx(math.exp(-12.5 / 8.0), rel=REL)


def test_per_sample_learning_and_output():
    n = net()
    H = hidden(0.3, -1.2)
    _, u = layer(n, 0.3, -1.2, s=2.5)
    assert n.vector("w") == pytest.approx([0.01 * 2.5 * h for h in H], rel=REL)      # W = alpha s H (no dt)
    assert u == pytest.approx(0.025 * dot(H, H), rel=REL)                            # W^T H after learning
    H2 = hidden(-0.7, 0.4)
    layer(n, -0.7, 0.4, s=-1.0, t=0.05)
    expected = [0.025 * a - 0.01 * b for a, b in zip(H, H2)]
    assert n.vector("w") == pytest.approx(expected, rel=REL)


def test_no_learning_where_learning_is_zero():
    n = net()
    layer(n, 0.3, -1.2, s=2.5, learning=0.0)
    assert n.vector("w") == [0.0] * 9


def test_continuous_learning_scales_by_the_period():
    n = net(rbf_continuous=1.0)
    H = hidden(1.0, 1.0)
    layer(n, 1.0, 1.0, s=4.0)
    assert n.vector("w") == pytest.approx([0.01 * 4.0 * 0.05 * h for h in H], rel=REL)


def test_limit_scales_weights_back():
    n = net(rate=1.0, rbf_limit=0.5)
    H = hidden(0.0, 0.0)
    _, u = layer(n, 0.0, 0.0, s=10.0)        # unlimited: W = 10 H, output 10 sum(H^2) > 0.5
    raw = [10.0 * h for h in H]
    scale = 0.5 / dot(raw, H)
    assert n.vector("w") == pytest.approx([w * scale for w in raw], rel=REL)
    assert u == pytest.approx(0.5, rel=REL)


def test_limit_not_reached_leaves_weights():
    n = net(rbf_limit=100.0)
    H = hidden(0.0, 0.0)
    layer(n, 0.0, 0.0, s=1.0)
    assert n.vector("w") == pytest.approx([0.01 * h for h in H], rel=REL)


def test_reset_zeroes_weights():
    n = net()
    layer(n, 0.0, 0.0, s=3.0)
    assert any(n.vector("w"))
    n.reset()
    assert n.vector("w") == [0.0] * 9
