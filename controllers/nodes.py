"""The loop's nodes by name: one name per node everywhere, the master's node, a scenario's
`[wiring]` key `node.port`, its `[controller.NODE]` table and the prefix of a block's parameters
in an FMU (`controller.K`, `reader.V_min`, `stiffness_controller.c1`).

    reference            the position reference x_d (its class follows [reference].kind)
    reader               the flex-sensor reader, Eq 34                       FlexSensorReader
    controller           the position controller (the scenario's: the project's or a user's)
    schedule             the open-loop SMA-3 on-off schedule (its class follows the pulses)
    stiffness_reference  the desired stiffness S_d, Eqs 37-38 (its class follows the segments)
    self_sensing         the stiffness sensed from R3, Eq 35                  SelfSensingStiffness
    stiffness_controller the stiffness controller, Eq 36                      StiffnessSmcRbf
    estimator            the controller-side SMA-3 model (an FMU node: the StiffnessModel diagram)

`node_name(cls)` is the node a block class takes in the loop; `BLOCKS` are the project's loop
blocks by class name, what `smarobot export CLASS` takes (controllers/exportable.py).
"""

from __future__ import annotations

from . import REGISTRY
from .references import POSITION_OUTPUTS, StepReference
from .sensing import FlexSensorReader, SelfSensingStiffness
from .stiffness import StiffnessSmcRbf

REFERENCE, READER, CONTROLLER, SCHEDULE = "reference", "reader", "controller", "schedule"
STIFFNESS_REFERENCE, SELF_SENSING = "stiffness_reference", "self_sensing"
STIFFNESS, ESTIMATOR = "stiffness_controller", "estimator"
NODES = (REFERENCE, READER, CONTROLLER, SCHEDULE, STIFFNESS_REFERENCE, SELF_SENSING, STIFFNESS, ESTIMATOR)
# The nodes whose block is always the same class.
FIXED = {READER: FlexSensorReader, SELF_SENSING: SelfSensingStiffness, STIFFNESS: StiffnessSmcRbf}
# The nodes whose class a scenario's data makes (controllers/references.py), known by what they drive.
MADE = {REFERENCE: tuple(POSITION_OUTPUTS), SCHEDULE: ("i_sma3",), STIFFNESS_REFERENCE: ("S_d",)}

# The project's blocks of the loop by class name: the position controllers of the registry, the
# fixed nodes' blocks and the step reference.
BLOCKS = {cls.__name__: cls for cls in (*REGISTRY.values(), StiffnessSmcRbf, FlexSensorReader,
                                        SelfSensingStiffness, StepReference)}


def node_name(cls) -> str:
    """The node a block class takes in the loop: a fixed node's by its class, a reference or a
    schedule by the signals it drives, any other block a position controller ("controller",
    the project's or a user's)."""
    for name, fixed in FIXED.items():
        if cls is fixed:
            return name
    outputs = tuple(getattr(cls, "outputs", ()) or ())
    for name, drives in MADE.items():
        if outputs == drives:
            return name
    return CONTROLLER


__all__ = ["BLOCKS", "CONTROLLER", "ESTIMATOR", "FIXED", "NODES", "READER", "REFERENCE", "SCHEDULE",
           "SELF_SENSING", "STIFFNESS", "STIFFNESS_REFERENCE", "node_name"]
