"""Canonical small models in the block language; the FMU exporter is tested on them."""

from .bouncing_ball import BouncingBall
from .first_order_lag import FirstOrderLag
from .sampled_pi import SampledPILoop
from .thermostat import Thermostat
from .van_der_pol import VanDerPol

__all__ = ["BouncingBall", "FirstOrderLag", "SampledPILoop", "Thermostat", "VanDerPol"]
