"""What every section of a scenario file is checked against: the limits, the sections' frozen
dataclasses, the key paths of error messages and the checker every error goes through (one line
naming the file, the key and what was expected)."""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from smarobot.controllers.expressions import ExpressionError, with_derivatives
from smarobot.models.catalog import DEFAULT
from smarobot.models.errors import MAX_INT_DIGITS, SmarobotError, finite

MAX_FILE_BYTES = 1 << 20
MAX_ROWS = 200                # rows of [reference] and [stiffness] together (segments, pulses)
MAX_ITEMS = {"controllers": 32, "metrics": 100, "fmus": 16, "record": 1000}   # each costs a run, a metric, an FMU
MAX_VALUES = 50_000_000
DIVIDES_RTOL = 1e-9
# The command delay (s): the microcontroller's read, compute and PWM update after a sample (assumed;
# docs/model.md). Not zero: a fixed-step master over the loop's FMUs needs two communication steps.
DELAY = 0.002
PARAMETER_SCALE = 1e6

# The keys each kind takes besides `kind` (the one list of the kinds), and the columns of its rows.
REFERENCE_KEYS = {"step": ("at", "value", "initial"), "square": ("segments",), "sine": ("segments", "initial"),
                  "expr": ("expr", "start", "initial")}
REFERENCE_ROWS = {"square": ("start", "stop", "level"), "sine": ("start", "stop", "offset", "amplitude", "frequency")}
STIFFNESS_KEYS = {"none": (), "open_loop": ("pulses",), "closed_loop": ("segments", "initial")}
STIFFNESS_ROWS = {"open_loop": ("start", "stop", "current"), "closed_loop": ("start", "stop", "expr")}
METRIC_KINDS = ("rms_error", "max_min_error", "settling_time", "stiffness_error")
REFERENCE_KINDS, STIFFNESS_KINDS = tuple(REFERENCE_KEYS), tuple(STIFFNESS_KEYS)
TOP_KEYS = ("title", "figure", "duration", "dt", "delay", "seed", "controllers", "plant", "reference", "stiffness",
            "controller", "metrics", "fmus", "wiring", "record", "ablations")


class ScenarioError(SmarobotError, ValueError):
    """A scenario file that cannot run; the message is one line naming the file and the key."""


@dataclass(frozen=True)
class Plant:
    fmu: str = DEFAULT                               # catalog diagram or .fmu path
    parameters: dict = field(default_factory=dict)  # FMU variable -> start value


@dataclass(frozen=True)
class Reference:
    """The desired position; None leaves the reference block's default (controllers/references.py)."""
    kind: str
    at: float | None = None
    value: float | None = None
    initial: float | None = None
    start: float | None = None
    segments: tuple = ()
    expr: str | None = None

    def parameters(self) -> dict:
        """The keyword arguments of controllers.position_reference."""
        return {k: v for k, v in (("kind", self.kind), ("at", self.at), ("value", self.value),
                                  ("initial", self.initial), ("start", self.start), ("expr", self.expr))
                if v is not None} | ({"segments": self.segments} if self.segments else {})


@dataclass(frozen=True)
class Stiffness:
    kind: str = "none"
    pulses: tuple = ()            # open_loop: (start, stop, current A)
    segments: tuple = ()          # closed_loop: (start, stop, formula of S_d in 1e-6 N m2)
    initial: float | None = None  # closed_loop: S_d outside the segments (None: the block's default)


@dataclass(frozen=True)
class Metric:
    kind: str
    window: tuple
    name: str
    paper: dict = field(default_factory=dict)
    tolerance: float = 1.0        # settling band [mm]


@dataclass(frozen=True)
class ExtraFmu:
    name: str
    fmu: str
    inputs: dict                  # FMU variable -> signal
    outputs: dict                 # FMU variable -> signal
    parameters: dict



def show(path) -> str:
    text = str(path)
    return text if text.isprintable() else json.dumps(text)


def key_part(name) -> str:
    """A TOML key as it appears in a key path: bare when plain, quoted (escaped, one line) otherwise."""
    name = str(name)
    return name if re.fullmatch(r"[A-Za-z0-9_.\-]+", name) else json.dumps(name)


def join(key: str, part) -> str:
    return f"{key}.{key_part(part)}" if key else key_part(part)


