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

Names and text (docs/blocks.md, "Names"): every name a model declares (parameters,
ports, states, memories, events, blocks, top-level inputs and outputs, the diagram) is
`[A-Za-z][A-Za-z0-9_]*`, at most MAX_NAME characters and not a Python keyword; flat
names join them with "." (`block.port`). The diagram's name is also the FMU's
modelIdentifier, a C identifier and a file name, so it must not be a C keyword nor
start with `fmi2`. Descriptions and units are one line of printable text (no control
characters), at most MAX_DESCRIPTION and MAX_UNIT characters; units have no spaces.
A declaration that breaks a rule is rejected with a ModelError naming it, before any
code is generated.
"""

from __future__ import annotations

import keyword
import math
import numbers
import re
from dataclasses import dataclass, field

import sympy as sp

from .errors import ModelError, finite
from .units import UnitError, parse_unit


RISING, FALLING, EITHER = +1, -1, 0

# --- names and text ---------------------------------------------------------------------
MAX_NAME = 64            # characters of one name (one part of a dotted flat name)
MAX_DESCRIPTION = 1000   # characters of a description
MAX_UNIT = 64            # characters of a unit string
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
C_KEYWORDS = frozenset("""auto break case char const continue default do double else enum extern float for goto
    if inline int long register restrict return short signed sizeof static struct switch typedef union unsigned
    void volatile while _Bool _Complex _Imaginary _Alignas _Alignof _Atomic _Generic _Noreturn _Static_assert
    _Thread_local bool true false asm""".split())
RESERVED_NAMES = frozenset({"time"})   # the independent variable of every equation


def shown_name(text: str, limit: int = 40) -> str:
    return repr(text if len(text) <= limit else text[:limit] + "...")


def check_name(name, what: str) -> str:
    """`name` if it is a name (see the module docstring), else ModelError naming `what`."""
    if not isinstance(name, str):
        raise ModelError(f"{what}: a name must be a string, got {type(name).__name__} {name!r}")
    if not _NAME.match(name):
        raise ModelError(f"{what}: {shown_name(name)} is not a valid name (a letter, then letters, digits or '_': "
                         f"[A-Za-z][A-Za-z0-9_]*)")
    if len(name) > MAX_NAME:
        raise ModelError(f"{what}: name {shown_name(name)} is {len(name)} characters long; at most {MAX_NAME} allowed")
    if keyword.iskeyword(name):
        raise ModelError(f"{what}: {name!r} is a Python keyword and cannot be a name")
    return name


def check_model_name(name, what: str) -> str:
    """A diagram's name: a name that can also be the FMU's modelIdentifier (C and file names)."""
    check_name(name, what)
    if name in C_KEYWORDS:
        raise ModelError(f"{what}: {name!r} is a C keyword; the model name becomes the FMU's modelIdentifier, "
                         f"a C identifier")
    if name.lower().startswith("fmi2"):
        raise ModelError(f"{what}: {name!r} starts with 'fmi2', the prefix the FMI standard reserves for its "
                         f"own C identifiers")
    return name


def check_text(text, what: str, limit: int = MAX_DESCRIPTION) -> str:
    """`text` if it is one line of printable text within `limit` characters, else ModelError."""
    if not isinstance(text, str):
        raise ModelError(f"{what}: expected text (a string), got {type(text).__name__} {text!r}")
    if len(text) > limit:
        raise ModelError(f"{what}: {shown_name(text)} is {len(text)} characters long; at most {limit} allowed")
    for i, ch in enumerate(text):
        code = ord(ch)
        if code < 0x20 or 0x7F <= code < 0xA0:
            raise ModelError(f"{what}: control character {ch!r} at position {i} of {shown_name(text)} "
                             f"(one line of printable text expected)")
        if 0xD800 <= code < 0xE000 or code in (0xFFFE, 0xFFFF):
            raise ModelError(f"{what}: character U+{code:04X} at position {i} is not allowed in text "
                             f"(not a Unicode character XML can carry)")
    return text


EXPERIMENT_KEYS = ("start_time", "stop_time", "step_size", "tolerance")


def check_experiment(exp: dict, where: str) -> None:
    """A diagram's default experiment: known keys, finite numbers, a tolerance in (0, 1), a positive
    step and a stop not before the start."""
    def fail(msg):
        raise ModelError(f"{where}: {msg}")
    for key, value in exp.items():
        if key not in EXPERIMENT_KEYS:
            fail(f"experiment: unknown key {key!r} (known: {', '.join(EXPERIMENT_KEYS)})")
        if not (isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)):
            fail(f"experiment[{key!r}]: expected a finite number, got {value!r}")
    if not 0 < exp.get("tolerance", 1e-6) < 1:
        fail(f"experiment['tolerance']: must lie in (0, 1), got {exp['tolerance']}")
    if exp.get("step_size", 1.0) <= 0:
        fail(f"experiment['step_size']: must be positive, got {exp['step_size']}")
    if "stop_time" in exp and exp["stop_time"] < exp.get("start_time", 0.0):
        fail(f"experiment: stop_time {exp['stop_time']} is before start_time {exp.get('start_time', 0.0)}")


def check_unit_text(unit, what: str) -> str:
    """The text rule for a unit string: printable, at most MAX_UNIT characters, no spaces."""
    check_text(unit, what, MAX_UNIT)
    if any(ch.isspace() for ch in unit):
        raise ModelError(f"{what}: unit {unit!r} contains a space (write e.g. 'N.m', 'W/(m2.K)')")
    return unit


def check_flat_name(name, what: str) -> str:
    """A flat variable or event name: names joined by '.' (each part follows check_name)."""
    if not isinstance(name, str):
        raise ModelError(f"{what}: a name must be a string, got {type(name).__name__} {name!r}")
    for part in name.split("."):
        check_name(part, f"{what} {shown_name(name)}")
    return name


@dataclass(frozen=True)
class Param:
    """A parameter: value, unit, description and optional bounds (checked here and in the FMU).

    tunable=True: the exported FMU lets an importer change it during the simulation (FMI
    variability "tunable": in CoSimulation between steps, in ModelExchange in event mode);
    a fixed parameter is set only before initialisation. Gains, set-points and noise levels
    are tunable; what fixes the structure (a sample period, a switch of form) is not."""

    value: float
    unit: str = "1"
    description: str = ""
    min: float | None = None
    max: float | None = None
    tunable: bool = False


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
    ordered: tuple = ()      # (lower, upper) parameter pairs whose values must not contradict each other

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
        for lower, upper in self.ordered:
            lo, hi = self.param_value(lower), self.param_value(upper)
            if hi < lo:
                raise ModelError(f"{kind}: {upper} = {hi:g} is below {lower} = {lo:g} (the bounds contradict each "
                                 f"other: {lower} <= {upper} is expected)")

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
        """Raise ModelError for a malformed declaration (bad name, text or unit, clashing names)."""
        kind = cls.__name__
        seen = {}
        for group in ("params", "inputs", "outputs", "states", "memories"):
            decls = getattr(cls, group)
            if not isinstance(decls, dict):
                raise ModelError(f"{kind}.{group}: expected a dict of declarations, got {type(decls).__name__}")
            for name, decl in decls.items():
                check_name(name, f"{kind}.{group}")
                where = f"{kind}.{group}[{name!r}]"
                # inputs and outputs live in their own namespaces; states and memories share x
                space = {"states": "x", "memories": "x"}.get(group, group)
                if (space, name) in seen:
                    raise ModelError(f"{kind}: {name!r} is declared twice ({seen[(space, name)]} and {group})")
                seen[(space, name)] = group
                decl = _port(decl) if group in ("inputs", "outputs") else decl
                expected = {"params": Param, "inputs": Port, "outputs": Port, "states": State, "memories": Memory}
                if not isinstance(decl, expected[group]):
                    raise ModelError(f"{where}: expected a {expected[group].__name__}, got {decl!r}")
                if group == "params" and not isinstance(decl.tunable, bool):
                    raise ModelError(f"{where}: tunable must be True or False, got {decl.tunable!r}")
                check_unit_text(decl.unit, f"{where} unit")
                check_text(decl.description, f"{where} description")
                try:
                    parse_unit(decl.unit)
                except UnitError as e:
                    raise ModelError(f"{where}: {e}") from None
                _check_numbers(where, decl, with_start=group != "outputs")   # an output's start is unused


def _finite_number(v) -> bool:
    return isinstance(v, numbers.Real) and finite(v)


def _check_numbers(where: str, decl, with_start: bool) -> None:
    """Declared start values and bounds: finite numbers, bounds ordered, start inside them."""
    lo, hi = getattr(decl, "min", None), getattr(decl, "max", None)
    for label in ("min", "max"):
        v = getattr(decl, label, None)
        if v is not None and not _finite_number(v):
            raise ModelError(f"{where}: {label} must be a finite number or None (unbounded), got {v!r}")
    if lo is not None and hi is not None and lo > hi:
        raise ModelError(f"{where}: min {lo} is greater than max {hi}")
    if not with_start:
        return
    label = "value" if isinstance(decl, Param) else "start"
    v = getattr(decl, label, None)
    if not _finite_number(v):
        raise ModelError(f"{where}: {label} must be a finite number, got {v!r}")
    if lo is not None and v < lo or hi is not None and v > hi:
        raise ModelError(f"{where}: {label} {v} is outside [{lo}, {hi}]")


def _checked_value(what: str, value, decl) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{what}: expected a number, got {value!r}") from None
    except OverflowError:                   # an integer beyond float
        raise ModelError(f"{what}: expected a finite number, got an integer of {len(str(abs(value)))} digits") \
            from None
    if not math.isfinite(v):
        raise ModelError(f"{what}: value {v} is not finite")
    if decl.min is not None and v < decl.min or decl.max is not None and v > decl.max:
        if decl.max is None:
            raise ModelError(f"{what}: value {v:g} is below its declared minimum {decl.min:g}")
        if decl.min is None:
            raise ModelError(f"{what}: value {v:g} is above its declared maximum {decl.max:g}")
        raise ModelError(f"{what}: value {v:g} is outside [{decl.min:g}, {decl.max:g}]")
    return v
