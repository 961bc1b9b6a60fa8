"""Simulate any FMI 2.0 FMU with fmpy (`smarobot simulate`); cosim.results writes what it returns.

As `fmpy simulate` does: inputs from a CSV file in fmpy's format (`read_inputs`), a choice of
recorded variables (`output_names`), start values; the settings actually used (stop time, step,
rtol, start values, the inputs file) come back in `Simulation` for the JSON beside the results.
"""

from __future__ import annotations

import csv
import hashlib
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

from smarobot.models.errors import SmarobotError

from .plant import FmuError, model_description, one_line, remove_stale_folders, unpack

MAX_POINTS = 10_000_000     # output points (stop time / step): the result is held in memory
MAX_INPUT_ROWS = 10_000_000


class SimulationFailed(SmarobotError, RuntimeError):
    """fmpy could not simulate the FMU, or its settings are wrong; the message names what and why."""


@dataclass
class Simulation:
    """A simulation's result (fmpy's structured array: time, then the outputs) and its settings."""
    result: np.ndarray
    md: object                      # fmpy's model description
    interface: str                  # "cs" or "me"
    stop_time: float
    step: float
    rtol: float | None              # as fmpy used it: --rtol, else the FMU's DefaultExperiment, else the solver's
    start_values: dict = field(default_factory=dict)
    inputs_file: dict | None = None     # {"path", "sha256", "columns", "rows"}


def units_of(md) -> dict:
    """Each variable's unit (its own or its declared type's; "" when it has none); time in s."""
    units = {v.name: v.unit or (v.declaredType.unit if v.declaredType else "") or "" for v in md.modelVariables}
    return units | {"time": "s"}