def shown(value, limit=60) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and not finite(value):
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."



class Checker:
    def __init__(self, path: Path):
        self.path = path

    def fail(self, key: str, expected: str, got=None):
        got_text = "" if got is None else f", got {shown(got)}"
        raise ScenarioError(f"{show(self.path)}: {key}: expected {expected}{got_text}")

    def table(self, data, key, allowed=None, required=()):
        """A table whose keys are among `allowed` (None: any) and include `required`."""
        if not isinstance(data, dict):
            self.fail(key, "a table", data)
        if allowed is not None:
            for k in data:
                if k not in allowed:
                    self.fail(join(key, k), f"one of the keys {', '.join(allowed)} (unknown key)")
        for k in required:
            if k not in data:
                self.fail(join(key, k), "a value (missing key)")
        return data

    def number(self, value, key, positive=False, minimum=None):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not finite(value):
            self.fail(key, "a finite number" + (f" (an integer of at most {MAX_INT_DIGITS} digits)"
                                                if isinstance(value, int) and not isinstance(value, bool) else ""),
                      value)
        if positive and not value > 0:
            self.fail(key, "a positive number", value)
        if minimum is not None and value < minimum:
            self.fail(key, f"a number >= {minimum:g}", value)
        return float(value)

    def string(self, value, key, choices=None, line=False):
        if not isinstance(value, str):
            self.fail(key, "a string", value)
        if choices and value not in choices:
            self.fail(key, f"one of {', '.join(choices)}", value)
        if line and (not value.isprintable() or len(value) > 200):
            self.fail(key, "a one-line string of at most 200 printable characters", value)
        return value

    def array(self, value, key, what="a list (an array of tables [[...]])"):
        if not isinstance(value, list):
            self.fail(key, what, value)
        return value

    def numbers(self, table, key) -> dict:
        return {k: self.number(v, join(key, k)) for k, v in self.table(table, key).items()}

    def signals(self, table, key) -> dict:
        return {k: self.string(v, join(key, k), line=True) for k, v in self.table(table, key).items()}

    def window(self, value, key, duration, dt):
        if not (isinstance(value, list) and len(value) == 2):
            self.fail(key, "[start, stop] in seconds", value)
        t0, t1 = (self.number(v, f"{key}[{i}]") for i, v in enumerate(value))
        if not 0 <= t0 < t1 <= duration:
            self.fail(key, f"a window inside the run [0, {duration:g}] s with start < stop", value)
        if math.ceil(t0 / dt - DIVIDES_RTOL) * dt >= t1:
            self.fail(key, f"a window holding at least one sample (dt = {dt:g} s)", value)
        return (t0, t1)

    def rows(self, value, key, columns, kinds=None):
        """A non-empty list of rows [start, stop, ...] with 0 <= start < stop; kinds[j] 'expr' is a formula."""
        kinds = kinds or {}
        if not isinstance(value, list) or not value:
            self.fail(key, f"a non-empty list of [{', '.join(columns)}] rows", value)
        if len(value) > MAX_ROWS:                # counted before any row is read
            self.fail(key, f"at most {MAX_ROWS} rows (each is a branch the loop's blocks compile and evaluate at "
                           f"every step), got {len(value)} rows")
        out = []
        for i, row in enumerate(value):
            if not (isinstance(row, list) and len(row) == len(columns)):
                self.fail(f"{key}[{i}]", f"a row of {len(columns)} values [{', '.join(columns)}]", row)
            cells = tuple(self.expression(c, f"{key}[{i}][{j}]") if kinds.get(name) == "expr"
                          else self.number(c, f"{key}[{i}][{j}]") for j, (c, name) in enumerate(zip(row, columns)))
            if not 0 <= cells[0] < cells[1]:
                self.fail(f"{key}[{i}]", "0 <= start < stop", row)
            out.append(cells)
        return tuple(out)

    def expression(self, value, key, derivatives=0):
        """A formula in t, parsed and, for a reference, differentiated as the runner will (the node
        budget of controllers/expressions.py checked here, before any work)."""
        if not isinstance(value, str):
            self.fail(key, "a formula in t (a string)", value)
        try:
            with_derivatives(value, derivatives)
        except ExpressionError as e:
            self.fail(key, f"a formula in t ({e})")
        return value
