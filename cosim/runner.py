"""Run a scenario: assemble the loop for each controller, co-simulate it and compute its
metrics. Writing the results is cosim.results' job; printing and plotting are the CLI's.

`check` does everything that can be done before a run: the FMUs' declared variables and
ranges, the reference on the whole time grid, the wiring and the memory budget (it assembles
every loop once without running it). A run's own failures (an FMU call, a formula) are one
line naming the scenario file, the controller and the time."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from smarobot.controllers import (FlexSensorReader, SelfSensingStiffness, StiffnessSmcRbf, on_off_stiffness,
                                  position_reference, stiffness_reference)
from smarobot.controllers.expressions import ExpressionError, evaluate
from smarobot.models.soft_robot import estimator_parameters

from . import loop
from .cache import calibration, fmu_for
from .ablations import ABLATIONS, applies, variant
from .master import BlockFailure, CoSimulation, WiringError, fmu_node
from .metrics import EQ10_VARIABLES, compute_metrics, tie_bands
from .plant import FmuError, FmuPlant
from .scenario import MAX_VALUES, Scenario, ScenarioError, join

ESTIMATOR_FMU = "StiffnessModel"            # the controller-side SMA-3 model (catalog diagram)
ESTIMATOR_PORTS = ("i_sma3", "S_b_est")     # its signals, renamed by [wiring] "estimator.PORT"


@dataclass
class Run:
    """One controller's run of a scenario."""

    controller: str             # its name: the registry name or the class of 'file.py:Class'
    result: object              # cosim.master.Result
    metrics: dict
    fmu: Path                   # the plant FMU it ran
    guid: str
    plots: dict = None          # what the controller declares to plot (cosim/loop.py plots)
    ties: dict = None           # per position metric, the band a comparison of it cannot resolve (metrics.tie_bands)


def loop_blocks(sc: Scenario, controller: str) -> dict:
    """The block classes of a controller's loop, by node name (what [wiring] keys refer to)."""
    st = sc.stiffness
    blocks = {"reference": type(position_reference(**sc.reference.parameters())), "reader": FlexSensorReader,
              "controller": loop.controller_class(sc, controller)}
    if st.kind == "closed_loop":
        blocks |= {"stiffness_reference": type(stiffness_reference(st.segments, st.initial)),
                   "self_sensing": SelfSensingStiffness, "stiffness_controller": StiffnessSmcRbf}
    else:
        blocks["schedule"] = type(on_off_stiffness(st.pulses))
    return blocks


def needs_estimator(sc: Scenario, controller: str) -> bool:
    """A controller that reads S_b_est, in open-loop (or no) stiffness control, reads it from the SMA-3 model."""
    return sc.stiffness.kind != "closed_loop" and loop.reads_estimate(sc, controller)


def assemble(sc: Scenario, controller: str, plant: FmuPlant, plant_start: dict, cal: dict | None,
             extras: list) -> CoSimulation:
    """The loop of one controller (a registry name or 'file.py:Class'): its Python blocks from the
    declarations (cosim/loop.py) and the FMUs; cal None leaves the calibrated constants at their
    defaults (enough to check the wiring)."""
    # the self-sensing reads the measured R3 (seeded noise, r3_meter), with its branch detector
    # matched to that noise
    measured = {"R3": "R3_meas"} if "R3_meas" in plant.vr else {}
    blocks = loop.blocks(sc, controller, cal, sensing=self_sensing_filter(plant, plant_start, sc.dt),
                         sensing_wiring=measured)
    fmus = [fmu_node("plant", plant, start=plant_start)]
    fmus[0].outputs.update({v: v for v in sc.record if v in plant.vr})
    fmus += extras
    return CoSimulation(sc.dt, fmus, blocks)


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
        raise ScenarioError(f"{sc.key('controller.estimator.mismatch')}: {e}") from None


