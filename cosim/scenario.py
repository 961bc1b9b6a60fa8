"""Scenario files: one TOML file per paper experiment, checked before anything runs.

    title = "Fig. 7: square wave without stiffness change"
    duration = 400.0                  # s; dt must divide it
    dt = 0.05                         # s, the controller sample time = communication step
    delay = 0.002                     # s, optional: sample at t_k -> command at the plant at t_k + delay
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

    [controller.tde]                  # parameter overrides, per controller (also stiffness_controller, reader,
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
* 0 <= delay <= dt (default DELAY, 2 ms): the time from the sample at t_k to the command
  reaching the plant, the loop's timing (docs/fmu.md).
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
import stat
import sys
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import numpy as np

from smarobot.controllers import FlexSensorReader
from smarobot.controllers.references import POSITION_OUTPUTS
from smarobot.cosim import loop
from smarobot.cosim.spec import LoopSpec, loop_spec
from smarobot.models.errors import MAX_INT_DIGITS, SmarobotError

# re-exported: the scenario's vocabulary is imported from here (cosim/checker.py holds it)
from .checker import (DELAY, MAX_FILE_BYTES, MAX_ITEMS, MAX_ROWS, MAX_VALUES, METRIC_KINDS, REFERENCE_KEYS,  # noqa: F401
                      REFERENCE_KINDS, STIFFNESS_KEYS, STIFFNESS_KINDS, TOP_KEYS, Checker, ExtraFmu, Metric, Plant,
                      Reference, ScenarioError, Stiffness, join, key_part, show)
from .sections import (check_budget, parse_ablations, parse_controller_parameters, parse_controllers, parse_delay,
                       parse_fmus, parse_metrics, parse_plant, parse_record, parse_reference, parse_seed,
                       parse_stiffness, parse_timing, parse_wiring)


@dataclass(frozen=True, kw_only=True)
class Scenario:
    path: Path
    title: str
    figure: str = ""
    duration: float
    dt: float
    delay: float = DELAY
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
        return f"{show(self.path)}: {key}"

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


def read(path: Path) -> tuple:
    """(the TOML table, the SHA-256 of the bytes) of a scenario file; one-line errors for anything
    that is not a small UTF-8 TOML file."""
    where = show(path)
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
    ck = Checker(path)
    ck.table(data, "", TOP_KEYS, required=("duration", "dt", "controllers", "reference"))
    for key, limit in MAX_ITEMS.items():          # counted before any item is read (a controller file runs)
        if isinstance(data.get(key), list) and len(data[key]) > limit:
            ck.fail(key, f"at most {limit} entries, got {len(data[key])}")
    duration, dt = parse_timing(ck, data["duration"], data["dt"])
    controllers, classes = parse_controllers(ck, data["controllers"])
    record = parse_record(ck, data.get("record", []))
    # the budget at its lowest: every loop records the reference and the reader's outputs
    check_budget(ck, duration, dt, len(controllers), len(POSITION_OUTPUTS) + len(FlexSensorReader.outputs)
            + len(record))
    stiffness = parse_stiffness(ck, data.get("stiffness", {"kind": "none"}))
    reference = parse_reference(ck, data["reference"], duration, dt)
    rows = len(reference.segments) + len(stiffness.pulses) + len(stiffness.segments)
    if rows > MAX_ROWS:
        part = "stiffness.pulses" if stiffness.pulses else "stiffness.segments"
        ck.fail(part, f"at most {MAX_ROWS} rows in [reference] and [stiffness] together, got "
                      f"{len(reference.segments)} + {rows - len(reference.segments)} = {rows}")
    sc = Scenario(
        path=path, title=ck.string(data.get("title", path.stem), "title", line=True),
        figure=ck.string(data.get("figure", ""), "figure", line=True), duration=duration, dt=dt,
        delay=parse_delay(ck, data.get("delay", DELAY), dt),
        seed=parse_seed(ck, data.get("seed", 1)), controllers=controllers, plant=parse_plant(ck, data.get("plant", {})),
        reference=reference, stiffness=stiffness,
        controller_parameters=parse_controller_parameters(ck, data.get("controller", {}), classes, dt),
        metrics=parse_metrics(ck, data.get("metrics", []), duration, dt, stiffness, tuple(classes)),   # the run's own
        fmus=parse_fmus(ck, data.get("fmus", [])), wiring=parse_wiring(ck, data.get("wiring", {})), record=record,
        ablations=parse_ablations(ck, data.get("ablations", [])), sha256=sha256)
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


