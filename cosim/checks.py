"""Everything that can be checked before a run: the FMUs' declared variables and ranges, the
reference on the whole time grid, the wiring and the memory budget. `check` opens the scenario's
FMUs and assembles every loop once without running it (cosim/assembly.py Loops); given the Loops
a run will use, it checks those, so a `smarobot run` opens and assembles each once."""

from __future__ import annotations

import math

from smarobot.controllers.expressions import ExpressionError, evaluate

from . import loop
from .assembly import Loops, open_loops, reader
from .master import CoSimulation
from .metrics import EQ10_VARIABLES
from .plant import FmuPlant
from .scenario import MAX_VALUES, Scenario, ScenarioError, join
from .spec import CONTROLLER, ESTIMATOR, ESTIMATOR_PORTS, SECTIONS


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
    block = reader(sc)
    v_min, v_max = block.params["V_min"], block.params["V_max"]
    try:
        ends = [block.step(0.0, {"V_sensor": v})["x_meas"] for v in (v_min, v_max)]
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
    block = sc.loops[0].node("reference").block                 # the block's defaults filled in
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
    for ls in sc.loops:
        blocks |= ls.blocks
    for block, ports in sc.wiring.items():
        for port in ports:
            where = sc.key(join("wiring", f"{block}.{port}"))
            if block == ESTIMATOR:
                if not any(ls.estimator for ls in sc.loops):
                    raise ScenarioError(f"{where}: this loop has no estimator (only a controller that reads "
                                        f"S_b_est, with open-loop or no stiffness control, has one)")
                if port not in ESTIMATOR_PORTS:
                    raise ScenarioError(f"{where}: the estimator has no port {port!r} (ports: "
                                        f"{', '.join(ESTIMATOR_PORTS)})")
                continue
            if block not in blocks:
                raise ScenarioError(f"{where}: this loop has no {block} block (stiffness.kind = "
                                    f"{sc.stiffness.kind!r}; blocks: {', '.join(blocks)})")
            classes = [ls.cls for ls in sc.loops] if block == CONTROLLER else [blocks[block]]
            for cls in classes:
                ports = tuple(cls.inputs) + tuple(cls.outputs)
                if port not in ports:
                    raise ScenarioError(f"{where}: {cls.__name__} has no port {port!r} (ports: {', '.join(ports)})")


def _check_extras(sc: Scenario, loops: Loops):
    """The [[fmus]] start values in range (their variables: cosim/assembly.py open_extras)."""
    for i, (f, node) in enumerate(zip(sc.fmus, loops.extras)):
        _check_start_values(sc, f"fmus[{i}].parameters", f.parameters, node.plant)
    estimator = next((x for x in loops.extras if x.name == ESTIMATOR), None)
    if estimator is not None:
        own = {k: v for k, v in sc.controller_parameters.get(ESTIMATOR, {}).items() if k != "mismatch"}
        _check_start_values(sc, "controller.estimator", own, estimator.plant)


def budget(sc: Scenario, loops: list):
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
    if ESTIMATOR in sc.controller_parameters and not any(ls.estimator for ls in sc.loops):
        raise ScenarioError(f"{sc.key('controller.estimator')}: this loop has no estimator (only a controller that "
                            f"reads S_b_est, with open-loop or no stiffness control, has one): the table would change "
                            f"nothing")
    for section in SECTIONS:
        if section != ESTIMATOR and section in sc.controller_parameters and \
                not any(ls.node(section) for ls in sc.loops):
            raise ScenarioError(f"{sc.key(f'controller.{section}')}: this loop has no {section} block (only "
                                f"stiffness.kind = \"closed_loop\" has one; here it is {sc.stiffness.kind!r}): "
                                f"the table would change nothing")


def _check_effect(sc: Scenario, i: int, cosim: CoSimulation):
    """What the scenario wires must have an effect: every input of a [[fmus]] FMU reads a signal the
    loop produces, and every output of the controller drives an FMU input or a block (or is declared
    in its `diagnostics`, recorded only)."""
    ls = sc.loops[i]
    name = ls.name
    produced = set(cosim.signals)
    nodes = {f.name: f for f in cosim.fmus}
    for j, f in enumerate(sc.fmus):
        for var, sig in f.inputs.items():
            if var not in nodes[f.name].inputs:
                raise ScenarioError(f"{sc.key(join(f'fmus[{j}].inputs', var))}: expected a signal the loop produces "
                                    f"(with {name}), got {sig!r}; signals: {_listing(produced)}")
    read = {sig for f in cosim.fmus for sig in f.inputs.values()} | {sig for b in cosim.blocks
                                                                     for sig in b.inputs.values()}
    ctrl = next(b for b in cosim.blocks if b.name == CONTROLLER)
    diagnostics = loop.diagnostics(ls.cls)
    for port, sig in ctrl.outputs.items():
        if sig not in read and port not in diagnostics:
            name = ls.origin
            inputs = [v for f in cosim.fmus if f.name == "plant" for v in f.plant.variables
                      if f.plant.variables[v].causality == "input"]
            raise ScenarioError(f"{sc.key(f'controllers[{i}]')}: {name}'s output {port!r} (signal {sig!r}) drives "
                                f"nothing: no FMU input or block reads it (the plant's inputs: {_listing(inputs)}); "
                                f"declare it in the class's diagnostics = (...) if it is only to be recorded")


def check_data(sc: Scenario) -> None:
    """What can be checked without the FMUs: the reference and S_d formulas, the wiring keys, the tables."""
    _check_reference(sc)
    _check_stiffness_reference(sc)
    _check_wiring_keys(sc)
    _check_sections(sc)


def check(sc: Scenario, loops: Loops | None = None) -> None:
    """Everything that can be checked before a run (see the module docstring); `loops`: the
    scenario's opened Loops a run will use (default: opened here, uncalibrated, and closed)."""
    check_data(sc)
    if loops is None:
        with open_loops(sc, calibrated=False) as own:
            return _check_loops(sc, own)
    _check_loops(sc, loops)


def _check_loops(sc: Scenario, loops: Loops) -> None:
    _check_plant(sc, loops.plant)
    _check_extras(sc, loops)
    assembled = []
    for i, ls in enumerate(sc.loops):
        assembled.append(loops.loop(ls.controller))
        _check_effect(sc, i, assembled[-1])
    budget(sc, assembled)
