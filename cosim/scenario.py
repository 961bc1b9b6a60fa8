"""Scenario files: one TOML file per paper experiment, checked before anything runs.

    title = "Fig. 7: square wave without stiffness change"
    duration = 400.0                  # s; dt must divide it
    dt = 0.05                         # s, the controller sample time = communication step
    seed = 1                          # the sensor-noise seed
    controllers = ["estimated_force", "tde", "pi"]   # registry names, or "path/to/file.py:Class"

    [plant]                           # optional
    fmu = "SoftRobot"                 # a catalog diagram, or a path to an .fmu
    parameters = { "flex.adc_bits" = 12 }

    [reference]                       # the desired position (controllers/references.py)
    kind = "square"                   # step: at, value, initial; square: segments [start, stop, level];
    segments = [[10, 80, 60], [80, 150, 30]]   # sine: segments [start, stop, offset, amplitude, Hz],
                                      # initial; expr: expr (a formula in t), start, initial

    [stiffness]                       # optional: "none", "open_loop" (pulses) or "closed_loop" (S_d)
    kind = "open_loop"
    pulses = [[100, 120, 1.2]]        # [start, stop, current A]; closed_loop: segments [start, stop, expr]

    [controller.tde]                  # parameter overrides, per controller (also stiffness, reader,
    B = 0.02                          # estimator: start values of the controller-side SMA-3 model)

    [[metrics]]                       # rms_error | max_min_error | settling_time | stiffness_error
    kind = "rms_error"
    window = [50, 320]
    paper = { estimated_force = 3.12, tde = 3.32, pi = 10.23 }   # printed beside ours

    [[fmus]]                          # optional further FMUs in the loop
    name = "filter"
    fmu = "FirstOrderLag"             # catalog diagram or .fmu path
    inputs = { u = "V_sensor" }       # FMU variable -> signal
    outputs = { y = "V_filtered" }
    [wiring]                          # optional: "block.port" -> signal
    "reader.V_sensor" = "V_filtered"

Rules (`load` checks the file alone, `cosim.runner.check` what needs the FMUs):

* The file is a regular UTF-8 TOML file of at most MAX_FILE_BYTES (1 MiB).
* dt divides duration: duration/dt is an integer within 1e-9 relative (DIVIDES_RTOL); the run
  has duration/dt steps and ends exactly at `duration`.
* Budget: a run records (duration/dt + 1) samples of every signal for every controller, kept
  in memory until written; samples x signals x controllers is at most MAX_VALUES (5e7 values,
  400 MB). `load` counts the signals every loop has (reference and reader); `check` counts
  the assembled loop's.
* Numbers are finite; a controller parameter lies within PARAMETER_SCALE (1e6) times its
  default's magnitude (at least 1): a value beyond that is a typing error, not an experiment.
* Reference formulas are evaluated on the whole time grid by `check`: a value that is not
  finite is an error naming the key and the time. The reference lies in the robot's working
  range, what the flex sensor reading (Eq 34) spans: [0, 70] mm with the sensor's constants.
* Plant and extra-FMU parameters lie in the ranges their FMU declares; stiffness pulses in
  the declared range of the current input.

Every error names the file, the key path and what was expected, in one line.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import re
import stat
import sys
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import numpy as np

from smarobot.controllers import REGISTRY, Controller, ControllerError, FlexSensorReader
from smarobot.controllers.expressions import MAX_NODES, ExpressionError, tree_size, with_derivatives
from smarobot.controllers.nodes import NODES
from smarobot.controllers.references import POSITION_OUTPUTS
from smarobot.cosim import loop
from smarobot.cosim.blocks import BlockError, with_params
from smarobot.cosim.spec import SECTIONS, LoopSpec, loop_spec
from smarobot.models.block import Block
from smarobot.models.catalog import DEFAULT
from smarobot.models.errors import MAX_INT_DIGITS, SmarobotError, finite

from .ablations import ABLATIONS
from .gains import SETS, GainsError, free_gains, gain_set

MAX_FILE_BYTES = 1 << 20
MAX_ROWS = 200                # rows of [reference] and [stiffness] together (segments, pulses)
MAX_ITEMS = {"controllers": 32, "metrics": 100, "fmus": 16, "record": 1000}   # each costs a run, a metric, an FMU
MAX_VALUES = 50_000_000
DIVIDES_RTOL = 1e-9
PARAMETER_SCALE = 1e6

# The keys each kind takes besides `kind` (the one list of the kinds), and the columns of its rows.
REFERENCE_KEYS = {"step": ("at", "value", "initial"), "square": ("segments",), "sine": ("segments", "initial"),
                  "expr": ("expr", "start", "initial")}
REFERENCE_ROWS = {"square": ("start", "stop", "level"), "sine": ("start", "stop", "offset", "amplitude", "frequency")}
STIFFNESS_KEYS = {"none": (), "open_loop": ("pulses",), "closed_loop": ("segments", "initial")}
STIFFNESS_ROWS = {"open_loop": ("start", "stop", "current"), "closed_loop": ("start", "stop", "expr")}
METRIC_KINDS = ("rms_error", "max_min_error", "settling_time", "stiffness_error")
REFERENCE_KINDS, STIFFNESS_KINDS = tuple(REFERENCE_KEYS), tuple(STIFFNESS_KEYS)
TOP_KEYS = ("title", "figure", "duration", "dt", "seed", "controllers", "plant", "reference", "stiffness",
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


@dataclass(frozen=True, kw_only=True)
class Scenario:
    path: Path
    title: str
    figure: str = ""
    duration: float
    dt: float
    seed: int = 1
    controllers: tuple
    plant: Plant = field(default_factory=Plant)
    reference: Reference
    stiffness: Stiffness = field(default_factory=Stiffness)
    controller_parameters: dict = field(default_factory=dict)   # section -> {parameter: value}
    metrics: tuple = ()
    fmus: tuple = ()
    wiring: dict = field(default_factory=dict)                  # block -> {port: signal}
    record: tuple = ()
    ablations: tuple = ()                                       # names in cosim.ablations.ABLATIONS
    sha256: str = ""                                            # of the file's bytes as loaded
    classes: dict = field(default_factory=dict, repr=False, compare=False)  # controller -> class, resolved once

    @property
    def name(self) -> str:
        return self.path.stem

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))

    def times(self):
        """The communication points the master visits: k dt, k = 0..steps."""
        return self.dt * np.arange(self.steps + 1)

    def key(self, key: str) -> str:
        """The prefix of an error message about `key`: the file and the key path."""
        return f"{_show(self.path)}: {key}"

    @functools.cached_property
    def loops(self) -> tuple:
        """The LoopSpec of each controller (cosim/spec.py), made from this scenario's fields (so a
        dataclasses.replace of any of them makes them again) and the classes resolved at load."""
        return _loops(self, {c: self._class(c) for c in self.controllers})

    def _class(self, controller: str) -> type:
        cls = self.classes.get(controller)
        if cls is None:                   # a controller the file does not list (export --controller)
            try:
                cls = loop.resolve(controller, self.path.parent)
            except loop.LoopError as e:
                raise ScenarioError(f"{self.key('controllers')}: {e}") from None
            self.classes[controller] = cls
        return cls

    def loop(self, controller: str) -> LoopSpec:
        """The loop of a controller, by the scenario's spelling of it or by its name."""
        for ls in self.loops:
            if controller in (ls.controller, ls.name):
                return ls
        raise KeyError(controller)

    def replace(self, **changes) -> "Scenario":
        """This scenario with some fields changed (its loops are made again from them); a new
        controller is resolved here, once, and its class kept with the others."""
        sc = dataclasses.replace(self, **changes)
        sc.loops                              # noqa: B018 - made now: a controller that cannot be found fails here
        return sc


