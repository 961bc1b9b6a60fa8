"""Test-only sampled blocks and the diagrams the reference and FMU tests share."""

import sympy as sp

from smarobot.models import RISING, Block, Diagram, Memory, Param, Port, SampledBlock, State, When, clip, sat
from smarobot.models.examples.first_order_lag import Lag


class Counter(SampledBlock):
    """count := count + 1 at every sample; stamp := the sample's own instant offset + k period."""

    params = {"period": Param(0.05, "s", "sample period"),
              "offset": Param(0.0, "s", "first sample instant")}
    outputs = {"count": Port("1", "samples counted by the block")}
    memories = {"count": Memory(0.0, "1", "samples counted"),
                "stamp": Memory(-1.0, "s", "instant of the last sample")}

    def update(self, k, x, u, p):
        return {"count": x.count + 1, "stamp": p.offset + k * p.period}

    def output(self, t, x, u, p):
        return {"count": x.count}


class TwoClocks(Diagram):
    """Two counters: period 0.05 from t = 0 and period 0.08 from t = 0.01."""

    fast = Counter()
    slow = Counter(period=0.08, offset=0.01)
    outputs = {"fast": "fast.count", "slow": "slow.count"}
    experiment = {"stop_time": 1.02, "step_size": 0.03}


class Swap(SampledBlock):
    """a, b := pre(b), pre(a): only simultaneous assignment keeps both values."""

    params = {"period": Param(0.05, "s", "sample period")}
    outputs = {"a": Port("1", "first memory")}
    memories = {"a": Memory(1.0, "1", "first"), "b": Memory(2.0, "1", "second")}

    def update(self, k, x, u, p):
        return {"a": x.b, "b": x.a}

    def output(self, t, x, u, p):
        return {"a": x.a}


class Follower(SampledBlock):
    """m := the input at the sample: another block's output, seen as it was before the instant."""

    params = {"period": Param(0.05, "s", "sample period")}
    inputs = {"v": Port("1", "followed signal")}
    outputs = {"m": Port("1", "held sample")}
    memories = {"m": Memory(0.0, "1", "held sample")}

    def update(self, k, x, u, p):
        return {"m": u.v}

    def output(self, t, x, u, p):
        return {"m": x.m}


class Simultaneous(Diagram):
    """A swap and a follower of its output sampling at the same instants."""

    swap = Swap()
    follow = Follower()
    connections = [("swap.a", "follow.v")]
    outputs = {"a": "swap.a", "m": "follow.m"}
    experiment = {"stop_time": 0.5, "step_size": 0.05}


class DiscreteIntegrator(SampledBlock):
    """w(k+1) = w(k) + period r(k): forward Euler in discrete time; also a state event at w = 0.35."""

    params = {"period": Param(0.05, "s", "sample period")}
    inputs = {"r": Port("V/s", "rate", start=1.0, min=-10.0, max=10.0)}
    outputs = {"w": Port("V", "integral, held between samples")}
    memories = {"w": Memory(0.0, "V", "integral"), "high": Memory(0.0, "1", "1 once w exceeded 0.35 V")}

    def update(self, k, x, u, p):
        return {"w": x.w + p.period * u.r}

    def output(self, t, x, u, p):
        return {"w": x.w}

    def events(self, t, x, u, p):     # crosses only at a sample: the event iteration after it
        return [When(x.w - 0.35, RISING, {"high": 1}, name="high")]


class Mixed(Diagram):
    """A sampled integrator driving a continuous lag."""

    integ = DiscreteIntegrator()
    lag = Lag()
    connections = [("integ.w", "lag.u")]
    inputs = {"r": "integ.r"}
    outputs = {"w": "integ.w", "y": "lag.y"}
    experiment = {"stop_time": 1.02, "step_size": 0.03}


class Oscillator(Block):
    """s'' = -s: a smooth signal for sampled functions to chew on."""

    outputs = {"s": Port("1", "position")}
    states = {"s": State(0.9, "1", "position"), "v": State(0.0, "1", "velocity")}

    def deriv(self, t, x, u, p):
        return {"s": x.v, "v": -x.s * 4}

    def output(self, t, x, u, p):
        return {"s": x.s}


class SampledFunctions(SampledBlock):
    """The functions a controller update needs, sampled: sign, tanh, exp, Piecewise, clip, sat."""

    params = {"period": Param(0.07, "s", "sample period"), "offset": Param(0.02, "s", "first sample")}
    inputs = {"e": Port("1", "sampled signal")}
    memories = {"sgn": Memory(0.0, "1", "sign"), "th": Memory(0.0, "1", "tanh"),
                "pw": Memory(0.0, "1", "piecewise"), "sx": Memory(0.0, "1", "sat and exp")}

    def update(self, k, x, u, p):
        e = u.e
        return {"sgn": sp.sign(e), "th": sp.tanh(3 * e) + x.th / 2,
                "pw": sp.Piecewise((e, e > 0.2), (0.5 * e, True)),
                "sx": sat(e / 0.3) + sp.exp(-e**2) + clip(k, 0, 5)}


class FunctionsSampled(Diagram):
    """A continuous oscillator sampled through nonlinear functions."""

    osc = Oscillator()
    f = SampledFunctions()
    connections = [("osc.s", "f.e")]
    outputs = {"s": "osc.s"}
    experiment = {"stop_time": 1.02, "step_size": 0.03}


class IntegrateAndDump(SampledBlock):
    """z' = 1, z := 0 at every sample: a sampled update that re-initialises a continuous state."""

    params = {"period": Param(0.05, "s", "sample period")}
    outputs = {"z": Port("s", "time since the last sample")}
    states = {"z": State(0.3, "s", "time since the last sample")}
    memories = {"peak": Memory(0.0, "s", "z just before the last sample")}

    def deriv(self, t, x, u, p):
        return {"z": 1}

    def update(self, k, x, u, p):
        return {"z": 0, "peak": x.z}

    def output(self, t, x, u, p):
        return {"z": x.z}


class Dump(Diagram):
    """A continuous state reset at every sample."""

    dump = IntegrateAndDump()
    outputs = {"z": "dump.z"}
    experiment = {"stop_time": 1.02, "step_size": 0.03}
