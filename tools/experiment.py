"""Run a scenario: assemble the loop for each controller, co-simulate, compute the metrics,
write CSV + JSON + PNG, and print our numbers beside the paper's."""

from __future__ import annotations

import hashlib
import json
import math
import platform
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path

import numpy as np

from smarobot.controllers import (POSITION_CONTROLLERS, ControllerError, FlexSensorReader, OnOffStiffness,
                                  PositionReference, SelfSensingStiffness, StiffnessModel, StiffnessReference,
                                  StiffnessSmcRbf)
from smarobot.fmu.build import build_fmu
from smarobot.fmu.plant import FmuPlant
from smarobot.models.catalog import CATALOG, resolve

from .calibrate import calibrate_actuator, fit_self_sensing
from .cosim import CoSimulation, WiringError, block_node, fmu_node
from .scenario import Scenario, ScenarioError
from .plots import pyplot

BUILD = Path("build")


def _sources_mtime() -> float:
    """The newest modification time of the files an FMU is generated from."""
    import smarobot.fmu as fmu_pkg
    import smarobot.models as models_pkg
    roots = [Path(models_pkg.__file__).parent, Path(fmu_pkg.__file__).parent]
    return max(f.stat().st_mtime for r in roots for f in r.rglob("*") if f.suffix in (".py", ".c", ".h", ".j2"))


def fmu_for(spec: str, where: str) -> Path:
    """A catalog diagram's FMU (built into build/ unless newer than every model and exporter
    source) or an .fmu path."""
    if spec in CATALOG:
        path = BUILD / f"{spec}.fmu"
        if not path.exists() or path.stat().st_mtime < _sources_mtime():
            build_fmu(resolve(spec), path)
        return path
    path = Path(spec)
    if path.suffix != ".fmu" or not path.is_file():
        raise ScenarioError(f"{where}: expected a catalog diagram ({', '.join(CATALOG)}) or an existing .fmu file, "
                            f"got {spec!r}")
    return path


def calibration(plant: FmuPlant, parameters: dict, closed_loop: bool) -> dict:
    """The plant's Eq 14 and Eq 35 fits, cached in build/calibration/ by FMU GUID and overrides."""
    key = hashlib.sha256(json.dumps([plant.md.guid, sorted(parameters.items()), closed_loop]).encode()).hexdigest()[:16]
    cache = BUILD / "calibration" / f"{key}.json"
    if cache.exists():
        return json.loads(cache.read_text())
    act = calibrate_actuator(plant, start=parameters)
    cal = {k: act[k] for k in ("n1", "n2", "n3", "m1", "m2", "m3")}
    if closed_loop:
        cal.update({k: list(v) for k, v in fit_self_sensing(plant, start=parameters).items() if k.startswith("z_")})
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(cal, indent=1))
    return cal


@dataclass
class Run:
    controller: str
    result: object
    metrics: dict


def _params(sc: Scenario, name: str, block, extra: dict | None = None):
    values = {**(extra or {}), **sc.controller_parameters.get(name, {})}
    try:
        return block.with_params(**values)
    except (ControllerError, TypeError) as e:
        raise ScenarioError(f"{sc.path}: controller.{name}: {e}") from None