def plant_start_values(sc: Scenario, controller: str, plant: FmuPlant) -> dict:
    """The plant's start values: the seed, the modes the loop's controllers declare, the scenario's parameters."""
    needed = loop.plant_settings_for(sc, controller)          # name -> (value, which block declares it)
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


# ---- checks before a run -------------------------------------------------------------------

def declared_range(v) -> tuple:
    """The [min, max] an FMU declares for a variable (its own or its type's; infinite if none)."""
    def bound(name, default):
        value = getattr(v, name, None)
        if value is None and getattr(v, "declaredType", None) is not None:
            value = getattr(v.declaredType, name, None)
        return default if value is None else float(value)
    return bound("min", -math.inf), bound("max", math.inf)


def _settable(v) -> bool:
    """A Real that can take a start value before initialisation: parameter, input or a state's start."""
    return v.type == "Real" and v.variability != "constant" and (
        v.causality in ("parameter", "input") or (v.causality == "local" and v.initial in ("exact", "approx")))


def _check_start_values(sc: Scenario, key: str, values: dict, plant: FmuPlant):
    for name, value in values.items():
        where = sc.key(join(key, name))
        v = plant.variables.get(name)
        if v is None:
            raise ScenarioError(f"{where}: expected a variable of {plant.path.name} (no variable {name!r})")
        if not _settable(v):
            raise ScenarioError(f"{where}: expected a parameter, input or state of {plant.path.name}; {name} is "
                                f"{v.causality} ({v.variability}, initial {v.initial}) and takes no start value")
        lo, hi = declared_range(v)
        if not lo <= value <= hi:
            raise ScenarioError(f"{where}: expected a value in [{lo:g}, {hi:g}] (the range {plant.path.name} "
                                f"declares for {name}), got {value:g}")


def _check_plant(sc: Scenario, plant: FmuPlant):
    _check_start_values(sc, "plant.parameters", sc.plant.parameters, plant)
    seed = plant.variables.get("flex.seed")
    if seed is not None and "flex.seed" not in sc.plant.parameters:
        lo, hi = declared_range(seed)
        if not lo <= sc.seed <= hi:
            raise ScenarioError(f"{sc.key('seed')}: expected a seed in [{lo:g}, {hi:g}] (flex.seed of "
                                f"{plant.path.name}), got {sc.seed}")
    for i, name in enumerate(sc.record):
        v = plant.variables.get(name)
        if v is None:
            raise ScenarioError(f"{sc.key(f'record[{i}]')}: expected a variable of {plant.path.name} "
                                f"(no variable {name!r})")
        if v.causality == "input" or v.type != "Real":
            raise ScenarioError(f"{sc.key(f'record[{i}]')}: expected a Real output or internal variable of "
                                f"{plant.path.name}, got the {v.causality} {name!r} (inputs are recorded as "
                                f"the signals that drive them)")
    if any(m.kind == "stiffness_error" for m in sc.metrics):
        missing = [n for n in EQ10_VARIABLES if n not in plant.vr]
        if missing:
            raise ScenarioError(f"{sc.key('metrics')}: stiffness_error needs the Eq 10 parameters "
                                f"{', '.join(EQ10_VARIABLES)}; {plant.path.name} has no {missing[0]}")
    if sc.stiffness.kind == "open_loop":
        signal = sc.wiring.get("schedule", {}).get("i_sma3", "i_sma3")
        if signal in plant.variables:
            lo, hi = declared_range(plant.variables[signal])
            for i, (_, _, current) in enumerate(sc.stiffness.pulses):
                if not lo <= current <= hi:
                    raise ScenarioError(f"{sc.key(f'stiffness.pulses[{i}][2]')}: expected a current in "
                                        f"[{lo:g}, {hi:g}] A (the range {plant.path.name} declares for {signal}), "
                                        f"got {current:g}")


