"""SoftRobot: the whole plant of the paper, as one diagram (docs/model.md, docs/reading.md 1.1).

 i_SMA-3 / V_SMA-3 ─► stiffness_heat ─► stiffness_phase ─► stiffness_wires ─► stiffness ─► S_b ─┐
                           ▲  R3 ◄───────────────────────────────┘                                 │
 V_SMA-2 / PWM ─► driver ─► tendon_heat ─► tendon_phase ─► sigma ─► tendon ─► moment ─► bend ◄──┘
                     T3 ──────┘  ▲ R2 ◄────────┘   ▲ strain ◄────────┘ ◄── beta ──────┘  │
                                                                                         x ─► flex ─► V_sensor
 R3 ─► r3_meter ─► R3_meas (the self-sensing's measurement)
"""

from .actuator import Tendon, TendonHeat, TendonPhase
from .bending import ConstantCurvatureBend
from .diagram import Diagram
from .environment import Ambient
from .sensors import FlexSensor, PwmDriver, ResistanceMeter
from .stiffness import BendingStiffness, StiffnessHeat, StiffnessPhase, StiffnessWires


# The rig's instruments made ideal (continuous, noiseless): for a linearisation (the Jacobian of a
# quantiser is zero) and for experiments on the physics alone. FMU variable names of SoftRobot.
IDEAL_INSTRUMENTS = {"flex.adc_bits": 0.0, "flex.noise_std": 0.0, "flex.drift_std": 0.0,
                     "driver.pwm_levels": 0.0, "r3_meter.noise_std": 0.0}
# SMA-2 held on its branch, both ways and without reversals: the plant on which a linearisation
# along a branch holds globally (an analysis device, not the rig).
HELD_BRANCH = {"tendon_phase.hold_branch": 1.0}

# The SMA-3 stiffness subsystem, wired the same in the plant and in the controller-side model.
STIFFNESS_CONNECTIONS = [
    ("ambient.T", "stiffness_heat.T_amb"), ("ambient.T", "stiffness_wires.T_amb"),
    ("stiffness_heat.T", "stiffness_phase.T"), ("stiffness_heat.heating", "stiffness_phase.heating"),
    ("stiffness_phase.xi", "stiffness_wires.xi"), ("stiffness_heat.T", "stiffness_wires.T"),
    ("stiffness_wires.R", "stiffness_heat.R"), ("stiffness_wires.E", "stiffness.E3"),
]
STIFFNESS_INPUTS = {"i_sma3": "stiffness_heat.i", "V_sma3": "stiffness_heat.V"}
STIFFNESS_OUTPUTS = {"S_b": "stiffness.S_b", "E3": "stiffness_wires.E", "R3": "stiffness_wires.R",
                     "T3": "stiffness_heat.T", "xi3": "stiffness_phase.xi"}


class StiffnessModel(Diagram):
    """The SMA-3 stiffness subsystem alone (Eqs 1-11): the controller-side model of open-loop stiffness control."""

    ambient = Ambient()
    stiffness_heat = StiffnessHeat()
    stiffness_phase = StiffnessPhase()
    stiffness_wires = StiffnessWires()
    stiffness = BendingStiffness()
    connections = STIFFNESS_CONNECTIONS
    inputs = STIFFNESS_INPUTS
    outputs = STIFFNESS_OUTPUTS
    experiment = {"stop_time": 115.0, "step_size": 0.05}


class SoftRobot(StiffnessModel):
    """SMA soft robot with tunable stiffness (Li 2019): SMA-3 stiffness wires, SMA-2 tendon, backbone, sensors."""

    # the stiffness blocks are StiffnessModel's (Diagram collects blocks through the class hierarchy)
    driver = PwmDriver()
    tendon_heat = TendonHeat()
    tendon_phase = TendonPhase()
    tendon = Tendon()
    bend = ConstantCurvatureBend()
    flex = FlexSensor()
    r3_meter = ResistanceMeter()

    connections = STIFFNESS_CONNECTIONS + [
        ("ambient.T", "tendon_heat.T_amb"), ("ambient.T", "tendon_phase.T_amb"),
        ("stiffness_heat.T", "tendon_heat.T_sma3"), ("stiffness_wires.R", "r3_meter.R"),
        ("stiffness.S_b", "bend.S_b"),
        # SMA-2: voltage -> temperature -> phase and stress -> tendon force -> bending
        ("driver.V2", "tendon_heat.V2"), ("tendon_phase.R", "tendon_heat.R"),
        ("tendon_heat.T", "tendon_phase.T"), ("tendon_heat.T_dot", "tendon_phase.T_dot"),
        ("tendon.eps", "tendon_phase.eps"), ("tendon.eps_dot", "tendon_phase.eps_dot"),
        ("tendon_phase.sigma", "tendon.sigma"), ("tendon.M", "bend.M"),
        ("tendon_heat.A_c", "tendon.A_c"), ("tendon_heat.length", "tendon.length"),
        ("bend.beta", "tendon.beta"), ("bend.omega", "tendon.omega"),
        ("bend.x", "flex.x"),
    ]
    inputs = {"V_sma2": "driver.V_cmd", "PWM_sma2": "driver.pwm", **STIFFNESS_INPUTS}
    outputs = {"x": "bend.x", "V_sensor": "flex.V", "F_d": "tendon.F", "beta": "bend.beta", **STIFFNESS_OUTPUTS,
               "T2": "tendon_heat.T", "xi2": "tendon_phase.xi", "sigma2": "tendon_phase.sigma",
               "R3_meas": "r3_meter.R_meas"}
    experiment = {"stop_time": 500.0, "step_size": 0.05}


# The controller-side model is a model of the rig, not a copy of the plant: by default its SMA-3
# parameters are the plant's as an identification from Fig. 3-type data would get them, the
# convection h(T) of Eq 2 within 5 % and the transformation temperatures within 1 K (the paper's own
# Eqs 1-11 agree with its experiments "qualitatively"). docs/model.md states the default mismatch.
ESTIMATOR_MISMATCH = {"h": 0.05, "T": 1.0}      # relative error of h(T), offset of A_s, A_f, M_s, M_f [K]


def estimator_parameters(mismatch: float = 1.0) -> dict:
    """Start values of StiffnessModel for the default identification error scaled by `mismatch`
    (0: the plant's own parameters; 1: ESTIMATOR_MISMATCH)."""
    if not (isinstance(mismatch, (int, float)) and not isinstance(mismatch, bool) and 0.0 <= mismatch <= 10.0):
        raise ValueError(f"estimator mismatch: expected a number in [0, 10], got {mismatch!r}")
    h, dT = 1.0 + mismatch * ESTIMATOR_MISMATCH["h"], mismatch * ESTIMATOR_MISMATCH["T"]
    heat, phase = StiffnessHeat.params, StiffnessPhase.params
    values = {f"stiffness_heat.{k}": heat[k].value * h for k in ("a1", "a2", "a3", "a4")}       # h(T) of Eq 2
    values.update({f"stiffness_phase.{k}": phase[k].value + dT for k in ("A_s", "A_f", "M_s", "M_f")})
    return values
