"""The surroundings of the robot."""

from .block import Block, Param, Port


class Ambient(Block):
    """The ambient temperature, one source for every block that needs it."""

    params = {"T_amb": Param(25.0, "degC", "ambient temperature (Table 2)", min=-50.0, max=80.0)}
    outputs = {"T": Port("degC", "ambient temperature")}

    def output(self, t, x, u, p):
        return {"T": p.T_amb}