def assemble(sc: Scenario, controller: str, plant: FmuPlant, plant_start: dict, cal: dict, extras: list,
             stiffness_fmu: Path | None) -> CoSimulation:
    dt, w = sc.dt, sc.wiring
    ref = {k: (tuple(map(tuple, v)) if k == "segments" else v) for k, v in sc.reference.items()}
    blocks = [block_node("reference", PositionReference(dt=dt, **ref), w.get("reference")),
              block_node("reader", _params(sc, "reader", FlexSensorReader(dt=dt)), w.get("reader"))]
    ctrl = POSITION_CONTROLLERS[controller](dt=dt)
    auto = {}
    if controller == "estimated_force":
        auto = {k: cal[k] for k in ("n1", "n2", "n3", "m1", "m2", "m3")}
    ctrl = _params(sc, controller, ctrl, auto)
    wiring = dict(w.get("controller", {}))
    kind = sc.stiffness["kind"]
    if kind == "closed_loop":
        blocks.append(block_node("stiffness_reference", StiffnessReference(
            dt=dt, segments=tuple(map(tuple, sc.stiffness["segments"])),
            **({"initial": sc.stiffness["initial"]} if "initial" in sc.stiffness else {})), w.get("stiffness_reference")))
        sensing = SelfSensingStiffness(dt=dt, z_heating=tuple(cal["z_heating"]), z_cooling=tuple(cal["z_cooling"]))
        blocks.append(block_node("self_sensing", sensing, w.get("self_sensing")))
        blocks.append(block_node("stiffness_controller", _params(sc, "stiffness", StiffnessSmcRbf(dt=dt)),
                                 w.get("stiffness_controller")))
        if controller == "estimated_force":
            wiring.setdefault("S_b_est", "S_a")
    else:
        pulses = tuple(map(tuple, sc.stiffness.get("pulses", ())))
        blocks.append(block_node("schedule", OnOffStiffness(dt=dt, pulses=pulses), w.get("schedule")))
        if controller == "estimated_force":
            est = StiffnessModel(dt, stiffness_fmu, sc.controller_parameters.get("estimator"))
            blocks.append(block_node("estimator", est, w.get("estimator")))
    blocks.append(block_node("controller", ctrl, wiring))
    fmus = [fmu_node("plant", plant, start=plant_start)]
    fmus[0].outputs.update({v: v for v in sc.record if v in plant.vr})
    fmus += extras
    return CoSimulation(dt, fmus, blocks)


def plant_start_values(sc: Scenario, controller: str, plant: FmuPlant) -> dict:
    start = {"flex.seed": float(sc.seed), **sc.plant_parameters}
    if controller == "pi":
        start.setdefault("driver.mode", 1.0)
    if sc.stiffness["kind"] == "closed_loop":
        start.setdefault("stiffness_heat.drive", 1.0)
    unknown = [k for k in start if k not in plant.vr]
    if unknown:
        raise ScenarioError(f"{sc.path}: plant.parameters.{unknown[0]}: expected a variable of "
                            f"{plant.path.name} (no variable {unknown[0]!r})")
    return start


def check(sc: Scenario) -> None:
    """Everything that can be checked before a run: FMU variables, controller parameters."""
    from fmpy import read_model_description

    names = {v.name for v in read_model_description(str(fmu_for(sc.plant_fmu, f"{sc.path}: plant.fmu"))).modelVariables}
    for key, values in (("plant.parameters", sc.plant_parameters), ("record", {r: 0 for r in sc.record})):
        for name in values:
            if name not in names:
                raise ScenarioError(f"{sc.path}: {key}: no variable {name!r} in the plant FMU {sc.plant_fmu}")
    for i, f in enumerate(sc.fmus):
        fmu_names = {v.name for v in read_model_description(str(fmu_for(f.fmu, f"{sc.path}: fmus[{i}].fmu"))).modelVariables}
        for part, table in (("inputs", f.inputs), ("outputs", f.outputs), ("parameters", f.parameters)):
            for var in table:
                if var not in fmu_names:
                    raise ScenarioError(f"{sc.path}: fmus[{i}].{part}.{var}: no variable {var!r} in {f.fmu}")
    for c in sc.controllers:
        _params(sc, c, POSITION_CONTROLLERS[c]())
    for name, cls in (("stiffness", StiffnessSmcRbf), ("reader", FlexSensorReader)):
        if name in sc.controller_parameters:
            _params(sc, name, cls())
    if sc.controller_parameters.get("estimator"):       # start values of the controller-side SMA-3 model
        model_names = {v.name for v in read_model_description(str(fmu_for("StiffnessModel", str(sc.path)))).modelVariables}
        for name, value in sc.controller_parameters["estimator"].items():
            if name not in model_names or isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ScenarioError(f"{sc.path}: controller.estimator.{name}: expected a number for a variable of "
                                    f"StiffnessModel (e.g. stiffness_heat.a1), got {value!r}")
    for block, ports in sc.wiring.items():
        if block == "controller":
            for c in sc.controllers:
                ctrl = POSITION_CONTROLLERS[c]
                bad = set(ports) - set(ctrl.inputs) - set(ctrl.outputs)
                if bad:
                    raise ScenarioError(f"{sc.path}: wiring.controller.{sorted(bad)[0]}: {c} has no such port "
                                        f"(ports: {', '.join(ctrl.inputs + ctrl.outputs)})")


