"""Simulate any FMI 2.0 FMU with fmpy and write CSV, a JSON sidecar and a PNG plot."""

from __future__ import annotations

import json
import platform
from importlib.metadata import version
from pathlib import Path

import fmpy
import numpy as np
from fmpy import read_model_description, simulate_fmu

from smarobot.tools.plots import pyplot


class SimulationFailed(RuntimeError):
    """fmpy could not simulate the FMU; the message carries the FMU's own log."""


def run(fmu: str | Path, interface: str = "cs", stop_time: float | None = None, step: float | None = None,
        start_values: dict | None = None, rtol: float | None = None) -> tuple:
    """Simulate; return (result array, model description)."""
    fmu = Path(fmu)
    if not fmu.is_file():
        raise FileNotFoundError(f"FMU {str(fmu)!r} does not exist")
    md = read_model_description(str(fmu))
    fmi_type = {"cs": "CoSimulation", "me": "ModelExchange"}[interface]
    exp = md.defaultExperiment
    stop_time = stop_time if stop_time is not None else (exp.stopTime if exp and exp.stopTime else 1.0)
    step = step if step is not None else (exp.stepSize if exp and exp.stepSize else stop_time / 500)
    names = {v.name for v in md.modelVariables}
    for k in start_values or {}:
        if k not in names:
            raise KeyError(f"{fmu.name} has no variable {k!r}")
    outputs = [v.name for v in md.modelVariables if v.causality == "output"] or \
        [v.name for v in md.modelVariables if v.causality == "local" and not v.name.startswith("der(")]
    log = []
    try:
        result = simulate_fmu(str(fmu), fmi_type=fmi_type, stop_time=float(stop_time), output_interval=float(step),
                              start_values=dict(start_values or {}), output=outputs, relative_tolerance=rtol,
                              record_events=False,
                              logger=lambda *a: log.append(a[-1].decode() if isinstance(a[-1], bytes) else str(a[-1])))
    except Exception as e:
        detail = "; ".join(log[-3:]) if log else str(e)
        raise SimulationFailed(f"{fmu.name}: {detail}") from None
    return result, md


def write_results(result, md, out_dir: str | Path, stem: str, interface: str) -> dict:
    """CSV (one column per signal), JSON sidecar (units, FMU GUID, versions), PNG plot."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    units = {v.name: v.unit or (v.declaredType.unit if v.declaredType else "") for v in md.modelVariables}
    units["time"] = "s"
    names = list(result.dtype.names)
    csv = out / f"{stem}.csv"
    np.savetxt(csv, np.column_stack([result[n] for n in names]), delimiter=",", header=",".join(names),
               comments="", fmt="%.17g")
    meta = {"model": md.modelName, "guid": md.guid, "fmi_type": interface, "units": {n: units.get(n) for n in names},
            "versions": {"smarobot": version("smarobot"), "fmpy": fmpy.__version__, "numpy": np.__version__,
                         "python": platform.python_version()}}
    sidecar = out / f"{stem}.json"
    sidecar.write_text(json.dumps(meta, indent=2) + "\n")
    png = out / f"{stem}.png"
    plot(result, units, md.modelName, png)
    return {"csv": csv, "json": sidecar, "png": png}


def plot(result, units: dict, title: str, path: Path) -> None:
    plt = pyplot()

    signals = [n for n in result.dtype.names if n != "time"]
    fig, axes = plt.subplots(len(signals), 1, sharex=True, figsize=(7, 1.6 + 1.4 * len(signals)), squeeze=False)
    for ax, name in zip(axes[:, 0], signals):
        ax.plot(result["time"], result[name], lw=1.2)
        ax.set_ylabel(f"{name} [{units.get(name) or '1'}]")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
