"""The native adapter (cosim/blocks.py): a block compiled once to one Python step function,
sampled blocks at their instants on the master's grid, the same numbers as the reference simulator."""

import re

import numpy as np
import pytest
import sympy as sp
from support.sampled_models import Counter

from smarobot.cosim.blocks import BlockError, NativeBlock, compiled, native
from smarobot.cosim.master import CoSimulation, block_node
from smarobot.models import Block, Diagram, Param, Port, State
from smarobot.models.examples.sampled_pi import SampledPI
from smarobot.models.reference import ReferenceSimulator

REL = 1e-12


def test_a_block_is_compiled_once_per_class():
    a, b = native(SampledPI, 0.1), native(SampledPI(Kp=2.0), 0.1)
    assert a.code is b.code is compiled(SampledPI)
    assert "sympy" not in a.code.source and "def step(time, u):" in a.code.source
    assert a.step.__code__ is b.step.__code__ and a.params["Kp"] == 0.5 and b.params["Kp"] == 2.0


class Signals(Block):
    """r(t) and y(t): the sampled block's inputs, computed inside the diagram so that the reference
    simulator's samples see their values at the instant (an FMU input would be held from the
    previous communication point)."""

    outputs = {"r": Port("V", "set-point"), "y": Port("V", "measurement")}

    def output(self, t, x, u, p):
        return {"r": 1.0 + 0.5 * sp.sin(t), "y": 0.8 * sp.cos(0.7 * t)}


def test_sampled_pi_against_the_reference_simulator():
    """The same block, the same inputs, sample by sample (period = 2 master steps)."""

    class Loop(Diagram):
        signals = Signals()
        pi = SampledPI(period=0.2, Ki=3.0)
        connections = [("signals.r", "pi.r"), ("signals.y", "pi.y")]
        outputs = {"u": "pi.u"}

    ref = ReferenceSimulator(Loop().compile()).simulate(4.0, 0.1)
    blk, sig = native(SampledPI(period=0.2, Ki=3.0), 0.1), native(Signals)
    got = [blk.step(k * 0.1, sig.step(k * 0.1, {}))["u"] for k in range(41)]
    np.testing.assert_allclose(got, ref["u"], rtol=REL, atol=1e-14)
    assert got[2] != got[1] and got[3] == got[2]           # updated every second step, held between


def test_samples_at_period_and_offset_on_the_master_grid():
    c = native(Counter(period=0.15, offset=0.1), 0.05)
    counts = [c.step(round(k * 0.05, 12), {})["count"] for k in range(12)]
    # instants 0.1, 0.25, 0.4, 0.55: taken at the step they fall on, counted from then on
    assert counts == [0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4]
    assert c.memories()["stamp"] == pytest.approx(0.1 + 3 * 0.15, rel=REL)


def test_reset_starts_again():
    c = native(Counter(), 0.05)
    [c.step(k * 0.05, {}) for k in range(5)]
    c.reset()
    assert c.memories() == {"count": 0.0, "stamp": -1.0, "n_samples": 0.0}
    assert c.step(0.0, {})["count"] == 1.0


@pytest.mark.parametrize("period, offset, message", [
    (0.07, 0.0, "Counter: period 0.07 s is not the master's step dt or a whole multiple of it (dt = 0.05 s)"),
    (0.02, 0.0, "Counter: period 0.02 s is not the master's step dt or a whole multiple of it"),
    (0.1, 0.01, "Counter: offset 0.01 s is not 0 or a whole multiple of the master's step dt (dt = 0.05 s)"),
])
def test_a_period_off_the_grid_is_rejected(period, offset, message):
    with pytest.raises(BlockError, match=re.escape(message)):
        NativeBlock(Counter(period=period, offset=offset), 0.05)


class Lagging(Block):
    params = {"T": Param(1.0, "s", "time constant")}
    inputs = {"u": Port("1", "input")}
    outputs = {"y": Port("1", "output")}
    states = {"y": State(0.0, "1", "lagged input")}

    def deriv(self, t, x, u, p):
        return {"y": (u.u - x.y) / p.T}

    def output(self, t, x, u, p):
        return {"y": x.y}


def test_a_block_with_states_is_a_plant():
    with pytest.raises(BlockError, match="Lagging: a block with continuous states cannot run as a Python block "
                                         "of the master; .* export it as an FMU"):
        native(Lagging)


class Formula(Block):
    """Every kind of expression the printer meets: functions, Piecewise, powers, integers."""

    params = {"a": Param(2.0, "1", "a coefficient")}
    inputs = {"x": Port("1", "argument")}
    outputs = {"y": Port("1", "value"), "z": Port("1", "a constant")}

    def output(self, t, x, u, p):
        v = u.x
        return {"y": sp.Piecewise((sp.exp(-v**2) + sp.atan(v) * p.a, v < 0), (sp.sqrt(v) + v**3 / p.a, True))
                + sp.Abs(v) + sp.sign(v) + sp.tanh(v) * t + sp.Max(v, 1),
                "z": 3}


@pytest.mark.parametrize("x", [-1.5, -0.2, 0.0, 0.3, 2.0])
def test_printed_expressions_evaluate_as_sympy_does(x):
    t = 0.7
    y = native(Formula).step(t, {"x": x})
    expr = Formula().output(sp.Float(t), None, type("U", (), {"x": sp.Float(x)}),
                            type("P", (), {"a": sp.Float(2.0)}))["y"]
    assert y["y"] == pytest.approx(float(expr), rel=REL) and y["z"] == 3.0 and isinstance(y["z"], float)


def test_a_native_block_in_the_master():
    """The master calls the generated function itself; a sampled block feeds an algebraic one."""
    class Double(Block):
        inputs = {"count": Port("1", "count")}
        outputs = {"twice": Port("1", "twice the count")}

        def output(self, t, x, u, p):
            return {"twice": 2 * u.count}

    cosim = CoSimulation(0.05, [], [block_node("double", native(Double)),
                                    block_node("counter", native(Counter(period=0.1), 0.05))])
    r = cosim.run(0.5, progress=False)
    assert list(r["count"]) == [1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6]
    assert np.array_equal(r["twice"], 2 * r["count"])
