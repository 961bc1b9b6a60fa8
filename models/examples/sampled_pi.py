"""A sampled PI controller closing the loop around a first-order lag: discrete and
continuous blocks in one diagram (time events at every sample instant)."""

from smarobot.models import Diagram, Memory, Param, Port, SampledBlock, clip
from smarobot.models.examples.first_order_lag import Lag


class SampledPI(SampledBlock):
    """Incremental PI: u(k) = clip(u(k-1) + Kp (e(k) - e(k-1)) + Ki period e(k), u_min, u_max),
    e = r - y sampled at t_k = k period and u held until the next sample."""

    params = {"period": Param(0.1, "s", "sample period", min=1e-6, max=1e3),
              "Kp": Param(0.5, "1", "proportional gain", min=0.0, max=1e3),
              "Ki": Param(2.0, "1/s", "integral gain", min=0.0, max=1e3),
              "u_min": Param(-10.0, "V", "lower control limit", min=-1e3, max=1e3),
              "u_max": Param(10.0, "V", "upper control limit", min=-1e3, max=1e3)}
    inputs = {"r": Port("V", "set-point", start=1.0, min=-10.0, max=10.0),
              "y": Port("V", "measured output")}
    outputs = {"u": Port("V", "control, held between samples")}
    memories = {"u": Memory(0.0, "V", "control computed at the last sample"),
                "e1": Memory(0.0, "V", "control error at the last sample")}

    def update(self, k, x, u, p):
        e = u.r - u.y
        return {"u": clip(x.u + p.Kp * (e - x.e1) + p.Ki * p.period * e, p.u_min, p.u_max), "e1": e}

    def output(self, t, x, u, p):
        return {"u": x.u}


class SampledPILoop(Diagram):
    """A first-order lag under sampled PI control (set-point r, output y)."""

    pi = SampledPI()
    lag = Lag()
    connections = [("pi.u", "lag.u"), ("lag.y", "pi.y")]
    inputs = {"r": "pi.r"}
    outputs = {"y": "lag.y", "u": "pi.u"}
    experiment = {"stop_time": 5.0, "step_size": 0.05}
