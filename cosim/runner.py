"""Run a scenario: assemble the loop for each controller, co-simulate it and compute its
metrics. Writing the results is cosim.results' job; printing and plotting are the CLI's."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from smarobot.controllers import (POSITION_CONTROLLERS, ControllerError, FlexSensorReader, OnOffStiffness,
                                  PositionReference, SelfSensingStiffness, StiffnessReference, StiffnessSmcRbf)

from smarobot.models.soft_robot import estimator_parameters

from .cache import calibration, fmu_for
from .master import CoSimulation, WiringError, block_node, fmu_node
from .metrics import compute_metrics
from .plant import FmuPlant
from .scenario import Scenario, ScenarioError


@dataclass
class Run:
    """One controller's run of a scenario."""

    controller: str
    result: object              # cosim.master.Result
    metrics: dict
    fmu: Path                   # the plant FMU it ran
    guid: str


def _params(sc: Scenario, name: str, block, extra: dict | None = None):
    values = {**(extra or {}), **sc.controller_parameters.get(name, {})}
    try:
        return block.with_params(**values)
    except (ControllerError, TypeError) as e:
        raise ScenarioError(f"{sc.path}: controller.{name}: {e}") from None


def assemble(sc: Scenario, controller: str, plant: FmuPlant, plant_start: dict, cal: dict,
             extras: list) -> CoSimulation:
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
        sensing = SelfSensingStiffness(dt=dt, z_heating=tuple(cal["z_heating"]), z_cooling=tuple(cal["z_cooling"]),
                                       **self_sensing_filter(plant, plant_start, dt))
        # the self-sensing reads the measured R3 (seeded noise, r3_meter), not the plant's own value
        measured = {"R3": "R3_meas"} if "R3_meas" in plant.vr else {}
        blocks.append(block_node("self_sensing", sensing, {**measured, **(w.get("self_sensing") or {})}))
        blocks.append(block_node("stiffness_controller", _params(sc, "stiffness", StiffnessSmcRbf(dt=dt)),
                                 w.get("stiffness_controller")))
        if controller == "estimated_force":
            wiring.setdefault("S_b_est", "S_a")
    else:
        pulses = tuple(map(tuple, sc.stiffness.get("pulses", ())))
        blocks.append(block_node("schedule", OnOffStiffness(dt=dt, pulses=pulses), w.get("schedule")))
    blocks.append(block_node("controller", ctrl, wiring))
    fmus = [fmu_node("plant", plant, start=plant_start)]
    fmus[0].outputs.update({v: v for v in sc.record if v in plant.vr})
    fmus += extras
    return CoSimulation(dt, fmus, blocks)


SENSING_TAU = 1.0      # s: the self-sensing's branch detector low-passes R3 over this time


def self_sensing_filter(plant: FmuPlant, plant_start: dict, dt: float) -> dict:
    """Branch detection of the self-sensing matched to the R3 measurement noise of the plant: R3
    low-passed over SENSING_TAU, and a reversal only once the filtered R3 has moved back 8 standard
    deviations of its filtered noise from its extreme (a noise-free R3 keeps the 1e-6 Ohm default)."""
    declared = {v.name: v.start for v in plant.md.modelVariables}
    noise = float(plant_start.get("r3_meter.noise_std", declared.get("r3_meter.noise_std") or 0.0))
    if noise <= 0.0 or "R3_meas" not in plant.vr:
        return {}
    a = 1.0 - math.exp(-dt / SENSING_TAU)
    return {"tau": SENSING_TAU, "band": 8.0 * noise * math.sqrt(a / (2.0 - a))}


def estimator_start(sc: Scenario) -> dict:
    """Start values of the controller-side SMA-3 model: the default identification error
    (models.soft_robot.estimator_parameters) scaled by controller.estimator.mismatch (default 1;
    0 makes it the plant's twin), then the table's own variables."""
    table = dict(sc.controller_parameters.get("estimator") or {})
    mismatch = table.pop("mismatch", 1.0)
    try:
        return {**estimator_parameters(mismatch), **table}
    except ValueError as e:
        raise ScenarioError(f"{sc.path}: controller.estimator.mismatch: {e}") from None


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
        estimator_start(sc)                                # mismatch in range
        for name, value in sc.controller_parameters["estimator"].items():
            if name == "mismatch":
                continue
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


def run_scenario(sc: Scenario, progress: bool = True) -> list:
    """Run every controller of the scenario; return one Run each (write them with cosim.results)."""
    plant_path = fmu_for(sc.plant_fmu, f"{sc.path}: plant.fmu")
    needs_model = "estimated_force" in sc.controllers and sc.stiffness["kind"] != "closed_loop"
    runs = []
    with FmuPlant(plant_path) as plant:
        base = plant_start_values(sc, sc.controllers[0], plant)
        for r in sc.record:
            if r not in plant.vr:
                raise ScenarioError(f"{sc.path}: record: expected variables of {plant.path.name}, got {r!r}")
        cal = calibration(plant, {k: v for k, v in base.items() if k != "driver.mode"},
                          sc.stiffness["kind"] == "closed_loop")
        extras = []
        try:
            for i, f in enumerate(sc.fmus):
                node_plant = FmuPlant(fmu_for(f.fmu, f"{sc.path}: fmus[{i}].fmu"), instance_name=f.name)
                try:
                    extras.append(fmu_node(f.name, node_plant, f.inputs, f.outputs, f.parameters))
                except KeyError as e:
                    node_plant.close()
                    raise ScenarioError(f"{sc.path}: fmus[{i}]: {e.args[0]}") from None
            estimator = None
            if needs_model:   # the controller-side SMA-3 model: its own FMU, driven by the commanded current
                model = FmuPlant(fmu_for("StiffnessModel", f"{sc.path}"), instance_name="estimator")
                port = {"i_sma3": "i_sma3", "S_b_est": "S_b_est", **sc.wiring.get("estimator", {})}
                estimator = fmu_node("estimator", model, {"i_sma3": port["i_sma3"]}, {"S_b": port["S_b_est"]},
                                     estimator_start(sc))
                extras.append(estimator)
            for c in sc.controllers:
                nodes = [x for x in extras if x is not estimator or c == "estimated_force"]
                start = plant_start_values(sc, c, plant)
                try:
                    cosim = assemble(sc, c, plant, start, cal, nodes)
                except WiringError as e:
                    raise ScenarioError(f"{sc.path}: {e}") from None
                result = cosim.run(sc.duration, progress=progress)
                runs.append(Run(c, result, compute_metrics(sc, result, plant), plant_path, plant.md.guid))
        finally:
            for x in extras:
                x.plant.close()
    return runs