def working_range(sc: Scenario) -> tuple:
    """The positions the robot's flex-sensor reading spans (Eq 34 over the sensor's voltage span, with
    the scenario's reader constants): a reference outside it could never be measured."""
    reader = loop.make_for(sc, FlexSensorReader, "reader")
    v_min, v_max = reader.params["V_min"], reader.params["V_max"]
    try:
        ends = [reader.step(0.0, {"V_sensor": v})["x_meas"] for v in (v_min, v_max)]
    except ZeroDivisionError:
        raise ScenarioError(f"{sc.key('controller.reader')}: expected V_min and V_max that differ "
                            f"(Eq 34 divides by V_max - V_min), got {v_min:g} and {v_max:g}") from None
    if not all(math.isfinite(x) for x in ends) or ends[0] == ends[1]:
        raise ScenarioError(f"{sc.key('controller.reader')}: expected Eq 34 constants that map the sensor's "
                            f"voltage span to a range of positions, got {min(ends):g} to {max(ends):g} mm")
    return min(ends) + 0.0, max(ends) + 0.0          # + 0.0: no -0 in messages


def _check_reference(sc: Scenario):
    lo, hi = working_range(sc)
    ref = sc.reference
    block = position_reference(**ref.parameters())             # the block's defaults filled in
    value = block.param_value
    start = value("start_time") if ref.kind == "expr" else None
    expected = f"a position in the robot's working range [{lo:g}, {hi:g}] mm (what the flex-sensor reading " \
               f"of Eq 34 spans)"
    levels = [] if ref.kind == "square" or (ref.kind == "expr" and start <= 0) else \
        [("initial", value("initial"), "")]                      # initial: before the first segment
    if ref.kind == "step":
        levels.append(("value", value("value"), ""))
    elif ref.kind == "square":
        levels += [(f"segments[{i}][2]", row[2], "") for i, row in enumerate(ref.segments)]
    elif ref.kind == "sine":
        for i, (_, _, offset, amp, _) in enumerate(ref.segments):
            levels += [(f"segments[{i}]", offset - abs(amp), "offset - amplitude = "),
                       (f"segments[{i}]", offset + abs(amp), "offset + amplitude = ")]
    for key, x, what in levels:
        if not lo <= x <= hi:
            raise ScenarioError(f"{sc.key('reference.' + key)}: expected {expected}, got {what}{x:g}")
    if ref.kind == "expr":
        t = sc.times()
        t = t[t >= start]
        try:
            x, _, _ = evaluate(ref.expr, t, derivatives=2)
        except ExpressionError as e:
            raise ScenarioError(f"{sc.key('reference.expr')}: {e}") from None
        outside = ((x < lo) | (x > hi)).nonzero()[0]
        if outside.size:
            k = outside[0]
            raise ScenarioError(f"{sc.key('reference.expr')}: expected {expected}, got {x[k]:g} at t = {t[k]:g} s")


def _check_stiffness_reference(sc: Scenario):
    t = sc.times()
    for i, (t0, t1, text) in enumerate(sc.stiffness.segments):
        last = i == len(sc.stiffness.segments) - 1
        inside = t[(t >= t0) & ((t < t1) | ((t == t1) & last))]
        try:
            s_d, = evaluate(text, inside)
        except ExpressionError as e:
            raise ScenarioError(f"{sc.key(f'stiffness.segments[{i}][2]')}: {e}") from None
        bad = (s_d <= 0).nonzero()[0]
        if bad.size:
            raise ScenarioError(f"{sc.key(f'stiffness.segments[{i}][2]')}: expected a positive stiffness S_d "
                                f"[1e-6 N m2], got {s_d[bad[0]]:g} at t = {inside[bad[0]]:g} s")


