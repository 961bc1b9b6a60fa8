"""Sampled blocks in the language and the reference simulator: declarations, sample
instants counted exactly, pre() semantics, mixing with continuous blocks."""

import math

import numpy as np
import pytest
import sympy as sp
from support.sampled_models import Counter, Follower, Mixed, Simultaneous, Swap, TwoClocks

from smarobot.models import (Diagram, Memory, ModelError, Param, Port, SampledBlock, State, assign, clip,
                             elements, sat, vector)
from smarobot.models.examples import SampledPILoop
from smarobot.models.reference import ReferenceSimulator, SimulationError


def expected_count(t, period, offset=0.0):
    """Samples taken by time t (the one at t included): instants offset + k period, k >= 0."""
    return np.where(t >= offset - 1e-12, np.floor((t - offset) / period + 1e-9) + 1, 0)


def test_flat_model_has_a_clock_and_a_counter():
    m = TwoClocks().compile()
    assert [c.name for c in m.clocks] == ["fast", "slow"]
    assert [(str(c.period), str(c.offset), c.counter) for c in m.clocks] == [
        ("fast.period", "fast.offset", "fast.n_samples"), ("slow.period", "slow.offset", "slow.n_samples")]
    counter = m.variable("fast.n_samples")
    assert (counter.kind, counter.start, counter.unit) == ("memory", 0.0, "1")
    assert m.variable("slow.period").start == 0.08
    assert set(m.clocks[0].updates) == {"fast.count", "fast.stamp", "fast.n_samples"}


def test_offset_defaults_to_zero_when_not_declared():
    m = Simultaneous().compile()
    assert all(c.offset == 0 for c in m.clocks)


def test_communication_step_that_is_not_a_multiple_of_the_period():
    """Steps of 0.03 with periods 0.05 and 0.08 (offset 0.01): every instant is taken exactly once."""
    r = ReferenceSimulator(TwoClocks().compile()).simulate(1.02, 0.03)
    t = r["time"]
    assert np.array_equal(r["fast"], expected_count(t, 0.05))
    assert np.array_equal(r["slow"], expected_count(t, 0.08, 0.01))
    assert np.array_equal(r["fast.n_samples"], r["fast"])
    # the instant of the last sample, from k: offset + k period, never accumulated
    last = 0.01 + (r["slow"][-1] - 1) * 0.08
    assert r["slow.stamp"][-1] == 0.01 + 12 * 0.08 == last
    assert r["fast"][-1] == 21          # 0, 0.05, ..., 1.0


def test_a_sample_at_a_communication_point_is_taken_before_it_is_recorded():
    r = ReferenceSimulator(TwoClocks().compile()).simulate(0.3, 0.05)
    assert list(r["fast"]) == [1, 2, 3, 4, 5, 6, 7]


def test_the_period_is_a_parameter():
    sim = ReferenceSimulator(TwoClocks().compile())
    sim.set("fast.period", 0.1)
    sim.initialize()
    sim.step(0.95)
    assert sim.get("fast.count") == 10
    assert TwoClocks(blocks={"fast": Counter(period=0.25), "slow": Counter()}).compile().variable(
        "fast.period").start == 0.25


def test_a_later_start_time_takes_the_first_instant_at_or_after_it():
    sim = ReferenceSimulator(TwoClocks().compile())
    sim.reset(start_time=0.12)
    sim.initialize()
    assert sim.get("fast.n_samples") == 3 and sim.get("fast.count") == 0    # the next sample, at 0.15, is k = 3
    sim.step(0.03)
    assert sim.get("fast.stamp") == pytest.approx(0.15) and sim.get("fast.count") == 1


def test_swap_uses_pre_values_and_blocks_sample_simultaneously():
    r = ReferenceSimulator(Simultaneous().compile()).simulate(0.5, 0.05)
    n = r["swap.n_samples"]
    assert list(n) == list(range(1, 12))
    # after sample j (j = 0, 1, ...): a = 2 if j is even else 1, b the other one
    assert np.array_equal(r["a"], np.where(n % 2 == 1, 2.0, 1.0))
    assert np.array_equal(r["swap.b"], np.where(n % 2 == 1, 1.0, 2.0))
    # the follower sees swap.a as it was before the same instant
    assert np.array_equal(r["m"], np.where(n % 2 == 1, 1.0, 2.0))


