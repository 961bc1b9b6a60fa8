"""The plant as causal blocks: the block language and the models written in it.

Knows nothing of FMI or fmpy; `smarobot.fmu` turns a compiled Diagram into an FMU.
"""

from .block import EITHER, FALLING, RISING, Block, Memory, ModelError, Param, Port, State, When
from .diagram import Diagram
from .flat import Clock, Event, FlatModel, Variable
from .sampled import SampledBlock, assign, clip, elements, sat, vector

__all__ = ["Block", "Diagram", "Event", "FlatModel", "Memory", "ModelError", "Param", "Port",
           "State", "Variable", "When", "RISING", "FALLING", "EITHER",
           "SampledBlock", "Clock", "vector", "elements", "assign", "clip", "sat"]
