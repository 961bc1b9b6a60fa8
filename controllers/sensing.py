"""What the controllers know of the plant: the sensor reading (Eq 34) and the self-sensed
stiffness (Eqs 35 and 10)."""

from __future__ import annotations

import dataclasses
import math

from smarobot.models.sensors import FlexSensor
from smarobot.models.stiffness import N_WIRES, BendingStiffness

from .base import Controller

_FLEX = {k: FlexSensor.params[k].value for k in ("V_min", "V_max", "N1", "N2", "x_s")}
_BEND = {k: BendingStiffness.params[k].value for k in ("E1", "I1", "I3")}


@dataclasses.dataclass
class FlexSensorReader(Controller):
    """x = x_s atan(N1 V_nor)/N2,  V_nor = (V_sensor - V_min)/(V_max - V_min)   (Eq 34)

    The calibration constants default to the sensor's (Table 3); x_s restores the mm scale."""

    inputs = ("V_sensor",)
    outputs = ("x_meas",)
    V_min: float = _FLEX["V_min"]
    V_max: float = _FLEX["V_max"]
    N1: float = _FLEX["N1"]
    N2: float = _FLEX["N2"]
    x_s: float = _FLEX["x_s"]

    def __call__(self, v: float) -> float:
        v_nor = (v - self.V_min) / (self.V_max - self.V_min)
        return self.x_s * math.atan(self.N1 * v_nor) / self.N2

    def step(self, t, u):
        return {"x_meas": self(u["V_sensor"])}


@dataclasses.dataclass
class SelfSensingStiffness(Controller):
    """S_a = E1 I1 + 4 E3(R3) I3 with E3 = z3 R3^3 + z2 R3^2 + z1 R3 + z0 per branch   (Eqs 35, 10)

    The cubics are fitted to the plant's R3-E3 data (smarobot.cosim.calibration, on the measured,
    noisy R3; the printed coefficients are not consistent with Table 1: docs/reading.md). The
    branch is heating while R3 falls and cooling while it rises: it switches once R3 has moved
    back by more than `band` from its extreme since the last switch. With tau > 0 that decision
    is taken on R3 low-passed over tau (a noisy measurement); E3 is computed from R3 itself.
    E3 is clipped to [E_M, E_A].
    """

    inputs = ("R3",)
    outputs = ("S_a", "E3_est")
    z_heating: tuple = (0.0, 0.0, 0.0, 25e9)     # (z3, z2, z1, z0): replace with the plant's fit
    z_cooling: tuple = (0.0, 0.0, 0.0, 25e9)
    E_M: float = 25e9
    E_A: float = 44e9
    E1: float = _BEND["E1"]
    I1: float = _BEND["I1"]
    I3: float = _BEND["I3"]
    band: float = 1e-6        # Ohm
    tau: float = 0.0          # s; 0: no filter

    def reset(self):
        self.r_f = self.r_ext = None
        self.heating = True

    @staticmethod
    def cubic(z, r):
        return ((z[0] * r + z[1]) * r + z[2]) * r + z[3]

    def step(self, t, u):
        r = u["R3"]
        if self.r_f is None:
            self.r_f = self.r_ext = r
        else:
            self.r_f += (1.0 - math.exp(-self.dt / self.tau) if self.tau > 0 else 1.0) * (r - self.r_f)
            back = self.r_f - self.r_ext if self.heating else self.r_ext - self.r_f
            if back > self.band:
                self.heating = not self.heating
                self.r_ext = self.r_f
            else:
                self.r_ext = min(self.r_ext, self.r_f) if self.heating else max(self.r_ext, self.r_f)
        e3 = self.cubic(self.z_heating if self.heating else self.z_cooling, r)
        e3 = min(max(e3, self.E_M), self.E_A)
        return {"S_a": self.E1 * self.I1 + N_WIRES * e3 * self.I3, "E3_est": e3}
