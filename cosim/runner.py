"""Run a scenario: assemble the loop for each controller, co-simulate it and compute its
metrics. Writing the results is cosim.results' job; printing and plotting are the CLI's."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from . import loop
from .cache import calibration, fmu_for
from .master import CoSimulation, WiringError, fmu_node
from .metrics import compute_metrics
from .plant import FmuPlant
from .scenario import Scenario, ScenarioError


@dataclass
class Run:
    """One controller's run of a scenario."""

    controller: str             # its name: the registry name or the class of 'file.py:Class'
    result: object              # cosim.master.Result
    metrics: dict
    fmu: Path                   # the plant FMU it ran
    guid: str
    plots: dict = None          # what the controller declares to plot (cosim/loop.py plots)


def assemble(sc: Scenario, controller: str, plant: FmuPlant, plant_start: dict, cal: dict,
             extras: list) -> CoSimulation:
    """The loop around `controller` (a registry name or 'file.py:Class'): its Python blocks
    (cosim/loop.py) and the FMUs."""
    blocks = loop.blocks(sc, controller, cal)
    fmus = [fmu_node("plant", plant, start=plant_start)]
    fmus[0].outputs.update({v: v for v in sc.record if v in plant.vr})
    fmus += extras
    return CoSimulation(sc.dt, fmus, blocks)


def plant_start_values(sc: Scenario, controller: str, plant: FmuPlant) -> dict:
    start = {"flex.seed": float(sc.seed), **sc.plant_parameters}
    for name, value in loop.plant_settings_for(sc, controller).items():    # what the controllers declare
        start.setdefault(name, float(value))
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
    loop.check(sc)
    if sc.controller_parameters.get("estimator"):       # start values of the controller-side SMA-3 model
        model_names = {v.name for v in read_model_description(str(fmu_for("StiffnessModel", str(sc.path)))).modelVariables}
        for name, value in sc.controller_parameters["estimator"].items():
            if name not in model_names or isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ScenarioError(f"{sc.path}: controller.estimator.{name}: expected a number for a variable of "
                                    f"StiffnessModel (e.g. stiffness_heat.a1), got {value!r}")


def run_scenario(sc: Scenario, progress: bool = True) -> list:
    """Run every controller of the scenario; return one Run each (write them with cosim.results)."""
    plant_path = fmu_for(sc.plant_fmu, f"{sc.path}: plant.fmu")
    needs_model = sc.stiffness["kind"] != "closed_loop" and any(loop.reads_estimate(sc, c) for c in sc.controllers)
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
                                     sc.controller_parameters.get("estimator"))
                extras.append(estimator)
            for c in sc.controllers:
                nodes = [x for x in extras if x is not estimator or loop.reads_estimate(sc, c)]
                start = plant_start_values(sc, c, plant)
                try:
                    cosim = assemble(sc, c, plant, start, cal, nodes)
                except WiringError as e:
                    raise ScenarioError(f"{sc.path}: {e}") from None
                result = cosim.run(sc.duration, progress=progress)
                runs.append(Run(loop.name_of(c), result, compute_metrics(sc, result, plant), plant_path, plant.md.guid,
                                loop.plots(loop.controller_class(sc, c))))
        finally:
            for x in extras:
                x.plant.close()
    return runs
