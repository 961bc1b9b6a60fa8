"""Scenario files: one TOML file per paper experiment, checked before anything runs.

    title = "Fig. 7: square wave without stiffness change"
    duration = 400.0                  # s
    dt = 0.05                         # s, the controller sample time = communication step
    seed = 1                          # the sensor-noise seed
    controllers = ["estimated_force", "tde", "pi"]   # registry names, or "path/to/file.py:Class"

    [plant]                           # optional
    fmu = "SoftRobot"                 # a catalog diagram, or a path to an .fmu
    parameters = { "flex.adc_bits" = 12 }

    [reference]                       # the desired position (controllers/references.py)
    kind = "square"
    segments = [[10, 80, 60], [80, 150, 30]]

    [stiffness]                       # optional: "none", "open_loop" (pulses) or "closed_loop" (S_d)
    kind = "open_loop"
    pulses = [[100, 120, 1.2]]

    [controller.tde]                  # parameter overrides, per controller
    B = 0.02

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

Every error names the file, the key path and what was expected, in one line.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from smarobot.controllers import REGISTRY
from smarobot.controllers.expressions import ExpressionError, parse
from smarobot.controllers.references import REFERENCE_KINDS
from smarobot.cosim import loop
from smarobot.models.errors import SmarobotError

STIFFNESS_KINDS = ("none", "open_loop", "closed_loop")
METRIC_KINDS = ("rms_error", "max_min_error", "settling_time", "stiffness_error")
BLOCKS = ("reference", "reader", "estimator", "controller", "schedule", "stiffness_reference",
          "self_sensing", "stiffness_controller")


class ScenarioError(SmarobotError, ValueError):
    """A scenario file that cannot run; the message is one line naming the file and the key."""


@dataclass
class Metric:
    kind: str
    window: tuple
    name: str
    paper: dict = field(default_factory=dict)
    tolerance: float = 1.0          # settling band [mm]


@dataclass
class ExtraFmu:
    name: str
    fmu: str
    inputs: dict
    outputs: dict
    parameters: dict


@dataclass
class Scenario:
    path: Path
    title: str
    duration: float
    dt: float
    seed: int
    controllers: list
    plant_fmu: str
    plant_parameters: dict
    reference: dict
    stiffness: dict
    controller_parameters: dict
    metrics: list
    fmus: list
    wiring: dict
    record: list
    figure: str = ""

    @property
    def name(self) -> str:
        return self.path.stem


class _Checker:
    def __init__(self, path: Path):
        self.path = path

    def fail(self, key: str, expected: str, got=None):
        got_text = "" if got is None else f", got {got!r}"
        raise ScenarioError(f"{self.path}: {key}: expected {expected}{got_text}")

    def table(self, data, key, allowed: dict, required=()):
        if not isinstance(data, dict):
            self.fail(key, "a table", data)
        for k in data:
            if k not in allowed:
                self.fail(f"{key}.{k}" if key else k, f"one of the keys {', '.join(allowed)} (unknown key)")
        for k in required:
            if k not in data:
                self.fail(f"{key}.{k}" if key else k, "a value (missing key)")
        return data

    def number(self, value, key, positive=False, minimum=None):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(key, "a finite number", value)
        if positive and not value > 0:
            self.fail(key, "a positive number", value)
        if minimum is not None and value < minimum:
            self.fail(key, f"a number >= {minimum}", value)
        return float(value)

    def string(self, value, key, choices=None):
        if not isinstance(value, str):
            self.fail(key, "a string", value)
        if choices and value not in choices:
            self.fail(key, f"one of {', '.join(choices)}", value)
        return value

    def window(self, value, key, duration):
        if not (isinstance(value, list) and len(value) == 2):
            self.fail(key, "[start, stop] in seconds", value)
        t0, t1 = (self.number(v, f"{key}[{i}]") for i, v in enumerate(value))
        if not 0 <= t0 < t1 <= duration:
            self.fail(key, f"a window inside the run [0, {duration:g}] s with start < stop", value)
        return (t0, t1)

    def rows(self, value, key, width, kinds):
        """A list of rows [number, number, ...] (kinds: 'n' number, 's' expression string)."""
        if not isinstance(value, list) or not value:
            self.fail(key, f"a non-empty list of [{', '.join(kinds)}] rows", value)
        out = []
        for i, row in enumerate(value):
            if not (isinstance(row, list) and len(row) == width):
                self.fail(f"{key}[{i}]", f"a row of {width} values [{', '.join(kinds)}]", row)
            cells = []
            for j, (cell, kind) in enumerate(zip(row, kinds)):
                if kind == "expr":
                    cells.append(self.expression(cell, f"{key}[{i}][{j}]"))
                else:
                    cells.append(self.number(cell, f"{key}[{i}][{j}]"))
            out.append(cells)
        return out

    def expression(self, value, key):
        if not isinstance(value, str):
            self.fail(key, "a formula in t (a string)", value)
        try:
            parse(value)
        except ExpressionError as e:
            self.fail(key, f"a formula in t ({e})")
        return value


def load(path: str | Path) -> Scenario:
    path = Path(path)
    ck = _Checker(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None
    ck.table(data, "", {"title": 0, "figure": 0, "duration": 0, "dt": 0, "seed": 0, "controllers": 0, "plant": 0,
                        "reference": 0, "stiffness": 0, "controller": 0, "metrics": 0, "fmus": 0, "wiring": 0,
                        "record": 0}, required=("duration", "dt", "controllers", "reference"))
    duration = ck.number(data["duration"], "duration", positive=True)
    dt = ck.number(data["dt"], "dt", positive=True)
    if dt > duration:
        ck.fail("dt", f"a step not longer than the duration {duration:g} s", dt)
    seed = data.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        ck.fail("seed", "a non-negative integer", seed)
    controllers = data["controllers"]
    if not isinstance(controllers, list) or not controllers:
        ck.fail("controllers", f"a non-empty list of {', '.join(REGISTRY)} or 'path/to/file.py:Class'", controllers)
    for i, c in enumerate(controllers):           # registry names or user files (cosim/loop.py)
        try:
            loop.resolve(ck.string(c, f"controllers[{i}]"), path.parent)
        except loop.LoopError as e:
            raise ScenarioError(f"{path}: controllers[{i}]: {e}") from None
    names = [loop.name_of(c) for c in controllers]
    if len(set(names)) < len(names):
        ck.fail("controllers", "controllers with different names (registry names or class names)", controllers)

    plant = ck.table(data.get("plant", {}), "plant", {"fmu": 0, "parameters": 0})
    plant_fmu = ck.string(plant.get("fmu", "SoftRobot"), "plant.fmu")
    plant_parameters = _numbers(ck, plant.get("parameters", {}), "plant.parameters")

    ref = ck.table(data["reference"], "reference", {"kind": 0, "at": 0, "value": 0, "initial": 0, "start": 0,
                                                    "segments": 0, "expr": 0}, required=("kind",))
    kind = ck.string(ref["kind"], "reference.kind", REFERENCE_KINDS)
    reference = {"kind": kind}
    for k in ("at", "value", "initial", "start"):
        if k in ref:
            reference[k] = ck.number(ref[k], f"reference.{k}")
    if kind == "square":
        reference["segments"] = ck.rows(ref.get("segments"), "reference.segments", 3, ("start", "stop", "level"))
    elif kind == "sine":
        reference["segments"] = ck.rows(ref.get("segments"), "reference.segments", 5,
                                        ("start", "stop", "offset", "amplitude", "frequency"))
    elif kind == "expr":
        reference["expr"] = ck.expression(ref.get("expr"), "reference.expr")
    elif "segments" in ref or "expr" in ref:
        ck.fail("reference", "only at, value and initial for a step")

    st = ck.table(data.get("stiffness", {"kind": "none"}), "stiffness",
                  {"kind": 0, "pulses": 0, "segments": 0, "initial": 0}, required=("kind",))
    skind = ck.string(st["kind"], "stiffness.kind", STIFFNESS_KINDS)
    stiffness = {"kind": skind}
    if skind == "open_loop":
        stiffness["pulses"] = ck.rows(st.get("pulses"), "stiffness.pulses", 3, ("start", "stop", "current"))
    elif skind == "closed_loop":
        stiffness["segments"] = ck.rows(st.get("segments"), "stiffness.segments", 3, ("start", "stop", "expr"))
        if "initial" in st:
            stiffness["initial"] = ck.number(st["initial"], "stiffness.initial")

    cparams = ck.table(data.get("controller", {}), "controller",
                       {**{c: 0 for c in REGISTRY}, **{c: 0 for c in names}, "stiffness": 0, "estimator": 0,
                        "reader": 0, "self_sensing": 0})
    controller_parameters = {}
    for cname, values in cparams.items():
        ck.table(values, f"controller.{cname}", {k: 0 for k in values})
        controller_parameters[cname] = dict(values)

    metrics = []
    for i, m in enumerate(_list(ck, data.get("metrics", []), "metrics")):
        key = f"metrics[{i}]"
        ck.table(m, key, {"kind": 0, "window": 0, "name": 0, "paper": 0, "tolerance": 0}, required=("kind", "window"))
        mkind = ck.string(m["kind"], f"{key}.kind", METRIC_KINDS)
        window = ck.window(m["window"], f"{key}.window", duration)
        paper = ck.table(m.get("paper", {}), f"{key}.paper", {**{c: 0 for c in REGISTRY}, **{c: 0 for c in names}})
        for c, v in paper.items():
            if mkind == "max_min_error":
                if not (isinstance(v, list) and len(v) == 2):
                    ck.fail(f"{key}.paper.{c}", "[max, min] in mm", v)
                [ck.number(x, f"{key}.paper.{c}") for x in v]
            else:
                ck.number(v, f"{key}.paper.{c}")
        name = m.get("name") or f"{mkind} {window[0]:g}-{window[1]:g} s"
        tol = ck.number(m.get("tolerance", 1.0), f"{key}.tolerance", positive=True)
        metrics.append(Metric(mkind, window, ck.string(name, f"{key}.name"), paper, tol))

    fmus = []
    for i, f in enumerate(_list(ck, data.get("fmus", []), "fmus")):
        key = f"fmus[{i}]"
        ck.table(f, key, {"name": 0, "fmu": 0, "inputs": 0, "outputs": 0, "parameters": 0}, required=("name", "fmu"))
        maps = []
        for part in ("inputs", "outputs"):
            table = ck.table(f.get(part, {}), f"{key}.{part}", {k: 0 for k in f.get(part, {})})
            for var, sig in table.items():
                ck.string(sig, f"{key}.{part}.{var}")
            maps.append(dict(table))
        fmus.append(ExtraFmu(ck.string(f["name"], f"{key}.name"), ck.string(f["fmu"], f"{key}.fmu"), maps[0],
                             maps[1], _numbers(ck, f.get("parameters", {}), f"{key}.parameters")))

    wiring = {}
    for k, sig in ck.table(data.get("wiring", {}), "wiring", {k: 0 for k in data.get("wiring", {})}).items():
        block, _, port = k.partition(".")
        if block not in BLOCKS or not port:
            ck.fail(f"wiring.{k}", f"a key 'block.port' with block one of {', '.join(BLOCKS)}")
        wiring.setdefault(block, {})[port] = ck.string(sig, f"wiring.{k}")
    record = _list(ck, data.get("record", []), "record")
    for i, r in enumerate(record):
        ck.string(r, f"record[{i}]")
    return Scenario(path, ck.string(data.get("title", path.stem), "title"), duration, dt, seed, list(controllers),
                    plant_fmu, plant_parameters, reference, stiffness, controller_parameters, metrics, fmus, wiring,
                    list(record), ck.string(data.get("figure", ""), "figure"))


def _numbers(ck, table, key) -> dict:
    table = ck.table(table, key, {k: 0 for k in (table if isinstance(table, dict) else {})})
    return {k: ck.number(v, f"{key}.{k}") for k, v in table.items()}


def _list(ck, value, key):
    if not isinstance(value, list):
        ck.fail(key, "a list (an array of tables [[...]])", value)
    return value