def test_mixed_sampled_integrator_drives_a_continuous_lag():
    """w is piecewise constant; the lag y follows the exponential on each hold interval."""
    rate, h, T = 0.7, 0.05, 0.5
    r = ReferenceSimulator(Mixed().compile(), rtol=1e-11, atol=1e-13).simulate(1.02, 0.03, inputs={"r": rate})
    for t, w, y in zip(r["time"], r["w"], r["y"]):
        j = int(math.floor(t / h + 1e-9))          # samples 0..j taken
        assert w == pytest.approx(rate * h * (j + 1), rel=1e-12)
        yk = 0.0
        for i in range(j):                          # y at t_j, hold interval by hold interval
            yk = rate * h * (i + 1) + (yk - rate * h * (i + 1)) * math.exp(-h / T)
        exact = w + (yk - w) * math.exp(-(t - j * h) / T)
        assert y == pytest.approx(exact, abs=1e-10)


def test_a_sample_can_trigger_a_state_event_at_the_same_instant():
    """integ.high switches when w passes 0.35, which happens at a sample: the event iteration runs after it."""
    r = ReferenceSimulator(Mixed().compile()).simulate(1.02, 0.03, inputs={"r": 1.0})
    first = np.argmax(r["integ.high"] > 0.5)
    assert r["w"][first] > 0.35 >= r["w"][first - 1]
    assert r["w"][first] == pytest.approx(0.4)      # sample k = 7 at 0.35 s; recorded at 0.36


def test_sampled_pi_settles_on_the_set_point():
    r = ReferenceSimulator(SampledPILoop().compile()).simulate(5.0, 0.05, inputs={"r": 1.0})
    assert r["u"][0] == pytest.approx(0.5 * 1.0 + 2.0 * 0.1 * 1.0)      # the sample at t = 0, y = 0
    assert abs(r["y"][-1] - 1.0) < 1e-3
    assert np.max(r["y"]) < 1.05                                        # poles at |z| = 0.85: a small overshoot


def test_zero_period_is_an_error():
    sim = ReferenceSimulator(TwoClocks().compile())
    sim.set("slow.period", 0.0)
    with pytest.raises(SimulationError, match="sampled block 'slow': period 0.0"):
        sim.initialize()


# --- declarations -----------------------------------------------------------------------
def _diagram(block, **kw):
    return Diagram("D", blocks={"b": block}, **kw)


def test_a_sampled_block_needs_a_period():
    class NoPeriod(SampledBlock):
        memories = {"m": Memory(0.0, "1", "m")}

    with pytest.raises(ModelError, match="NoPeriod: a sampled block needs a parameter 'period'"):
        _diagram(NoPeriod()).compile()


def test_the_period_is_a_time():
    class Metres(SampledBlock):
        params = {"period": Param(0.1, "m", "oops")}

    with pytest.raises(ModelError, match=r"Metres.params\['period'\]: .* unit must be 's', not 'm'"):
        _diagram(Metres()).compile()


def test_the_period_default_must_be_positive():
    class Zero(SampledBlock):
        params = {"period": Param(0.0, "s", "sample period")}

    with pytest.raises(ModelError, match="the sample period must be positive, got 0.0"):
        _diagram(Zero()).compile()


def test_the_counter_name_is_reserved():
    class Clash(SampledBlock):
        params = {"period": Param(0.1, "s", "sample period")}
        memories = {"n_samples": Memory(0.0, "1", "mine")}

    with pytest.raises(ModelError, match="'n_samples' is reserved for the sample counter"):
        _diagram(Clash()).compile()


def test_update_of_an_unknown_memory():
    class Bad(Counter):
        def update(self, k, x, u, p):
            return {"cnt": x.count + 1}

    with pytest.raises(ModelError, match=r"update\(\) sets cnt, which are not memories or states of the block "
                                         r"\(count, stamp\)"):
        _diagram(Bad()).compile()


def test_update_must_return_a_dict():
    class Bad(Counter):
        def update(self, k, x, u, p):
            return [x.count]

    with pytest.raises(ModelError, match=r"update\(\) must return a dict, got list"):
        _diagram(Bad()).compile()


