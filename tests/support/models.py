"""Test-only block models."""

import sympy as sp

from smarobot.models import Block, Diagram, Memory, Param, Port, State, When


class Functions(Block):
    """Every function the exporter must print, driven through one state each."""

    params = {"a": Param(0.5, "1", "scale")}
    inputs = {"u": Port("1", "drive", start=0.3, min=-5.0, max=5.0)}
    outputs = {"y": "1", "clipped": "1"}
    states = {"p": State(0.1, "1"), "q": State(-0.2, "1"), "r": State(1.0, "1")}

    def deriv(self, t, x, u, p):
        # a continuous dead zone: a discontinuous right-hand side would need an event
        dead_zone = sp.Piecewise((x.p - 0.5, x.p > 0.5), (x.p + 0.5, x.p < -0.5), (0, True))
        return {"p": sp.erf(x.q) - p.a * sp.cos(x.q) * dead_zone,
                "q": -sp.sin(x.p) + sp.Min(x.r, 1.2) * u.u,
                "r": sp.exp(-x.r) - sp.Max(x.p, 0) * sp.sqrt(x.r**2 + 1) + sp.Abs(x.q) ** 3}

    def output(self, t, x, u, p):
        return {"y": x.p + x.q * u.u, "clipped": sp.Max(sp.Min(x.q, 0.1), -0.1)}


class FunctionsDiagram(Diagram):
    """Piecewise, Min, Max, erf, cos, sin, exp, sqrt, Abs end to end."""

    f = Functions()
    inputs = {"u": "f.u"}
    outputs = {"y": "f.y", "clipped": "f.clipped"}
    experiment = {"stop_time": 5.0, "step_size": 0.01}


Functions = FunctionsDiagram  # noqa: F811  the conftest builds diagrams by this name


class Chatter(Block):
    """An event whose own update flips its indicator back: event iteration cannot converge."""

    states = {"x": State(0.0, "1")}
    memories = {"m": Memory(0.0, "1")}

    def deriv(self, t, x, u, p):
        return {"x": 1}

    def events(self, t, x, u, p):
        return [When((x.x - 1) * (1 - 2 * x.m), 0, {"m": 1 - x.m}, name="flip")]


class ChatterDiagram(Diagram):
    """Chattering events at t = 1."""

    c = Chatter()
    experiment = {"stop_time": 2.0, "step_size": 0.1}
