"""A gain feeding a first-order lag: the smallest diagram with a connection."""

from smarobot.models import Block, Diagram, Param, Port, State


class Gain(Block):
    """y = k u (direct feedthrough)."""

    params = {"k": Param(2.0, "1", "gain", min=-1e6, max=1e6)}
    inputs = {"u": Port("V", "input signal", start=1.0, min=-100.0, max=100.0)}
    outputs = {"y": Port("V", "amplified signal")}

    def output(self, t, x, u, p):
        return {"y": p.k * u.u}


class Lag(Block):
    """T dy/dt = u - y."""

    params = {"T": Param(0.5, "s", "time constant", min=1e-6, max=1e6)}
    inputs = {"u": Port("V", "lag input")}
    outputs = {"y": Port("V", "lag output")}
    states = {"y": State(0.0, "V", "lag state")}

    def deriv(self, t, x, u, p):
        return {"y": (u.u - x.y) / p.T}

    def output(self, t, x, u, p):
        return {"y": x.y}


class FirstOrderLag(Diagram):
    """Gain and first-order lag: y(t) = k u (1 - exp(-t/T)) for a constant input u."""

    gain = Gain()
    lag = Lag()
    connections = [("gain.y", "lag.u")]
    inputs = {"u": "gain.u"}
    outputs = {"y": "lag.y"}
    experiment = {"stop_time": 3.0, "step_size": 0.01}