def test_update_that_raises_names_the_block():
    class Bad(Counter):
        def update(self, k, x, u, p):
            return {"count": 1 / 0}

    with pytest.raises(ModelError, match=r"block 'b' \(Bad\): update\(\) raised ZeroDivisionError"):
        _diagram(Bad()).compile()


def test_update_condition_is_rejected():
    class Bad(Counter):
        def update(self, k, x, u, p):
            return {"count": x.count > 1}

    with pytest.raises(ModelError, match=r"update\(\)\['count'\] is a condition"):
        _diagram(Bad()).compile()


def test_feedthrough_of_a_sampled_output_is_seen_by_the_loop_check():
    class Direct(Follower):
        def output(self, t, x, u, p):
            return {"m": x.m + u.v}

    d = Diagram("D", blocks={"f": Direct(), "g": Direct()}, connections=[("f.m", "g.v"), ("g.m", "f.v")])
    with pytest.raises(ModelError, match="algebraic loop through blocks"):
        d.compile()
    # without feedthrough the same wiring is fine: the outputs are memories
    Diagram("D", blocks={"f": Follower(), "g": Follower()}, connections=[("f.m", "g.v"), ("g.m", "f.v")]).compile()


# --- vectors and functions -----------------------------------------------------------------
class Rbf(SampledBlock):
    """w_i := clip(w_i + gain c_i e, -1, 1) for three weights; out = sum w_i."""

    params = {"period": Param(0.1, "s", "sample period"), **vector("c", 3, Param([1.0, -2.0, 0.5], "1", "centre"))}
    inputs = {"e": Port("1", "error", start=0.4)}
    outputs = {"out": Port("1", "sum of weights")}
    memories = vector("w", 3, Memory(0.0, "1", "weight"))

    def update(self, k, x, u, p):
        return assign("w", [clip(w + c * u.e, -1, 1) for w, c in zip(elements(x, "w"), elements(p, "c"))])

    def output(self, t, x, u, p):
        return {"out": sum(elements(x, "w"))}


def test_vector_declarations_and_updates():
    assert list(vector("w", 3, Memory(0.0, "1", "weight"))) == ["w_0", "w_1", "w_2"]
    assert vector("c", 2, Param([1.0, 2.0], "mm", "centre"))["c_1"] == Param(2.0, "mm", "centre [1]")
    m = Diagram("D", blocks={"rbf": Rbf()}, inputs={"e": "rbf.e"}, outputs={"out": "rbf.out"}).compile()
    r = ReferenceSimulator(m).simulate(0.3, 0.1, inputs={"e": 0.4})
    # after 4 samples: w = clip(4 * 0.4 c) = [1, -1, 0.8]
    assert [r[f"rbf.w_{i}"][-1] for i in range(3)] == pytest.approx([1.0, -1.0, 0.8])
    assert r["out"][-1] == pytest.approx(0.8)


def test_vector_errors():
    with pytest.raises(ModelError, match="vector 'w': 2 starts given for 3 elements"):
        vector("w", 3, Memory([0.0, 1.0], "1", "w"))
    with pytest.raises(ModelError, match="vector 'w': the length must be a positive integer"):
        vector("w", 0, Memory(0.0))
    with pytest.raises(ModelError, match="has no state 'v_0'"):
        class Probe(Swap):
            def update(self, k, x, u, p):
                return assign("a", elements(x, "v"))
        _diagram(Probe()).compile()


def test_clip_and_sat_are_numbers_for_numbers_and_expressions_otherwise():
    assert clip(2.5, -1, 1) == 1 and clip(-3, -1, 1) == -1 and clip(0.25, -1, 1) == 0.25
    assert sat(-0.5) == -0.5 and sat(7) == 1
    y = sp.Symbol("y", real=True)
    assert sat(y).subs(y, 3) == 1


def test_sampled_block_may_have_states_too():
    class Both(Counter):
        states = {"z": State(0.0, "1", "integral of the count")}

        def deriv(self, t, x, u, p):
            return {"z": x.count}

    r = ReferenceSimulator(_diagram(Both()).compile(), rtol=1e-12, atol=1e-14).simulate(0.1, 0.1)
    assert r["b.z"][-1] == pytest.approx(0.05 * 1 + 0.05 * 2)