def _show(path) -> str:
    text = str(path)
    return text if text.isprintable() else json.dumps(text)


def key_part(name) -> str:
    """A TOML key as it appears in a key path: bare when plain, quoted (escaped, one line) otherwise."""
    name = str(name)
    return name if re.fullmatch(r"[A-Za-z0-9_.\-]+", name) else json.dumps(name)


def join(key: str, part) -> str:
    return f"{key}.{key_part(part)}" if key else key_part(part)


def _repr(value, limit=60) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and not finite(value):
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."



class _Checker:
    def __init__(self, path: Path):
        self.path = path

    def fail(self, key: str, expected: str, got=None):
        got_text = "" if got is None else f", got {_repr(got)}"
        raise ScenarioError(f"{_show(self.path)}: {key}: expected {expected}{got_text}")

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


def read(path: Path) -> tuple:
    """(the TOML table, the SHA-256 of the bytes) of a scenario file; one-line errors for anything
    that is not a small UTF-8 TOML file."""
    where = _show(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        raise ScenarioError(f"{where}: no such scenario file") from None
    except OSError as e:
        raise ScenarioError(f"{where}: cannot read the scenario file ({e.strerror or e})") from None
    if stat.S_ISDIR(info.st_mode):
        raise ScenarioError(f"{where}: is a directory, expected a scenario file (TOML)")
    if not stat.S_ISREG(info.st_mode):
        raise ScenarioError(f"{where}: is not a regular file, expected a scenario file (TOML)")
    too_big = f"{where}: the file is larger than {MAX_FILE_BYTES // 1024} KiB, the limit for a scenario file"
    if info.st_size > MAX_FILE_BYTES:
        raise ScenarioError(too_big)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise ScenarioError(f"{where}: cannot read the scenario file ({e.strerror or e})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(too_big)
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ScenarioError(f"{where}: is UTF-16 text, not UTF-8 TOML (save it as UTF-8)")
    try:
        text = raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{where}: not UTF-8 TOML (byte 0x{raw[e.start]:02x} at offset {e.start} "
                            f"is not UTF-8; a binary file?)") from None
    try:
        return tomllib.loads(text), hashlib.sha256(raw).hexdigest()
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{where}: not valid TOML: {' '.join(str(e).split())}") from None
    except RecursionError:
        raise ScenarioError(f"{where}: not valid TOML: arrays or tables nested too deeply") from None
    except ValueError as e:             # an integer beyond Python's int-from-text limit (4300 digits)
        raise ScenarioError(f"{where}: not valid TOML here: {' '.join(str(e).split())[:120]} (numbers in a "
                            f"scenario are finite: integers of at most {MAX_INT_DIGITS} digits)") from None


def load(path: str | Path) -> Scenario:
    """The scenario of a file, every value checked that needs no FMU (see the module docstring)."""
    path = Path(path)
    data, digest = read(path)
    return from_data(data, path, digest)


def from_data(data: dict, path: str | Path, sha256: str = "") -> Scenario:
    """The Scenario of parsed TOML data (a variant built in memory, e.g. by a sweep); errors name
    `path`; `sha256` is the digest of the file's bytes when the data came from one."""
    path = Path(path)
    ck = _Checker(path)
    ck.table(data, "", TOP_KEYS, required=("duration", "dt", "controllers", "reference"))
    for key, limit in MAX_ITEMS.items():          # counted before any item is read (a controller file runs)
        if isinstance(data.get(key), list) and len(data[key]) > limit:
            ck.fail(key, f"at most {limit} entries, got {len(data[key])}")
    duration, dt = _timing(ck, data["duration"], data["dt"])
    controllers, classes = _controllers(ck, data["controllers"])
    record = _record(ck, data.get("record", []))
    # the budget at its lowest: every loop records the reference and the reader's outputs
    _budget(ck, duration, dt, len(controllers), len(POSITION_OUTPUTS) + len(FlexSensorReader.outputs)
            + len(record))
    stiffness = _stiffness(ck, data.get("stiffness", {"kind": "none"}))
    reference = _reference(ck, data["reference"], duration, dt)
    rows = len(reference.segments) + len(stiffness.pulses) + len(stiffness.segments)
    if rows > MAX_ROWS:
        part = "stiffness.pulses" if stiffness.pulses else "stiffness.segments"
        ck.fail(part, f"at most {MAX_ROWS} rows in [reference] and [stiffness] together, got "
                      f"{len(reference.segments)} + {rows - len(reference.segments)} = {rows}")
    sc = Scenario(
        path=path, title=ck.string(data.get("title", path.stem), "title", line=True),
        figure=ck.string(data.get("figure", ""), "figure", line=True), duration=duration, dt=dt,
        seed=_seed(ck, data.get("seed", 1)), controllers=controllers, plant=_plant(ck, data.get("plant", {})),
        reference=reference, stiffness=stiffness,
        controller_parameters=_controller_parameters(ck, data.get("controller", {}), classes, dt),
        metrics=_metrics(ck, data.get("metrics", []), duration, dt, stiffness, tuple(classes)),   # the run's own
        fmus=_fmus(ck, data.get("fmus", [])), wiring=_wiring(ck, data.get("wiring", {})), record=record,
        ablations=_ablations(ck, data.get("ablations", [])), sha256=sha256)
    sc.classes.update({c: classes[loop.name_of(c)] for c in controllers})
    sc.loops                                  # noqa: B018 - made now: a reference the blocks refuse fails at load
    return sc


def _loops(sc: Scenario, classes: dict) -> tuple:
    """The LoopSpec of each controller (its class resolved once, by the loader)."""
    try:
        return tuple(loop_spec(c, classes[c], sc.reference.parameters(), sc.stiffness, sc.wiring,
                               sc.controller_parameters) for c in sc.controllers)
    except SmarobotError as e:             # a reference or schedule the blocks refuse
        key = "stiffness" if "stiffness" in str(e).lower() else "reference"
        raise ScenarioError(f"{sc.key(key)}: {e}") from None


def _timing(ck, duration, dt) -> tuple:
    duration = ck.number(duration, "duration", positive=True)
    dt = ck.number(dt, "dt", positive=True)
    if dt > duration:
        ck.fail("dt", f"a step not longer than the duration {duration:g} s", dt)
    steps = duration / dt
    if not math.isfinite(steps) or steps > MAX_VALUES:
        ck.fail("duration", f"at most {MAX_VALUES:.0e} steps of dt (the budget of recorded values), "
                            f"got duration/dt = {steps:.3g}")
    if abs(steps - round(steps)) > DIVIDES_RTOL * steps:
        ck.fail("dt", f"a step that divides the duration {duration:g} s (duration/dt = {steps:.6g} is not an "
                      f"integer; the run would not end at {duration:g} s)", dt)
    return duration, dt


def _budget(ck, duration, dt, controllers, signals):
    values = (round(duration / dt) + 1) * signals * controllers
    if values > MAX_VALUES:
        ck.fail("duration", f"samples x signals x controllers = {round(duration / dt) + 1} x {signals} x "
                            f"{controllers} = {values:.3g} recorded values at most {MAX_VALUES:.0e} "
                            f"(shorten the run or lengthen dt)")


def _seed(ck, seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 53:
        ck.fail("seed", "a non-negative integer below 2^53 (a double holds it exactly)", seed)
    return seed


def _controllers(ck, controllers) -> tuple:
    """The controllers (registry names or 'path/to/file.py:Class', cosim/loop.py) and {name: class}."""
    if not isinstance(controllers, list) or not controllers:
        ck.fail("controllers", f"a non-empty list of {', '.join(REGISTRY)} or 'path/to/file.py:Class'", controllers)
    classes = {}
    for i, c in enumerate(controllers):
        ck.string(c, f"controllers[{i}]", line=True)
        try:
            cls = loop.resolve(c, ck.path.parent)
        except loop.LoopError as e:
            raise ScenarioError(f"{_show(ck.path)}: controllers[{i}]: {e}") from None
        name = loop.name_of(c)
        if name in classes or name in SECTIONS:
            ck.fail(f"controllers[{i}]", "each controller once, by a name no other controller or [controller] "
                                         "section has (its results would overwrite each other)", c)
        classes[name] = cls
    return tuple(controllers), classes


def _plant(ck, plant) -> Plant:
    ck.table(plant, "plant", ("fmu", "parameters"))
    return Plant(ck.string(plant.get("fmu", DEFAULT), "plant.fmu", line=True),
                 ck.numbers(plant.get("parameters", {}), "plant.parameters"))


def _reference(ck, ref, duration, dt) -> Reference:
    ck.table(ref, "reference", required=("kind",))
    kind = ck.string(ref["kind"], "reference.kind", REFERENCE_KINDS)
    ck.table(ref, "reference", ("kind",) + REFERENCE_KEYS[kind])
    values = {k: ck.number(ref[k], f"reference.{k}") for k in ("at", "value", "initial", "start") if k in ref}
    for k in ("at", "start"):
        if k in values and not 0 <= values[k] <= duration:
            ck.fail(f"reference.{k}", f"a time inside the run [0, {duration:g}] s", ref[k])
    segments = ()
    if kind in REFERENCE_ROWS:
        segments = ck.rows(ref.get("segments"), "reference.segments", REFERENCE_ROWS[kind])
    if kind == "sine":
        for i, row in enumerate(segments):
            if not 0 <= row[4] <= 0.5 / dt:
                ck.fail(f"reference.segments[{i}][4]", f"a frequency in [0, {0.5 / dt:g}] Hz (the Nyquist "
                                                       f"frequency of dt = {dt:g} s)", row[4])
    expr = ck.expression(ref.get("expr"), "reference.expr", derivatives=2) if kind == "expr" else None
    return Reference(kind=kind, segments=segments, expr=expr, **values)


def _stiffness(ck, st) -> Stiffness:
    ck.table(st, "stiffness", required=("kind",))
    kind = ck.string(st["kind"], "stiffness.kind", STIFFNESS_KINDS)
    ck.table(st, "stiffness", ("kind",) + STIFFNESS_KEYS[kind])
    rows = ()
    if kind in STIFFNESS_ROWS:
        part = STIFFNESS_KEYS[kind][0]
        rows = ck.rows(st.get(part), f"stiffness.{part}", STIFFNESS_ROWS[kind], {"expr": "expr"})
    if kind == "closed_loop":                 # the S_d formulas compile into one block: their nodes together
        nodes = sum(tree_size(with_derivatives(row[2])[0]) for row in rows)
        if nodes > MAX_NODES:
            ck.fail("stiffness.segments", f"formulas of at most {MAX_NODES} nodes together (they compile into one "
                                          f"block), got {nodes}")
    initial = ck.number(st["initial"], "stiffness.initial", positive=True) if "initial" in st else None
    return Stiffness(kind, pulses=rows if kind == "open_loop" else (),
                     segments=rows if kind == "closed_loop" else (), initial=initial)


def _gain_set(ck, key, cls, values: dict, dt: float) -> dict:
    """A [controller.NAME] table with its `gains` key (a gain set, cosim/gains.py) replaced by the
    set's values at dt; the table's own parameters win over the set."""
    which = values["gains"]
    where = join(key, "gains")
    if not (isinstance(cls, type) and issubclass(cls, Block) and free_gains(cls)):
        ck.fail(where, "no gains key here: only a position controller that declares free gains has gain sets")
    if not isinstance(which, str) or not (which in SETS or which.endswith(".toml")):
        ck.fail(where, f"one of {', '.join(map(json.dumps, SETS))} or a gains file \"path/to/file.toml\"", which)
    try:
        chosen = gain_set(cls, which, dt, ck.path.parent)
    except GainsError as e:
        raise ScenarioError(f"{_show(ck.path)}: {where}: {e}") from None
    return {**chosen, **{k: v for k, v in values.items() if k != "gains"}}


def _controller_parameters(ck, sections, classes: dict, dt: float) -> dict:
    known = {**classes, **SECTIONS}
    ck.table(sections, "controller", tuple(known))
    out = {}
    for name, values in sections.items():
        key = f"controller.{name}"
        cls = known[name]
        ck.table(values, key)
        if "gains" in values:
            values = _gain_set(ck, key, cls, values, dt)
        if cls is None:                          # FMU start values, checked against the FMU by check()
            out[name] = ck.numbers(values, key)
            continue
        if isinstance(cls, type) and issubclass(cls, Block):
            for p, v in values.items():
                if p == "dt":
                    ck.fail(join(key, p), "no dt in a controller section (the sample time is the scenario's dt)")
                defaults = [d.value for n, d in cls.params.items() if n == p or (
                    n.rpartition("_")[0] == p and n.rpartition("_")[2].isdigit())]
                if defaults:
                    _parameter_scale(ck, join(key, p), v, tuple(defaults) if len(defaults) > 1 else defaults[0])
            try:
                with_params(cls, values)
            except BlockError as e:
                raise ScenarioError(f"{_show(ck.path)}: {key}: {e}") from None
        elif issubclass(cls, Controller):        # a plain-Python controller with checked parameters
            default = cls()
            for p, v in values.items():
                if p == "dt":
                    ck.fail(join(key, p), "no dt in a controller section (the sample time is the scenario's dt)")
                if p in cls.parameter_names():
                    _parameter_scale(ck, join(key, p), v, getattr(default, p))
            try:
                default.with_params(**values)
            except ControllerError as e:
                raise ScenarioError(f"{_show(ck.path)}: {key}: {e}") from None
        out[name] = dict(values)                 # any other class: checked when it is made (cosim/loop.py)
    return out


def _flat(value):
    if isinstance(value, (list, tuple)):
        for v in value:
            yield from _flat(v)
    else:
        yield value


def _parameter_scale(ck, key, value, default):
    """A numeric override within PARAMETER_SCALE times the default's magnitude (at least 1)."""
    if isinstance(default, bool) or not isinstance(default, (int, float, tuple)):
        return
    defaults = [d for d in _flat(default) if isinstance(d, (int, float)) and not isinstance(d, bool)]
    if not defaults or any(not finite(d) for d in defaults):
        return                                   # an unbounded default (a limit of inf): any number
    bound = PARAMETER_SCALE * max(1.0, *(abs(d) for d in defaults))
    for v in _flat(value):
        if isinstance(v, (int, float)) and not isinstance(v, bool) and not (finite(v) and abs(v) <= bound):
            ck.fail(key, f"a finite number with magnitude at most {bound:g} ({PARAMETER_SCALE:g} times the "
                         f"default {_repr(default, 30)})", v)


def _metrics(ck, metrics, duration, dt, stiffness, controllers) -> tuple:
    out, names = [], {}
    for i, m in enumerate(ck.array(metrics, "metrics")):
        key = f"metrics[{i}]"
        ck.table(m, key, ("kind", "window", "name", "paper", "tolerance"), required=("kind", "window"))
        kind = ck.string(m["kind"], f"{key}.kind", METRIC_KINDS)
        if kind == "stiffness_error" and stiffness.kind != "closed_loop":
            ck.fail(f"{key}.kind", "stiffness_error only with stiffness.kind = \"closed_loop\" (it compares "
                                   "S_b with S_d)", kind)
        window = ck.window(m["window"], f"{key}.window", duration, dt)
        paper = ck.table(m.get("paper", {}), f"{key}.paper", controllers)
        for c, v in paper.items():
            if kind == "max_min_error":
                if not (isinstance(v, list) and len(v) == 2):
                    ck.fail(f"{key}.paper.{c}", "[max, min] in mm", v)
                paper[c] = [ck.number(x, f"{key}.paper.{c}[{j}]") for j, x in enumerate(v)]
            else:
                paper[c] = ck.number(v, f"{key}.paper.{c}")
        name = ck.string(m.get("name") or f"{kind} {window[0]:g}-{window[1]:g} s", f"{key}.name", line=True)
        if name in names:
            ck.fail(f"{key}.name", f"a name no other metric has (metrics[{names[name]}] has it)", name)
        names[name] = i
        tolerance = ck.number(m.get("tolerance", 1.0), f"{key}.tolerance", positive=True)
        out.append(Metric(kind, window, name, dict(paper), tolerance))
    return tuple(out)


def _fmus(ck, fmus) -> tuple:
    out = []
    for i, f in enumerate(ck.array(fmus, "fmus")):
        key = f"fmus[{i}]"
        ck.table(f, key, ("name", "fmu", "inputs", "outputs", "parameters"), required=("name", "fmu"))
        name = ck.string(f["name"], f"{key}.name", line=True)
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name) or name in ("plant", "estimator"):
            ck.fail(f"{key}.name", "an identifier other than plant and estimator", name)
        if name in [x.name for x in out]:
            ck.fail(f"{key}.name", "a name no other FMU of the loop has", name)
        out.append(ExtraFmu(name, ck.string(f["fmu"], f"{key}.fmu", line=True),
                            ck.signals(f.get("inputs", {}), f"{key}.inputs"),
                            ck.signals(f.get("outputs", {}), f"{key}.outputs"),
                            ck.numbers(f.get("parameters", {}), f"{key}.parameters")))
    return tuple(out)


def _wiring(ck, wiring) -> dict:
    out = {}
    for k, sig in ck.table(wiring, "wiring").items():
        block, _, port = k.partition(".")
        if block not in NODES or not port:
            ck.fail(join("wiring", k), f"a key 'block.port' with block one of {', '.join(NODES)}")
        out.setdefault(block, {})[port] = ck.string(sig, join("wiring", k), line=True)
    return out


def _ablations(ck, names) -> tuple:

    for i, a in enumerate(ck.array(names, "ablations", f"a list of ablation names ({', '.join(ABLATIONS)})")):
        ck.string(a, f"ablations[{i}]", tuple(ABLATIONS))
        if a in names[:i]:
            ck.fail(f"ablations[{i}]", "each ablation once", a)
    return tuple(names)


def _record(ck, record) -> tuple:
    for i, r in enumerate(ck.array(record, "record", "a list of plant variable names")):
        ck.string(r, f"record[{i}]", line=True)
        if r in record[:i]:
            ck.fail(f"record[{i}]", "each variable once", r)
    return tuple(record)