def read_inputs(path: str | Path, md) -> np.ndarray:
    """An input file in fmpy's format: a header `time,<input>,...` (quoted or not), then one row of
    numbers per time; the time must not decrease (a time given twice is a step: the second row
    holds from then on). Every other column must be an input of the FMU. Returns fmpy's structured
    array; a bad file is one SimulationFailed naming the file, the row or column, and what was expected."""
    path = Path(path)
    where = f"--input-file {path}"
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:     # a spreadsheet's BOM too
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise SimulationFailed(f"{where}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SimulationFailed(f"{where}: cannot be read ({getattr(e, 'strerror', None) or one_line(e)})") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]          # blank lines carry nothing
    if not rows:
        raise SimulationFailed(f"{where}: empty; expected a header 'time,<input>,...' and rows of numbers")
    header = [c.strip() for c in rows[0]]
    if header[0] != "time":
        raise SimulationFailed(f"{where}: column 1 is {header[0]!r}; expected 'time' first (fmpy's format)")
    variables = {v.name: v for v in md.modelVariables}
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    seen = set()
    for j, name in enumerate(header[1:], start=2):
        if name in seen:
            raise SimulationFailed(f"{where}: column {j} {name!r} is given twice")
        seen.add(name)
        if name not in variables or variables[name].causality != "input":
            what = "no variable of the FMU" if name not in variables else \
                f"the FMU's {variables[name].causality} variable"
            raise SimulationFailed(f"{where}: column {j} {name!r} is {what}; expected one of its inputs "
                                   f"({', '.join(inputs) or 'it has none'})")
    if len(header) < 2:
        raise SimulationFailed(f"{where}: only a time column; expected a column per input to set "
                               f"({', '.join(inputs) or 'it has none'})")
    body = rows[1:]
    if not body:
        raise SimulationFailed(f"{where}: a header but no rows; expected at least one row of numbers")
    if len(body) > MAX_INPUT_ROWS:
        raise SimulationFailed(f"{where}: {len(body)} rows, at most {MAX_INPUT_ROWS:.0e}")
    data = np.empty((len(body), len(header)))
    for i, row in enumerate(body, start=2):                              # row 1 is the header
        if len(row) != len(header):
            raise SimulationFailed(f"{where}: row {i} has {len(row)} values; expected {len(header)} "
                                   f"(one per column of the header)")
        for j, text in enumerate(row):
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise SimulationFailed(f"{where}: row {i}, column {header[j]!r}: {text.strip()!r}; "
                                       f"expected a finite number")
            data[i - 2, j] = value
    t = data[:, 0]
    for k in range(1, len(t)):
        if t[k] < t[k - 1] or (k > 1 and t[k] == t[k - 1] == t[k - 2]):
            raise SimulationFailed(f"{where}: row {k + 2}, time {t[k]:g} after {t[k - 1]:g}; expected the time to "
                                   f"increase (a time given twice makes a step, three times is ambiguous)")
    dtype = [("time", np.float64)]
    for j, name in enumerate(header[1:], start=1):
        kind = variables[name].type
        if kind in ("Integer", "Enumeration", "Boolean"):
            bad = np.flatnonzero(data[:, j] != np.round(data[:, j]) if kind != "Boolean"
                                 else ~np.isin(data[:, j], (0.0, 1.0)))
            if bad.size:
                expected = "0 or 1" if kind == "Boolean" else "an integer"
                raise SimulationFailed(f"{where}: row {bad[0] + 2}, column {name!r}: {data[bad[0], j]:g}; "
                                       f"expected {expected} ({name} is {kind})")
        dtype.append((name, {"Boolean": np.bool_, "Integer": np.int32, "Enumeration": np.int32}.get(kind, np.float64)))
    out = np.empty(len(body), dtype=dtype)
    for j, (name, _) in enumerate(dtype):
        out[name] = data[:, j]
    return out


def output_names(md, requested: list | None, fmu_name: str) -> list:
    """The variables to record: the requested ones (each checked against the FMU), else its outputs
    (or, an FMU without outputs, its local variables)."""
    if requested:
        names = {v.name for v in md.modelVariables}
        seen = set()
        for name in requested:
            if name not in names:
                raise SimulationFailed(f"--output-variables {name}: {fmu_name} has no variable {name!r}")
            if name in seen:
                raise SimulationFailed(f"--output-variables {name}: given twice")
            if name == "time":
                raise SimulationFailed("--output-variables time: the time is always the first column")
            seen.add(name)
        return list(requested)
    return [v.name for v in md.modelVariables if v.causality == "output"] or \
        [v.name for v in md.modelVariables if v.causality == "local" and not v.name.startswith("der(")]


def _settings(md, fmu: Path, interface: str, stop_time, step, rtol) -> tuple:
    exp = md.defaultExperiment
    stop_time = float(stop_time if stop_time is not None else (exp.stopTime if exp and exp.stopTime else 1.0))
    step = float(step if step is not None else (exp.stepSize if exp and exp.stepSize else stop_time / 500))
    for name, value in (("stop time", stop_time), ("step", step)):
        if not (math.isfinite(value) and value > 0):
            raise SimulationFailed(f"{fmu.name}: the {name} must be a positive number, got {value:g}")
    if stop_time / step > MAX_POINTS:
        raise SimulationFailed(f"{fmu.name}: --stop-time / --step = {stop_time / step:.3g} output points, at most "
                               f"{MAX_POINTS:.0e}")
    if rtol is None and exp is not None and exp.tolerance is not None:
        rtol = float(exp.tolerance)                  # what fmpy does
    if rtol is None and interface == "me":
        rtol = 1e-5                                  # fmpy's CVode default
    return stop_time, step, rtol


def run(fmu: str | Path, interface: str = "cs", stop_time: float | None = None, step: float | None = None,
        start_values: dict | None = None, rtol: float | None = None, input_file: str | Path | None = None,
        outputs: list | None = None) -> Simulation:
    """Simulate the FMU with fmpy after every setting was checked (nothing runs on a bad one)."""
    fmu = Path(fmu)
    try:
        md = model_description(fmu)
    except FmuError as e:
        raise SimulationFailed(str(e)) from None
    fmi_type = {"cs": "CoSimulation", "me": "ModelExchange"}[interface]
    if getattr(md, "coSimulation" if interface == "cs" else "modelExchange") is None:
        raise SimulationFailed(f"{fmu.name} has no {fmi_type} interface (try --interface "
                               f"{'me' if interface == 'cs' else 'cs'})")
    stop_time, step, rtol = _settings(md, fmu, interface, stop_time, step, rtol)
    names = {v.name for v in md.modelVariables}
    start_values = dict(start_values or {})
    for k in start_values:
        if k not in names:
            raise SimulationFailed(f"--start {k}: {fmu.name} has no variable {k!r}")
    recorded = output_names(md, outputs, fmu.name)
    signals, inputs_file = None, None
    if input_file is not None:
        signals = read_inputs(input_file, md)
        both = sorted(set(signals.dtype.names[1:]) & set(start_values))
        if both:
            raise SimulationFailed(f"--start {both[0]} and --input-file {input_file} both set {both[0]}; give it once")
        inputs_file = {"path": str(input_file), "sha256": hashlib.sha256(Path(input_file).read_bytes()).hexdigest(),
                       "columns": list(signals.dtype.names), "rows": len(signals)}
    log = []
    remove_stale_folders()
    unzipped = unpack(fmu)            # named by this process: removed below, or at the next start if killed
    try:
        result = simulate_fmu(unzipped, fmi_type=fmi_type, stop_time=stop_time, output_interval=step,
                              start_values=start_values, input=signals, output=recorded, relative_tolerance=rtol,
                              record_events=False, model_description=md,
                              logger=lambda *a: log.append(a[-1].decode(errors="replace") if isinstance(a[-1], bytes) else str(a[-1])))
    except Exception as e:
        detail = "; ".join(log[-3:]) if log else str(e)
        raise SimulationFailed(f"{fmu.name}: {one_line(detail)}") from None
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)
    order = ["time", *recorded]                      # as asked: fmpy records in the model description's order
    result = np.rec.fromarrays([result[n] for n in order], names=order).view(np.ndarray)
    return Simulation(result, md, interface, stop_time, step, rtol, start_values, inputs_file)
