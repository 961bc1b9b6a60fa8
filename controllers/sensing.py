"""What the controllers know of the plant: the sensor reading (Eq 34) and the self-sensed
stiffness (Eqs 35 and 10). The open-loop stiffness estimate is the plant's own SMA-3 blocks
(models/soft_robot.py StiffnessModel), run as an FMU node of the loop."""

from __future__ import annotations

import sympy as sp

from smarobot.models import Block, Memory, Param, Port, SampledBlock, clip, elements, vector
from smarobot.models.sensors import FlexSensor
from smarobot.models.stiffness import N_WIRES, BendingStiffness, StiffnessWires

_FLEX = FlexSensor.params
_BEND = BendingStiffness.params
_WIRES = StiffnessWires.params


class FlexSensorReader(Block):
    """x = x_s atan(N1 V_nor)/N2,  V_nor = (V_sensor - V_min)/(V_max - V_min)   (Eq 34)

    An algebraic block: the calibration constants default to the sensor's (Table 3); x_s
    restores the mm scale."""

    params = {k: Param(_FLEX[k].value, _FLEX[k].unit, _FLEX[k].description, _FLEX[k].min, _FLEX[k].max)
              for k in ("V_min", "V_max", "N1", "N2", "x_s")}
    inputs = {"V_sensor": Port("V", "flex sensor voltage")}
    outputs = {"x_meas": Port("mm", "measured tip position x, Eq 34")}

    def output(self, t, x, u, p):
        v_nor = (u.V_sensor - p.V_min) / (p.V_max - p.V_min)
        return {"x_meas": p.x_s * sp.atan(p.N1 * v_nor) / p.N2}


class SelfSensingStiffness(SampledBlock):
    """S_a = E1 I1 + 4 E3(R3) I3 with E3 = z3 R3^3 + z2 R3^2 + z1 R3 + z0 per branch   (Eqs 35, 10)

    The cubics are fitted to the plant's own R3-E3 data (`calibrated`: cosim/calibration.py; the
    printed coefficients are not consistent with Table 1: docs/reading.md). The branch is heating
    while R3 falls and cooling while it rises (by more than `band` per sample), held otherwise;
    heating before the first sample. E3 is clipped to [E_M, E_A].

    The outputs are computed from the input R3 and the memories as they were before the sample
    (the branch rule is in output(); the update stores R3 and the branch). So a sampled block
    that reads S_a at the same instant sees this sample's value, as an algebraic block's.
    """

    params = {
        "period": Param(0.05, "s", "sample period (the scenario's dt)", min=1e-6),
        **vector("z_heating", 4, Param([0.0, 0.0, 0.0, 25e9], "Pa", "Eq 35 heating cubic (z3, z2, z1, z0) "
                                       "in R3 [Ohm]; calibrated on the plant")),
        **vector("z_cooling", 4, Param([0.0, 0.0, 0.0, 25e9], "Pa", "Eq 35 cooling cubic (z3, z2, z1, z0) "
                                       "in R3 [Ohm]; calibrated on the plant")),
        "E_M": Param(_WIRES["E_M"].value, "Pa", "lower clip of E3: " + _WIRES["E_M"].description, min=0.0),
        "E_A": Param(_WIRES["E_A"].value, "Pa", "upper clip of E3: " + _WIRES["E_A"].description, min=0.0),
        **{k: Param(_BEND[k].value, _BEND[k].unit, _BEND[k].description, _BEND[k].min) for k in ("E1", "I1", "I3")},
        "band": Param(1e-6, "Ohm", "change of R3 per sample that switches the branch", min=0.0),
    }
    inputs = {"R3": Port("Ohm", "measured resistance R3 of the SMA-3 string")}
    outputs = {"S_a": Port("N.m2", "self-sensed bending stiffness, Eqs 35 and 10"),
               "E3_est": Port("Pa", "self-sensed Young's modulus of SMA-3, Eq 35")}
    memories = {"r_prev": Memory(0.0, "Ohm", "R3 at the last sample"),
                "heating": Memory(1.0, "1", "branch of the last sample: 1 heating, 0 cooling"),
                "started": Memory(0.0, "1", "1 once a sample has been taken")}

    calibrated = ("z_heating", "z_cooling")
    plant_settings: dict = {}

    @staticmethod
    def branch(x, u, p, heating, cooling, held):
        """`heating` while R3 falls, `cooling` while it rises, `held` otherwise and before the
        first sample: from R3 and the memories before the sample."""
        return sp.Piecewise((held, x.started < sp.Rational(1, 2)), (heating, u.R3 < x.r_prev - p.band),
                            (cooling, u.R3 > x.r_prev + p.band), (held, True))

    def update(self, k, x, u, p):
        return {"r_prev": u.R3, "heating": self.branch(x, u, p, 1, 0, x.heating), "started": 1}

    def output(self, t, x, u, p):
        r = u.R3

        def cubic(z):
            return ((z[0] * r + z[1]) * r + z[2]) * r + z[3]

        e_heat, e_cool = cubic(elements(p, "z_heating")), cubic(elements(p, "z_cooling"))
        held = sp.Piecewise((e_heat, x.heating > sp.Rational(1, 2)), (e_cool, True))
        e3 = clip(self.branch(x, u, p, e_heat, e_cool, held), p.E_M, p.E_A)
        return {"S_a": p.E1 * p.I1 + N_WIRES * e3 * p.I3, "E3_est": e3}
