"""A room heated through a relay with hysteresis: memory states switched by events."""

from smarobot.models import RISING, Block, Diagram, Memory, Param, Port, State, When


class HeatedRoom(Block):
    """C dT/dt = P heating - k (T - T_amb); heating switches on below T_on, off above T_off."""

    params = {"C": Param(1000.0, "J/K", "heat capacity", min=1e-6, max=1e9),
              "k": Param(10.0, "W/K", "heat loss coefficient", min=0.0, max=1e6),
              "P": Param(300.0, "W", "heater power", min=0.0, max=1e6),
              "T_on": Param(19.0, "degC", "switch-on temperature", min=-50.0, max=100.0),
              "T_off": Param(21.0, "degC", "switch-off temperature", min=-50.0, max=100.0)}
    inputs = {"T_amb": Port("degC", "ambient temperature", start=5.0, min=-50.0, max=60.0)}
    outputs = {"T": Port("degC", "room temperature"), "P_heat": Port("W", "heating power")}
    states = {"T": State(15.0, "degC", "room temperature")}
    memories = {"heating": Memory(1.0, "1", "1 while the heater is on")}

    def deriv(self, t, x, u, p):
        return {"T": (p.P * x.heating - p.k * (x.T - u.T_amb)) / p.C}

    def output(self, t, x, u, p):
        return {"T": x.T, "P_heat": p.P * x.heating}

    def events(self, t, x, u, p):
        return [When(p.T_on - x.T, RISING, {"heating": 1}, name="switch_on"),
                When(x.T - p.T_off, RISING, {"heating": 0}, name="switch_off")]


class Thermostat(Diagram):
    """Heated room with an on/off thermostat (relay with hysteresis)."""

    room = HeatedRoom()
    inputs = {"T_amb": "room.T_amb"}
    outputs = {"T": "room.T", "P_heat": "room.P_heat"}
    experiment = {"stop_time": 600.0, "step_size": 1.0}