def _check_wiring_keys(sc: Scenario):
    blocks = {}
    for c in sc.controllers:
        blocks |= loop_blocks(sc, c)
    for block, ports in sc.wiring.items():
        for port in ports:
            where = sc.key(join("wiring", f"{block}.{port}"))
            if block == "estimator":
                if not any(needs_estimator(sc, c) for c in sc.controllers):
                    raise ScenarioError(f"{where}: this loop has no estimator (only a controller that reads "
                                        f"S_b_est, with open-loop or no stiffness control, has one)")
                if port not in ESTIMATOR_PORTS:
                    raise ScenarioError(f"{where}: the estimator has no port {port!r} (ports: "
                                        f"{', '.join(ESTIMATOR_PORTS)})")
                continue
            if block not in blocks:
                raise ScenarioError(f"{where}: this loop has no {block} block (stiffness.kind = "
                                    f"{sc.stiffness.kind!r}; blocks: {', '.join(blocks)})")
            classes = [loop_blocks(sc, c)[block] for c in sc.controllers] if block == "controller" else [blocks[block]]
            for cls in classes:
                ports = tuple(cls.inputs) + tuple(cls.outputs)
                if port not in ports:
                    raise ScenarioError(f"{where}: {cls.__name__} has no port {port!r} (ports: {', '.join(ports)})")


def _open(sc: Scenario, key: str, spec: str, instance: str) -> FmuPlant:
    """An FMU instance for a scenario key; an FMU that cannot be instantiated names the key."""
    path = fmu_for(spec, sc.key(key))
    try:
        return FmuPlant(path, instance_name=instance)
    except FmuError as e:
        raise ScenarioError(f"{sc.key(key)}: {e}") from None


def _open_extras(sc: Scenario, check: bool) -> list:
    """The FMU nodes beyond the plant: [[fmus]] and, where a controller needs it, the estimator."""
    extras = []
    try:
        for i, f in enumerate(sc.fmus):
            key = f"fmus[{i}]"
            node_plant = _open(sc, f"{key}.fmu", f.fmu, f.name)
            extras.append(node_plant)
            if check:
                for part, table in (("inputs", f.inputs), ("outputs", f.outputs)):
                    for var in table:
                        v = node_plant.variables.get(var)
                        if v is None or v.type != "Real" or (part == "inputs" and v.causality != "input"):
                            what = "a Real input" if part == "inputs" else "a Real variable"
                            raise ScenarioError(f"{sc.key(join(f'{key}.{part}', var))}: expected {what} of "
                                                f"{node_plant.path.name}, got {var!r}")
                _check_start_values(sc, f"{key}.parameters", f.parameters, node_plant)
            extras[-1] = fmu_node(f.name, node_plant, f.inputs, f.outputs, f.parameters)
        if any(needs_estimator(sc, c) for c in sc.controllers):
            model = _open(sc, "controller.estimator", ESTIMATOR_FMU, "estimator")
            extras.append(model)
            values = estimator_start(sc)
            if check:
                own = {k: v for k, v in sc.controller_parameters.get("estimator", {}).items() if k != "mismatch"}
                _check_start_values(sc, "controller.estimator", own, model)
            port = {p: p for p in ESTIMATOR_PORTS} | sc.wiring.get("estimator", {})
            extras[-1] = fmu_node("estimator", model, {"i_sma3": port["i_sma3"]}, {"S_b": port["S_b_est"]}, values)
    except BaseException:
        _close(extras)
        raise
    return extras


def _close(extras):
    for x in extras:
        (x if isinstance(x, FmuPlant) else x.plant).close()


def _loop(sc, c, plant, cal, extras) -> CoSimulation:
    nodes = [x for x in extras if x.name != "estimator" or needs_estimator(sc, c)]
    try:
        return assemble(sc, c, plant, plant_start_values(sc, c, plant), cal, nodes)
    except WiringError as e:
        key = next((f"fmus[{i}]" for i, f in enumerate(sc.fmus) if f"FMU {f.name!r}" in str(e)), "wiring")
        raise ScenarioError(f"{sc.key(key)}: {e}") from None


def _budget(sc: Scenario, loops: list):
    signals = [len(cosim.signals) for cosim in loops]
    values = (sc.steps + 1) * sum(signals)
    if values > MAX_VALUES:
        raise ScenarioError(f"{sc.key('duration')}: expected at most {MAX_VALUES:.0e} recorded values, got "
                            f"{sc.steps + 1} samples x {'+'.join(map(str, signals))} signals = {values:.3g} "
                            f"(shorten the run or lengthen dt)")


