"""A scenario's loops made runnable: its FMUs opened once, the plant calibrated once, and each
controller's LoopSpec (cosim/spec.py) assembled once into a master CoSimulation.

    with open_loops(sc) as loops:          # the plant, the [[fmus]] and the estimator, opened
        check(sc, loops)                   # reads loops.loop("tde"): assembled once, on first use
        result = loops.ready("tde").run(sc.duration)    # the same loop, its blocks calibrated

The checks (cosim/checks.py), the runner, the loop FMU (which translates an assembled loop) and
the sweeps' warm-up all go through Loops: nothing else opens a scenario's FMUs or makes its blocks.
"""

from __future__ import annotations

import math

from smarobot.controllers import SelfSensingStiffness
from smarobot.models.errors import SmarobotError
from smarobot.models.soft_robot import estimator_parameters

from . import loop
from .blocks import NativeBlock
from .cache import calibration, fmu_for
from .master import CoSimulation, WiringError, block_node, fmu_node
from .plant import FmuError, FmuPlant
from .scenario import Scenario, ScenarioError, join
from .spec import CONTROLLER, ESTIMATE, ESTIMATOR, ESTIMATOR_PORTS, LoopSpec

ESTIMATOR_FMU = "StiffnessModel"            # the controller-side SMA-3 model (catalog diagram)
SENSING_TAU = 1.0      # s: the self-sensing's branch detector low-passes R3 over this time


class Loops:
    """The FMUs of a scenario, opened once, and its loops, each assembled once (calibrated = False:
    the calibrated constants stay at their defaults, enough for the checks)."""

    def __init__(self, sc: Scenario, calibrated: bool = True):
        self.sc, self.calibrated = sc, calibrated
        self.plant = open_fmu(sc, "plant.fmu", sc.plant.fmu, "plant")
        self.extras, self._loops, self._ready, self._cal = [], {}, set(), None
        try:
            self.extras = open_extras(sc)
        except BaseException:
            self.close()
            raise

    @property
    def cal(self) -> dict | None:
        """The plant's calibration, computed (or read from its cache) on first use: after the checks."""
        if self.calibrated and self._cal is None:
            self._cal = plant_calibration(self.sc, self.plant)
        return self._cal

    def loop(self, controller: str) -> CoSimulation:
        """The controller's loop, assembled on first use with the calibrated constants at their
        defaults (what the checks read: wiring, signals, budget), then the same object."""
        ls = self.sc.loop(controller)
        if ls.controller not in self._loops:
            nodes = [x for x in self.extras if x.name != ESTIMATOR or ls.estimator]
            start = plant_start_values(self.sc, ls, self.plant)
            try:
                self._loops[ls.controller] = (assemble(ls, self.sc, self.plant, start, None, nodes), start)
            except WiringError as e:
                key = next((f"fmus[{i}]" for i, f in enumerate(self.sc.fmus) if f"FMU {f.name!r}" in str(e)), "wiring")
                raise ScenarioError(f"{self.sc.key(key)}: {e}") from None
        return self._loops[ls.controller][0]

    def ready(self, controller: str) -> CoSimulation:
        """The controller's loop ready to run: the assembled loop with its blocks made again with the
        plant's calibration (the same nodes, ports and wiring; only the blocks' constants change)."""
        cosim = self.loop(controller)
        ls = self.sc.loop(controller)
        if self.calibrated and ls.controller not in self._ready:
            start = self._loops[ls.controller][1]
            made = {b.name: b.block for b in blocks(ls, self.sc, self.cal, self_sensing_filter(self.plant, start,
                                                                                               self.sc.dt),
                                                    measured_r3(self.plant))}
            for node in cosim.blocks:
                node.block = made[node.name]
            self._ready.add(ls.controller)
        return cosim

    def close(self):
        for x in [self.plant] + [x.plant for x in self.extras]:
            x.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_loops(sc: Scenario, calibrated: bool = True) -> Loops:
    return Loops(sc, calibrated)


