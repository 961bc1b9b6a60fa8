"""A bouncing ball: a state event that re-initialises a continuous state."""

from smarobot.models import FALLING, Block, Diagram, Param, Port, State, When


class Ball(Block):
    """dh/dt = v, dv/dt = -g; when h falls through 0: v := -e pre(v)."""

    params = {"g": Param(9.81, "m/s2", "gravity", min=0.0, max=100.0),
              "e": Param(0.7, "1", "coefficient of restitution", min=0.0, max=1.0)}
    outputs = {"h": Port("m", "height"), "v": Port("m/s", "velocity")}
    states = {"h": State(1.0, "m", "height"), "v": State(0.0, "m/s", "velocity")}

    def deriv(self, t, x, u, p):
        return {"h": x.v, "v": -p.g}

    def output(self, t, x, u, p):
        return {"h": x.h, "v": x.v}

    def events(self, t, x, u, p):
        return [When(x.h, FALLING, {"v": -p.e * x.v}, name="bounce")]


class BouncingBall(Diagram):
    """A ball dropped from 1 m (it comes to rest, Zeno-like, at about 2.56 s)."""

    ball = Ball()
    outputs = {"h": "ball.h", "v": "ball.v"}
    experiment = {"stop_time": 2.0, "step_size": 0.01}
