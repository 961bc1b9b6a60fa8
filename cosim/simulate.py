"""Simulate any FMI 2.0 FMU with fmpy (`smarobot simulate`); cosim.results writes what it returns."""

from __future__ import annotations

from pathlib import Path

import math
import shutil

from fmpy import simulate_fmu

from smarobot.models.errors import SmarobotError

from .plant import FmuError, model_description, one_line

MAX_POINTS = 10_000_000     # output points (stop time / step): the result is held in memory


class SimulationFailed(SmarobotError, RuntimeError):
    """fmpy could not simulate the FMU; the message carries the FMU's own log."""


def run(fmu: str | Path, interface: str = "cs", stop_time: float | None = None, step: float | None = None,
        start_values: dict | None = None, rtol: float | None = None) -> tuple:
    """Simulate; return (result array, model description)."""
    fmu = Path(fmu)
    try:
        md = model_description(fmu)
    except FmuError as e:
        raise SimulationFailed(str(e)) from None
    fmi_type = {"cs": "CoSimulation", "me": "ModelExchange"}[interface]
    if getattr(md, "coSimulation" if interface == "cs" else "modelExchange") is None:
        raise SimulationFailed(f"{fmu.name} has no {fmi_type} interface (try --interface "
                               f"{'me' if interface == 'cs' else 'cs'})")
    exp = md.defaultExperiment
    stop_time = float(stop_time if stop_time is not None else (exp.stopTime if exp and exp.stopTime else 1.0))
    step = float(step if step is not None else (exp.stepSize if exp and exp.stepSize else stop_time / 500))
    for name, value in (("stop time", stop_time), ("step", step)):
        if not (math.isfinite(value) and value > 0):
            raise SimulationFailed(f"{fmu.name}: the {name} must be a positive number, got {value:g}")
    if stop_time / step > MAX_POINTS:
        raise SimulationFailed(f"{fmu.name}: --stop-time / --step = {stop_time / step:.3g} output points, at most "
                               f"{MAX_POINTS:.0e}")
    names = {v.name for v in md.modelVariables}
    for k in start_values or {}:
        if k not in names:
            raise SimulationFailed(f"--start {k}: {fmu.name} has no variable {k!r}")
    outputs = [v.name for v in md.modelVariables if v.causality == "output"] or \
        [v.name for v in md.modelVariables if v.causality == "local" and not v.name.startswith("der(")]
    log = []
    from .plant import remove_stale_folders, unpack

    remove_stale_folders()
    unzipped = unpack(fmu)            # named by this process: removed below, or at the next start if killed
    try:
        result = simulate_fmu(unzipped, fmi_type=fmi_type, stop_time=float(stop_time), output_interval=float(step),
                              start_values=dict(start_values or {}), output=outputs, relative_tolerance=rtol,
                              record_events=False,
                              logger=lambda *a: log.append(a[-1].decode(errors="replace") if isinstance(a[-1], bytes) else str(a[-1])))
    except Exception as e:
        detail = "; ".join(log[-3:]) if log else str(e)
        raise SimulationFailed(f"{fmu.name}: {one_line(detail)}") from None
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)
    return result, md
