"""What the controllers know of the plant: the sensor reading (Eq 34) and the self-sensed
stiffness (Eqs 35 and 10). The open-loop stiffness estimate is the plant's own SMA-3 blocks
(models/soft_robot.py StiffnessModel), run as an FMU node of the loop."""

from __future__ import annotations

import sympy as sp

from smarobot.models import Block, Memory, Param, Port, SampledBlock, clip, elements, vector
from smarobot.models.functions import maximum, minimum
from smarobot.models.sensors import FlexSensor
from smarobot.models.stiffness import N_WIRES, BendingStiffness, StiffnessWires

SAMPLE_TOL = 1e-9      # relative: the sample instant, as the FMU and cosim/blocks.py take it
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

    The cubics are fitted to the plant's R3-E3 data (`calibrated`: cosim/calibration.py, on the
    measured, noisy R3; the printed coefficients are not consistent with Table 1: docs/reading.md).
    The branch is heating while R3 falls and cooling while it rises: it switches once R3 has
    moved back by more than `band` from its extreme since the last switch. With tau > 0 that
    decision is taken on R3 low-passed over tau (a noisy measurement); E3 is computed from R3
    itself. Heating before the first sample. E3 is clipped to [E_M, E_A].

    The outputs are the same before and after the update at a sample instant, so a sampled block
    that reads S_a at that instant sees this sample's value (its pre() value, in the FMU) as it
    would an algebraic block's: output() takes the branch the update decides from R3 and the
    memories before the sample, except at the instant of the last sample (`t_sample`), where the
    memories already hold that decision (deciding again would filter R3 a second time).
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
        "band": Param(1e-6, "Ohm", "retreat of the (filtered) R3 from its extreme that switches the branch",
                      min=0.0),
        "tau": Param(0.0, "s", "low-pass time constant of R3 for the branch decision (0: none; matched to the "
                     "R3 measurement noise by the runner)", min=0.0),
    }
    inputs = {"R3": Port("Ohm", "measured resistance R3 of the SMA-3 string")}
    outputs = {"S_a": Port("N.m2", "self-sensed bending stiffness, Eqs 35 and 10"),
               "E3_est": Port("Pa", "self-sensed Young's modulus of SMA-3, Eq 35")}
    memories = {"r_f": Memory(0.0, "Ohm", "R3 low-passed over tau, at the last sample"),
                "r_ext": Memory(0.0, "Ohm", "extreme of the filtered R3 since the last switch"),
                "heating": Memory(1.0, "1", "branch of the last sample: 1 heating, 0 cooling"),
                "started": Memory(0.0, "1", "1 once a sample has been taken"),
                "t_sample": Memory(-1.0, "s", "instant of the last sample")}

    calibrated = ("z_heating", "z_cooling")
    plant_settings: dict = {}

    @staticmethod
    def filtered(x, u, p):
        """R3 low-passed over tau at this sample (R3 itself at the first sample or with tau = 0)."""
        a = sp.Piecewise((1, p.tau <= 0), (1 - sp.exp(-p.period / maximum(p.tau, 1e-12)), True))
        return sp.Piecewise((u.R3, x.started < sp.Rational(1, 2)), (x.r_f + a * (u.R3 - x.r_f), True))

    def switches(self, x, u, p):
        """True where the filtered R3 has moved back by more than band from its extreme."""
        r_f = self.filtered(x, u, p)
        back = sp.Piecewise((r_f - x.r_ext, x.heating > sp.Rational(1, 2)), (x.r_ext - r_f, True))
        return sp.And(x.started > sp.Rational(1, 2), back > p.band)

    def update(self, k, x, u, p):
        r_f, switch = self.filtered(x, u, p), self.switches(x, u, p)
        extreme = sp.Piecewise((r_f, x.started < sp.Rational(1, 2)),
                               (minimum(x.r_ext, r_f), x.heating > sp.Rational(1, 2)), (maximum(x.r_ext, r_f), True))
        return {"r_f": r_f, "r_ext": sp.Piecewise((r_f, switch), (extreme, True)),
                "heating": sp.Piecewise((1 - x.heating, switch), (x.heating, True)), "started": 1,
                "t_sample": k * p.period}

    def output(self, t, x, u, p):
        r = u.R3

        def cubic(z):
            return ((z[0] * r + z[1]) * r + z[2]) * r + z[3]

        e_heat, e_cool = cubic(elements(p, "z_heating")), cubic(elements(p, "z_cooling"))
        sampled_now = sp.Abs(t - x.t_sample) <= SAMPLE_TOL * (1 + sp.Abs(t))   # after this instant's update
        heating = sp.Piecewise((x.heating, sampled_now), (1 - x.heating, self.switches(x, u, p)), (x.heating, True))
        e3 = clip(sp.Piecewise((e_heat, heating > sp.Rational(1, 2)), (e_cool, True)), p.E_M, p.E_A)
        return {"S_a": p.E1 * p.I1 + N_WIRES * e3 * p.I3, "E3_est": e3}
