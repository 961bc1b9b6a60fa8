"""The paper's loop as blocks of the block language: the position and stiffness controllers
(sampled blocks), the references, the sensor reader and self-sensing. The open-loop stiffness
estimator is the plant's own SMA-3 blocks (models/soft_robot.py StiffnessModel), an FMU node of
the loop. Nothing here imports fmpy or the co-simulation: cosim/blocks.py compiles these blocks
for the Python master.

REGISTRY names the position controllers a scenario can list; adding one is its module and one line
here, with its parameters documented (docs/develop.md, "Adding a controller"). A scenario may also
name `path/to/file.py:Class`. The loop's node names and the blocks by class name are in nodes.py,
what `smarobot export` takes in exportable.py.
"""

from .base import Controller, ControllerError
from .estimated_force import EstimatedForceController
from .pi import IncrementalPI
from .references import on_off_stiffness, position_reference, stiffness_reference
from .sensing import FlexSensorReader, SelfSensingStiffness
from .stiffness import StiffnessSmcRbf
from .tde import TimeDelayController

# The position controllers by the names scenarios use.
REGISTRY = {
    "estimated_force": EstimatedForceController,
    "tde": TimeDelayController,
    "pi": IncrementalPI,
}

__all__ = ["Controller", "ControllerError", "EstimatedForceController", "FlexSensorReader", "IncrementalPI",
           "REGISTRY", "SelfSensingStiffness", "StiffnessSmcRbf", "TimeDelayController",
           "on_off_stiffness", "position_reference", "stiffness_reference"]
