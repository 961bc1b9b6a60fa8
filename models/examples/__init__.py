"""Canonical small models in the block language; the FMU exporter is tested on them.

Each file imports only `smarobot.models` (no relative imports), so a copy of it anywhere is a
starting point for a model of your own (`smarobot export copy.py:Class`)."""

from .bouncing_ball import BouncingBall
from .first_order_lag import FirstOrderLag
from .sampled_pi import SampledPILoop
from .thermostat import Thermostat
from .van_der_pol import VanDerPol

__all__ = ["BouncingBall", "FirstOrderLag", "SampledPILoop", "Thermostat", "VanDerPol"]