def run_scenario(sc: Scenario, out_dir: Path | None, progress: bool = True) -> list:
    plant_path = fmu_for(sc.plant_fmu, f"{sc.path}: plant.fmu")
    needs_model = "estimated_force" in sc.controllers and sc.stiffness["kind"] != "closed_loop"
    stiffness_fmu = fmu_for("StiffnessModel", f"{sc.path}") if needs_model else None
    runs = []
    with FmuPlant(plant_path) as plant:
        base = plant_start_values(sc, sc.controllers[0], plant)
        for r in sc.record:
            if r not in plant.vr:
                raise ScenarioError(f"{sc.path}: record: expected variables of {plant.path.name}, got {r!r}")
        cal = calibration(plant, {k: v for k, v in base.items() if k != "driver.mode"},
                          sc.stiffness["kind"] == "closed_loop")
        extras = []
        for i, f in enumerate(sc.fmus):
            node_plant = FmuPlant(fmu_for(f.fmu, f"{sc.path}: fmus[{i}].fmu"), instance_name=f.name)
            try:
                extras.append(fmu_node(f.name, node_plant, f.inputs, f.outputs, f.parameters))
            except KeyError as e:
                raise ScenarioError(f"{sc.path}: fmus[{i}]: {e.args[0]}") from None
        try:
            for c in sc.controllers:
                start = plant_start_values(sc, c, plant)
                try:
                    cosim = assemble(sc, c, plant, start, cal, extras, stiffness_fmu)
                except WiringError as e:
                    raise ScenarioError(f"{sc.path}: {e}") from None
                result = cosim.run(sc.duration, progress=progress)
                runs.append(Run(c, result, compute_metrics(sc, result, plant)))
                for b in cosim.blocks:
                    if hasattr(b.block, "close"):
                        b.block.close()
        finally:
            for x in extras:
                x.plant.close()
        if out_dir is not None:
            write_outputs(sc, runs, out_dir, plant, plant_path)
    return runs


# --- metrics -------------------------------------------------------------------------------
def error(result) -> np.ndarray:
    """The tracking error as the paper reports it: x - x_d in mm (measured position)."""
    return result["x_meas"] - result["x_ref"]


def compute_metrics(sc: Scenario, result, plant: FmuPlant) -> dict:
    t = result.time
    out = {}
    for m in sc.metrics:
        inside = (t >= m.window[0]) & (t < m.window[1])     # half open: a reference step at t1 is not in
        if m.kind == "rms_error":
            out[m.name] = float(np.sqrt(np.mean(error(result)[inside] ** 2)))
        elif m.kind == "max_min_error":
            e = error(result)[inside]
            out[m.name] = [float(e.max()), float(e.min())]
        elif m.kind == "settling_time":
            e = np.abs(error(result)[inside])
            outside = np.flatnonzero(e > m.tolerance)
            if len(outside) and outside[-1] == len(e) - 1:
                out[m.name] = math.inf
            else:
                out[m.name] = float(t[inside][outside[-1] + 1] - m.window[0]) if len(outside) else 0.0
        else:  # stiffness_error, where S_d is reachable
            e_m, e_a, e1, i1, i3 = plant.get(["stiffness_wires.E_M", "stiffness_wires.E_A", "stiffness.E1",
                                              "stiffness.I1", "stiffness.I3"])
            lo, hi = e1 * i1 + 4 * e_m * i3, e1 * i1 + 4 * e_a * i3
            sd = result["S_d"]
            ok = inside & (sd >= lo) & (sd <= hi)
            out[m.name] = float(np.sqrt(np.mean((result["S_b"][ok] - sd[ok]) ** 2)) * 1e6) if ok.any() else math.nan
    return out


