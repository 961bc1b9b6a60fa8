"""The Van der Pol oscillator, forced by an input: a nonlinear, non-stiff benchmark."""

from smarobot.models import Block, Diagram, Param, Port, State


class VanDerPolOscillator(Block):
    """dx0/dt = x1;  dx1/dt = mu (1 - x0^2) x1 - x0 + u."""

    params = {"mu": Param(1.0, "1", "damping parameter (large: arbitrarily stiff, which the failure tests use)", min=0.0, max=1e300)}
    inputs = {"u": Port("1", "forcing", start=0.0)}
    outputs = {"x0": Port("1", "position"), "x1": Port("1", "velocity")}
    states = {"x0": State(2.0, "1", "position"), "x1": State(0.0, "1", "velocity")}

    def deriv(self, t, x, u, p):
        return {"x0": x.x1, "x1": p.mu * (1 - x.x0**2) * x.x1 - x.x0 + u.u}

    def output(self, t, x, u, p):
        return {"x0": x.x0, "x1": x.x1}


class VanDerPol(Diagram):
    """Van der Pol oscillator with forcing input u."""

    osc = VanDerPolOscillator()
    inputs = {"u": "osc.u"}
    outputs = {"x0": "osc.x0", "x1": "osc.x1"}
    experiment = {"stop_time": 20.0, "step_size": 0.01}