# ---- the FMUs ---------------------------------------------------------------------------------

def open_fmu(sc: Scenario, key: str, spec: str, instance: str) -> FmuPlant:
    """An FMU instance for a scenario key; an FMU that cannot be instantiated names the key."""
    path = fmu_for(spec, sc.key(key))
    try:
        return FmuPlant(path, instance_name=instance)
    except FmuError as e:
        raise ScenarioError(f"{sc.key(key)}: {e}") from None


def open_extras(sc: Scenario) -> list:
    """The FMU nodes beyond the plant: [[fmus]] and, where a controller needs it, the estimator."""
    extras, opened = [], []
    try:
        for i, f in enumerate(sc.fmus):
            fmu = open_fmu(sc, f"fmus[{i}].fmu", f.fmu, f.name)
            opened.append(fmu)
            for part, table in (("inputs", f.inputs), ("outputs", f.outputs)):
                for var in table:
                    v = fmu.variables.get(var)
                    if v is None or v.type != "Real" or (part == "inputs" and v.causality != "input"):
                        what = "a Real input" if part == "inputs" else "a Real variable"
                        raise ScenarioError(f"{sc.key(join(f'fmus[{i}].{part}', var))}: expected {what} of "
                                            f"{fmu.path.name}, got {var!r}")
            extras.append(fmu_node(f.name, fmu, f.inputs, f.outputs, f.parameters))
        if any(ls.estimator for ls in sc.loops):
            model = open_fmu(sc, "controller.estimator", ESTIMATOR_FMU, ESTIMATOR)
            opened.append(model)
            port = {p: p for p in ESTIMATOR_PORTS} | sc.wiring.get(ESTIMATOR, {})
            extras.append(fmu_node(ESTIMATOR, model, {"i_sma3": port["i_sma3"]}, {"S_b": port[ESTIMATE]},
                                   estimator_start(sc)))
    except BaseException:
        for fmu in opened:
            fmu.close()
        raise
    return extras


def plant_calibration(sc: Scenario, plant: FmuPlant) -> dict:
    """The plant's calibration for the loop (cosim/cache.py: computed once per plant configuration)."""
    base = plant_start_values(sc, sc.loops[0], plant)
    return calibration(plant, {k: v for k, v in base.items() if k != "driver.mode"}, sc.stiffness.kind == "closed_loop")


def estimator_start(sc: Scenario) -> dict:
    """Start values of the controller-side SMA-3 model: the default identification error
    (models.soft_robot.estimator_parameters) scaled by controller.estimator.mismatch (default 1;
    0 makes it the plant's twin), then the table's own variables."""
    table = dict(sc.controller_parameters.get(ESTIMATOR) or {})
    mismatch = table.pop("mismatch", 1.0)
    try:
        return {**estimator_parameters(mismatch), **table}
    except ValueError as e:
        raise ScenarioError(f"{sc.key('controller.estimator.mismatch')}: {e}") from None


def plant_start_values(sc: Scenario, ls: LoopSpec, plant: FmuPlant) -> dict:
    """The plant's start values: the seed, the modes the loop's controllers declare, the scenario's parameters."""
    needed = ls.plant_settings()          # name -> (value, which block declares it)
    for name, (_, who) in needed.items():
        if name not in plant.vr and name not in sc.plant.parameters:
            raise ScenarioError(f"{sc.key('plant.fmu')}: expected a plant with the variable {name!r} ({who} "
                                f"declares plant_settings {name!r}); {plant.path.name} has none")
    start = {"flex.seed": float(sc.seed)} if "flex.seed" in plant.vr else {}
    start |= {name: float(value) for name, (value, _) in needed.items()} | sc.plant.parameters
    unknown = [k for k in start if k not in plant.vr]
    if unknown:
        raise ScenarioError(f"{sc.key(join('plant.parameters', unknown[0]))}: expected a variable of "
                            f"{plant.path.name} (no variable {unknown[0]!r})")
    return start


