"""Controller: the step() protocol of a plain Python block with named inputs and outputs.

The paper's controllers are blocks of the block language (sampled blocks, run natively by
cosim/blocks.py); this protocol is for a controller written directly in Python (docs/develop.md,
"Adding a controller"): any class with `inputs`, `outputs`, `reset()` and `step(t, u)` works in
the master, and this dataclass base adds checked parameters:

    class Gain(Controller):
        inputs = ("e",)
        outputs = ("u",)
        k: float = 2.0
        def step(self, t, u):            # u: {input name: value}
            return {"u": self.k * u["e"]}

Parameters are dataclass fields with the paper's values as defaults; a scenario overrides
them by name (`with_params`), and an unknown name is an error that lists the known ones.
`reset()` restores the initial internal state; `step(t, inputs)` is called once per sample
time dt and returns the outputs.
"""

from __future__ import annotations

import dataclasses
import math
from smarobot.models.errors import SmarobotError, finite, shown


class ControllerError(SmarobotError, ValueError):
    """A bad controller parameter or input; the message names it."""


@dataclasses.dataclass
class Controller:
    inputs = ()
    outputs = ()
    dt: float = 0.05          # sample time = communication step [s]

    def __post_init__(self):
        self.reset()

    def reset(self):
        pass

    def step(self, t: float, u: dict) -> dict:
        raise NotImplementedError

    @classmethod
    def parameter_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    def with_params(self, **values) -> "Controller":
        """A copy with parameters overridden; rejects unknown names and values of the wrong kind."""
        known = self.parameter_names()
        kind = type(self).__name__
        for name, value in values.items():
            if name not in known:
                raise ControllerError(f"{kind} has no parameter {name!r} (parameters: {', '.join(known)})")
            default = getattr(self, name)
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise ControllerError(f"{kind}.{name}: expected true or false, got {shown(value)}")
            elif isinstance(default, (int, float)):
                if not isinstance(value, (int, float)) or isinstance(value, bool) or (
                        not finite(value) and not (isinstance(value, float) and math.isinf(value)
                                                   and not finite(default))):
                    raise ControllerError(f"{kind}.{name}: expected a finite number, got {shown(value)}")
            elif isinstance(default, tuple) and not isinstance(value, (list, tuple)):
                raise ControllerError(f"{kind}.{name}: expected a list, got {shown(value)}")
            elif isinstance(default, str) and not isinstance(value, str):
                raise ControllerError(f"{kind}.{name}: expected a string, got {shown(value)}")
        fields = {k: (tuple(map(_tuple, v)) if isinstance(v, list) else v) for k, v in values.items()}
        try:
            return dataclasses.replace(self, **fields)
        except ValueError as e:              # a value the block itself rejects (a formula, a mode)
            raise ControllerError(f"{kind}: {e}") from None


def _tuple(v):
    return tuple(v) if isinstance(v, list) else v


def saturate(value: float, lo: float, hi: float) -> float:
    return lo if value < lo else hi if value > hi else value


def sat(value: float) -> float:
    """The boundary-layer sign function: sat(s/delta) (docs/reading.md)."""
    return saturate(value, -1.0, 1.0)