def _listing(names, limit: int = 12) -> str:
    names = sorted(names)
    return ", ".join(names[:limit]) + (f", ... ({len(names)} in all)" if len(names) > limit else "") or "none"


def _check_sections(sc: Scenario):
    """A [controller.*] table for a block the loop does not have changes nothing: an error."""
    if "estimator" in sc.controller_parameters and not any(needs_estimator(sc, c) for c in sc.controllers):
        raise ScenarioError(f"{sc.key('controller.estimator')}: this loop has no estimator (only a controller that "
                            f"reads S_b_est, with open-loop or no stiffness control, has one): the table would change "
                            f"nothing")
    if sc.stiffness.kind != "closed_loop":
        for section in ("stiffness", "self_sensing"):
            if section in sc.controller_parameters:
                raise ScenarioError(f"{sc.key(f'controller.{section}')}: this loop has no {section} block (only "
                                    f"stiffness.kind = \"closed_loop\" has one; here it is {sc.stiffness.kind!r}): "
                                    f"the table would change nothing")


def _check_effect(sc: Scenario, i: int, controller: str, cosim: CoSimulation):
    """What the scenario wires must have an effect: every input of a [[fmus]] FMU reads a signal the
    loop produces, and every output of the controller drives an FMU input or a block (or is declared
    in its `diagnostics`, recorded only)."""
    name = loop.name_of(controller)
    produced = set(cosim.signals)
    nodes = {f.name: f for f in cosim.fmus}
    for j, f in enumerate(sc.fmus):
        for var, sig in f.inputs.items():
            if var not in nodes[f.name].inputs:
                raise ScenarioError(f"{sc.key(join(f'fmus[{j}].inputs', var))}: expected a signal the loop produces "
                                    f"(with {name}), got {sig!r}; signals: {_listing(produced)}")
    read = {sig for f in cosim.fmus for sig in f.inputs.values()} | {sig for b in cosim.blocks
                                                                     for sig in b.inputs.values()}
    ctrl = next(b for b in cosim.blocks if b.name == "controller")
    cls = loop.controller_class(sc, controller)
    diagnostics = loop.diagnostics(cls)
    for port, sig in ctrl.outputs.items():
        if sig not in read and port not in diagnostics:
            name = loop.origin(cls) if loop.is_file_spec(controller) else name
            inputs = [v for f in cosim.fmus if f.name == "plant" for v in f.plant.variables
                      if f.plant.variables[v].causality == "input"]
            raise ScenarioError(f"{sc.key(f'controllers[{i}]')}: {name}'s output {port!r} (signal {sig!r}) drives "
                                f"nothing: no FMU input or block reads it (the plant's inputs: {_listing(inputs)}); "
                                f"declare it in the class's diagnostics = (...) if it is only to be recorded")


def check(sc: Scenario) -> None:
    """Everything that can be checked before a run (see the module docstring)."""
    _check_reference(sc)
    _check_stiffness_reference(sc)
    _check_wiring_keys(sc)
    _check_sections(sc)
    with _open(sc, "plant.fmu", sc.plant.fmu, "plant") as plant:
        _check_plant(sc, plant)
        extras = _open_extras(sc, check=True)
        try:
            loops = []
            for i, c in enumerate(sc.controllers):
                loops.append(_loop(sc, c, plant, None, extras))
                _check_effect(sc, i, c, loops[-1])
            _budget(sc, loops)
        finally:
            _close(extras)


# ---- the run ---------------------------------------------------------------------------------

