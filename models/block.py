"""The causal block language: Block, Param, Port, State, Memory and When.

A Block declares its parameters, input and output ports, continuous states and memory
(discrete) states as class attributes, and gives its equations as SymPy expressions:

    class FirstOrderLag(Block):
        '''T dx/dt = K u - x'''
        params  = {"T": Param(1.0, "s", "time constant", min=1e-9),
                   "K": Param(1.0, "1", "static gain")}
        inputs  = {"u": "1"}
        outputs = {"y": "1"}
        states  = {"x": State(0.0, "1", "lag state")}

        def deriv(self, t, x, u, p):
            return {"x": (p.K * u.u - x.x) / p.T}

        def output(self, t, x, u, p):
            return {"y": x.x}

`x` holds both the continuous states and the memories, `u` the inputs and `p` the
parameters; each is a namespace of SymPy symbols. Whether an output feeds through an
input directly is read off its expression, so algebraic loops are found at compile time.

Events follow Modelica's `when`/`pre`: `events()` returns When(indicator, direction,
update) records. When the indicator crosses zero in the given direction (+1 rising,
-1 falling, 0 either), every right-hand side of `update` is evaluated with the values
just before the event (Modelica's pre()) and then assigned, all at once. An update may
set memories or re-initialise continuous states. After an update the indicators are
evaluated again and further events fire until none does (event iteration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import sympy as sp

from .errors import ModelError
from .units import UnitError, parse_unit


RISING, FALLING, EITHER = +1, -1, 0


@dataclass(frozen=True)
class Param:
    """A parameter: value, unit, description and optional bounds (checked here and in the FMU)."""

    value: float
    unit: str = "1"
    description: str = ""
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class Port:
    """An input or output port. `start`, `min` and `max` apply when it becomes an FMU input."""

    unit: str = "1"
    description: str = ""
    start: float = 0.0
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class State:
    """A continuous state with its start value."""

    start: float
    unit: str = "1"
    description: str = ""
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class Memory:
    """A discrete state: constant between events, changed only by a When update."""

    start: float
    unit: str = "1"
    description: str = ""


@dataclass
class When:
    """Fire `update` when `indicator` crosses zero in `direction` (+1, -1 or 0)."""

    indicator: sp.Expr
    direction: int = EITHER
    update: dict = field(default_factory=dict)
    name: str = ""


class Namespace:
    """Attribute access to a block's symbols, with an error that lists what exists."""

    def __init__(self, owner: str, kind: str, symbols: dict):
        object.__setattr__(self, "_owner", owner)
        object.__setattr__(self, "_kind", kind)
        object.__setattr__(self, "_symbols", symbols)

    def __getattr__(self, name):
        try:
            return self._symbols[name]
        except KeyError:
            known = ", ".join(self._symbols) or "none"
            raise ModelError(f"{self._owner} has no {self._kind} {name!r} ({self._kind}s: {known})") from None

    def __setattr__(self, name, value):
        raise ModelError(f"{self._owner}: {self._kind}s are read-only inside equations")


def _port(decl) -> Port:
    return Port(decl) if isinstance(decl, str) else decl


def symbol(name: str) -> sp.Symbol:
    """The one SymPy symbol of a flat variable name (all model symbols are real)."""
    return sp.Symbol(name, real=True)


TIME = symbol("time")


class Block:
    """Base class of all plant blocks; see the module docstring."""

    params: dict = {}
    inputs: dict = {}
    outputs: dict = {}
    states: dict = {}
    memories: dict = {}

    def __init__(self, start: dict | None = None, **values):
        """Override parameter values by keyword and state/memory start values with `start`."""
        kind = type(self).__name__
        self.param_values = {}
        for name, value in values.items():
            if name not in self.params:
                known = ", ".join(self.params) or "none"
                raise ModelError(f"{kind}: unknown parameter {name!r} (parameters: {known})")
            self.param_values[name] = _checked_value(f"{kind} parameter {name!r}", value, self.params[name])
        self.start_values = {}
        for name, value in (start or {}).items():
            decl = self.states.get(name) or self.memories.get(name)
            if decl is None:
                raise ModelError(f"{kind}: start value for unknown state {name!r}")
            self.start_values[name] = float(value)

    # Equations: subclasses override what they have.
    def deriv(self, t, x, u, p) -> dict:
        return {}

    def output(self, t, x, u, p) -> dict:
        return {}

    def events(self, t, x, u, p) -> list:
        return []

    # Declarations, normalised.
    @classmethod
    def input_ports(cls) -> dict:
        return {k: _port(v) for k, v in cls.inputs.items()}

    @classmethod
    def output_ports(cls) -> dict:
        return {k: _port(v) for k, v in cls.outputs.items()}

    def param_value(self, name: str) -> float:
        return self.param_values.get(name, self.params[name].value)

    def start_value(self, name: str) -> float:
        decl = self.states.get(name) or self.memories[name]
        return self.start_values.get(name, decl.start)

    @classmethod
    def check_declaration(cls):
        """Raise ModelError for a malformed declaration (bad unit, clashing names)."""
        kind = cls.__name__
        seen = {}
        for group in ("params", "inputs", "outputs", "states", "memories"):
            for name, decl in getattr(cls, group).items():
                if not name.isidentifier():
                    raise ModelError(f"{kind}.{group}: {name!r} is not a valid identifier")
                # inputs and outputs live in their own namespaces; states and memories share x
                space = {"states": "x", "memories": "x"}.get(group, group)
                if (space, name) in seen:
                    raise ModelError(f"{kind}: {name!r} is declared twice ({seen[(space, name)]} and {group})")
                seen[(space, name)] = group
                unit = _port(decl).unit if group in ("inputs", "outputs") else decl.unit
                try:
                    parse_unit(unit)
                except UnitError as e:
                    raise ModelError(f"{kind}.{group}[{name!r}]: {e}") from None


def _checked_value(what: str, value, decl) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{what}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ModelError(f"{what}: value {v} is not finite")
    if decl.min is not None and v < decl.min or decl.max is not None and v > decl.max:
        raise ModelError(f"{what}: value {v} is outside [{decl.min}, {decl.max}]")
    return v
