"""Python controller blocks: the paper's position and stiffness controllers, the references,
and what the controllers know of the plant (sensor reading, self-sensing). The controller-side
SMA-3 model is an FMU of its own (models.soft_robot.StiffnessModel) in the loop."""

from .base import Controller, ControllerError
from .estimated_force import EstimatedForceController
from .pi import IncrementalPI
from .references import OnOffStiffness, PositionReference, StiffnessReference
from .sensing import FlexSensorReader, SelfSensingStiffness
from .stiffness import StiffnessSmcRbf
from .tde import TimeDelayController

# The position controllers by the names scenarios use.
POSITION_CONTROLLERS = {
    "estimated_force": EstimatedForceController,
    "tde": TimeDelayController,
    "pi": IncrementalPI,
}

__all__ = ["Controller", "ControllerError", "EstimatedForceController", "FlexSensorReader", "IncrementalPI",
           "OnOffStiffness", "POSITION_CONTROLLERS", "PositionReference", "SelfSensingStiffness",
           "StiffnessReference", "StiffnessSmcRbf", "TimeDelayController"]