def _block_failure(sc: Scenario, controller: str, e: BlockFailure, spec: str | None = None) -> ScenarioError:
    """A block that failed at run time, as one line: a reference or S_d formula by its key and the
    time (the formula is evaluated again there for its own message), the controller by its file and
    class, any other block by name."""
    if e.block == "controller" and spec is not None:
        from smarobot.models.errors import describe

        who = loop.origin(loop.controller_class(sc, spec))
        return ScenarioError(f"{sc.key(f'the run with {controller}')}: controller {who}: its equations (update and "
                             f"output) at t = {e.t:g} s raised {describe(e.error)}")
    formulas = {"reference": [sc.reference.expr] if sc.reference.expr is not None else [],
                "stiffness_reference": [row[2] for row in sc.stiffness.segments]}
    for text in formulas.get(e.block, []):
        try:
            evaluate(text, [e.t])
        except ExpressionError as x:
            return ScenarioError(f"{sc.key(_formula_key(sc, x.text))}: {x}")
    return ScenarioError(f"{sc.key(f'the run with {controller}')}: {e}")


def _formula_key(sc: Scenario, text) -> str:
    if sc.reference.expr is not None and text == sc.reference.expr:
        return "reference.expr"
    for i, row in enumerate(sc.stiffness.segments):
        if row[2] == text:
            return f"stiffness.segments[{i}][2]"
    return "reference"


def _calibration(sc: Scenario, plant: FmuPlant) -> dict:
    base = plant_start_values(sc, sc.controllers[0], plant)
    return calibration(plant, {k: v for k, v in base.items() if k != "driver.mode"}, sc.stiffness.kind == "closed_loop")


def prepare(sc: Scenario) -> None:
    """Build (or find in build/) everything the scenario's runs share: its FMUs and the plant's
    calibration; a sweep does this once per plant configuration before its runs."""
    with _open(sc, "plant.fmu", sc.plant.fmu, "plant") as plant:
        _calibration(sc, plant)
    _close(_open_extras(sc, check=False))


def run_scenario(sc: Scenario, progress: bool = True) -> list:
    """Run every controller of the scenario, then each of its ablations (cosim/ablations.py) for
    every controller it applies to; return one Run each (write them with cosim.results)."""
    runs = _run_controllers(sc, progress)
    for a in sc.ablations:
        ablation = ABLATIONS[a]
        for c in sc.controllers:
            if applies(ablation, loop.reads_estimate(sc, c), sc.stiffness.kind == "closed_loop"):
                run, = _run_controllers(variant(sc, c, ablation), progress)
                runs.append(dataclasses.replace(run, controller=f"{run.controller}+{a}"))
    return runs


def _run_controllers(sc: Scenario, progress: bool) -> list:
    runs = []
    with _open(sc, "plant.fmu", sc.plant.fmu, "plant") as plant:
        plant_path = plant.path
        for r in sc.record:
            if r not in plant.vr:
                raise ScenarioError(f"{sc.key('record')}: expected variables of {plant.path.name}, got {r!r}")
        cal = _calibration(sc, plant)
        extras = _open_extras(sc, check=False)
        try:
            for c in sc.controllers:
                cosim = _loop(sc, c, plant, cal, extras)
                _budget(sc, [cosim])
                name = loop.name_of(c)
                try:
                    result = cosim.run(sc.duration, progress=progress)
                except FmuError as e:
                    raise FmuError(f"{sc.key(f'the run with {name}')}: {e}") from None
                except ExpressionError as e:
                    raise ScenarioError(f"{sc.key(_formula_key(sc, e.text))}: {e}") from None
                except BlockFailure as e:
                    raise _block_failure(sc, name, e, c) from None
                except loop.ControllerFailure as e:
                    raise ScenarioError(f"{sc.key(f'the run with {name}')}: {e}") from None
                try:
                    shown = loop.plot_scales(loop.controller_class(sc, c), sc.plant.parameters)
                except loop.ControllerFailure as e:
                    raise ScenarioError(f"{sc.key(f'the run with {name}')}: {e}") from None
                runs.append(Run(name, result, compute_metrics(sc, result, plant), plant_path, plant.md.guid, shown,
                                tie_bands(sc, result, plant)))
        finally:
            _close(extras)
    return runs