# ---- the blocks -------------------------------------------------------------------------------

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


def make(sc: Scenario, ls: LoopSpec, name: str, auto: dict | None = None):
    """The master block of node `name`: `auto` values, then the node's [controller.*] table."""
    node = ls.node(name)
    key = ls.name if name == CONTROLLER else name
    try:
        return loop.make(node.cls, sc.dt, {**(auto or {}), **node.table}, f"controller.{key}")
    except loop.LoopError as e:
        raise ScenarioError(sc.key(str(e))) from None


def calibrated(sc: Scenario, cls, cal: dict | None) -> dict:
    """The parameters `cls` takes from the runner's calibration (all of them, or a clear error)."""
    names = loop.calibrated(cls)
    if cal is None:                           # checking only: the calibration has not run
        return {}
    missing = [n for n in names if n not in cal]
    if missing:
        raise ScenarioError(sc.key(f"{cls.__name__} declares calibrated {missing[0]!r}, which the calibration "
                                   f"does not provide (it provides {', '.join(k for k in cal if k != 'loop')})"))
    return {n: cal[n] for n in names}


def reader(sc: Scenario):
    """The scenario's flex-sensor reader (Eq 34) as a master block."""
    return make(sc, sc.loops[0], "reader")


def blocks(ls: LoopSpec, sc: Scenario, cal: dict | None, sensing: dict | None = None,
           sensing_wiring: dict | None = None) -> list:
    """The master BlockNodes of a loop, in its order. `sensing` are parameters of the self-sensing
    that the runner derives from the plant (its R3 filter), `sensing_wiring` its default wiring
    (the measured R3); the scenario's own tables win."""
    auto = {CONTROLLER: lambda: calibrated(sc, ls.cls, cal),
            "self_sensing": lambda: {**(sensing or {}), **calibrated(sc, SelfSensingStiffness, cal)}}
    nodes = []
    try:
        for node in ls.nodes:
            if node.cls is None:
                continue
            wiring = dict(node.wiring)
            if node.block is not None:               # a reference or schedule made from the scenario's data
                blk = NativeBlock(node.block, sc.dt)
            else:
                blk = make(sc, ls, node.name, auto[node.name]() if node.name in auto else None)
            if node.name == "self_sensing":
                wiring = {**(sensing_wiring or {}), **wiring}
            if node.name == CONTROLLER and ls.closed_loop and ESTIMATE in blk.inputs:
                wiring.setdefault(ESTIMATE, "S_a")
            nodes.append(block_node(node.name, blk, wiring))
    except ScenarioError:
        raise
    except SmarobotError as e:
        raise ScenarioError(sc.key(str(e))) from None
    return nodes


def measured_r3(plant: FmuPlant) -> dict:
    """The self-sensing's default wiring: the measured R3 (seeded noise, r3_meter) where the plant has one."""
    return {"R3": "R3_meas"} if "R3_meas" in plant.vr else {}


def assemble(ls: LoopSpec, sc: Scenario, plant: FmuPlant, plant_start: dict, cal: dict | None,
             extras: list) -> CoSimulation:
    """The loop of one controller: its Python blocks and the FMUs; cal None leaves the calibrated
    constants at their defaults (enough to check the wiring). The self-sensing reads the measured
    R3, with its branch detector matched to that noise."""
    nodes = blocks(ls, sc, cal, sensing=self_sensing_filter(plant, plant_start, sc.dt),
                   sensing_wiring=measured_r3(plant))
    fmus = [fmu_node("plant", plant, start=plant_start)]
    fmus[0].outputs.update({v: v for v in sc.record if v in plant.vr})
    return CoSimulation(sc.dt, fmus + list(extras), nodes, delay=sc.delay)


__all__ = ["ESTIMATOR_FMU", "Loops", "assemble", "blocks", "estimator_start", "open_extras", "open_fmu",
           "open_loops", "plant_calibration", "plant_start_values", "reader", "self_sensing_filter"]