def format_table(sc: Scenario, runs: list) -> list[str]:
    """Our metrics with the paper's beside them: one row per metric, ours | paper per controller."""
    unit = {"rms_error": "mm", "max_min_error": "mm", "settling_time": "s", "stiffness_error": "1e-6 N m2"}

    def fmt(v):
        if v is None:
            return "-"
        if isinstance(v, list):
            return "/".join(f"{x:.1f}" for x in v)
        return "never" if v == math.inf else f"{v:.2f}"

    head = f"{'metric':34s}" + "".join(f" {r.controller + ' (ours | paper)':>32s}" for r in runs)
    lines = [f"{sc.name}: {sc.title}", head]
    for m in sc.metrics:
        row = f"{m.name + ' [' + unit[m.kind] + ']':34s}"
        for r in runs:
            row += f" {fmt(r.metrics[m.name]) + ' | ' + fmt(m.paper.get(r.controller)):>32s}"
        lines.append(row)
    return lines


# --- outputs -------------------------------------------------------------------------------
def write_outputs(sc: Scenario, runs: list, out_dir: Path, plant: FmuPlant, plant_path: Path):
    out_dir.mkdir(parents=True, exist_ok=True)
    text = sc.path.read_text()
    for r in runs:
        names = ["time", *r.result.signals]
        data = np.column_stack([r.result.time, *r.result.signals.values()])
        csv = out_dir / f"{sc.name}_{r.controller}.csv"
        np.savetxt(csv, data, delimiter=",", header=",".join(names), comments="", fmt="%.12g")
        meta = {
            "scenario": str(sc.path), "scenario_sha256": hashlib.sha256(text.encode()).hexdigest(),
            "title": sc.title, "controller": r.controller, "seed": sc.seed, "dt": sc.dt, "duration": sc.duration,
            "units": {"time": "s", **r.result.units}, "metrics": r.metrics,
            "paper": {m.name: m.paper.get(r.controller) for m in sc.metrics},
            "fmu": {"path": str(plant_path), "guid": plant.md.guid},
            "versions": {p: version(p) for p in ("smarobot", "fmpy", "numpy", "scipy", "sympy")} |
                        {"python": platform.python_version()},
        }
        (csv.with_suffix(".json")).write_text(json.dumps(meta, indent=2, default=str) + "\n")
    plot(sc, runs, out_dir / f"{sc.name}.png")


def plot(sc: Scenario, runs: list, path: Path):
    plt = pyplot()

    panels = ["tracking", "error", "input"]
    if any("F_d_est" in r.result.signals for r in runs):
        panels.append("force")
    if any("S_d" in r.result.signals for r in runs) or sc.stiffness["kind"] == "open_loop":
        panels.append("stiffness")
    fig, axes = plt.subplots(len(panels), 1, sharex=True, figsize=(9, 2.2 * len(panels) + 0.6), squeeze=False)
    ax = dict(zip(panels, axes[:, 0]))
    first = runs[0].result
    ax["tracking"].plot(first.time, first["x_ref"], "k--", lw=1, label="x_d")
    for r in runs:
        res = r.result
        ax["tracking"].plot(res.time, res["x_meas"], lw=1, label=r.controller)
        ax["error"].plot(res.time, error(res), lw=1, label=r.controller)
        if "V_sma2" in res.signals:
            ax["input"].plot(res.time, res["V_sma2"], lw=0.8, label=f"{r.controller} V_SMA-2")
        else:
            ax["input"].plot(res.time, res["PWM_sma2"] * 6.0 / 255, lw=0.8, label=f"{r.controller} PWM x 6 V/255")
        if "force" in ax:
            if "F_d_est" in res.signals:
                ax["force"].plot(res.time, res["F_d_est"], lw=1, label=f"{r.controller} estimated F_d")
            ax["force"].plot(res.time, res["F_d"], lw=0.8, alpha=0.7, label=f"{r.controller} measured F_d")
        if "stiffness" in ax:
            ax["stiffness"].plot(res.time, res["S_b"] * 1e6, lw=1, label=f"{r.controller} S_b")
    if "stiffness" in ax and "S_d" in first.signals:
        ax["stiffness"].plot(first.time, first["S_d"] * 1e6, "k--", lw=1, label="S_d")
    labels = {"tracking": "x [mm]", "error": "x - x_d [mm]", "input": "input [V]", "force": "F_d [N]",
              "stiffness": "S_b [1e-6 N m2]"}
    for name, a in ax.items():
        a.set_ylabel(labels[name])
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(f"{sc.title}" + (f" (cf. paper {sc.figure})" if sc.figure else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
