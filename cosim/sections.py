"""The sections of a scenario file, each read and checked by one small function into a frozen
dataclass of cosim/checker.py; cosim/scenario.py puts them together."""

from __future__ import annotations

import json
import math
import re

from smarobot.controllers import REGISTRY, Controller, ControllerError
from smarobot.controllers.expressions import MAX_NODES, tree_size, with_derivatives
from smarobot.controllers.nodes import NODES
from smarobot.cosim import loop
from smarobot.cosim.spec import SECTIONS
from smarobot.models.block import Block
from smarobot.models.catalog import DEFAULT
from smarobot.models.errors import finite
from smarobot.models.overrides import BlockError, with_params

from .ablations import ABLATIONS
from .checker import (DIVIDES_RTOL, MAX_VALUES, METRIC_KINDS, PARAMETER_SCALE, REFERENCE_KEYS, REFERENCE_KINDS,
                      REFERENCE_ROWS, STIFFNESS_KEYS, STIFFNESS_KINDS, STIFFNESS_ROWS, ExtraFmu, Metric, Plant,
                      Reference, ScenarioError, Stiffness, join, show, shown)
from .gains import SETS, GainsError, free_gains, gain_set


def parse_delay(ck, delay, dt) -> float:
    """The command delay (docs/fmu.md "The loop's timing"): 0 <= delay <= dt."""
    delay = ck.number(delay, "delay")
    if not 0 <= delay <= dt:
        ck.fail("delay", f"a time in [0, dt = {dt:g}] s from the sample at t_k to the command reaching the plant", delay)
    return delay


def parse_timing(ck, duration, dt) -> tuple:
    duration = ck.number(duration, "duration", positive=True)
    dt = ck.number(dt, "dt", positive=True)
    if dt > duration:
        ck.fail("dt", f"a step not longer than the duration {duration:g} s", dt)
    steps = duration / dt
    if not math.isfinite(steps) or steps > MAX_VALUES:
        ck.fail("duration", f"at most {MAX_VALUES:.0e} steps of dt (the budget of recorded values), "
                            f"got duration/dt = {steps:.3g}")
    if abs(steps - round(steps)) > DIVIDES_RTOL * steps:
        ck.fail("dt", f"a step that divides the duration {duration:g} s (duration/dt = {steps:.6g} is not an "
                      f"integer; the run would not end at {duration:g} s)", dt)
    return duration, dt


def check_budget(ck, duration, dt, controllers, signals):
    values = (round(duration / dt) + 1) * signals * controllers
    if values > MAX_VALUES:
        ck.fail("duration", f"samples x signals x controllers = {round(duration / dt) + 1} x {signals} x "
                            f"{controllers} = {values:.3g} recorded values at most {MAX_VALUES:.0e} "
                            f"(shorten the run or lengthen dt)")


def parse_seed(ck, seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 53:
        ck.fail("seed", "a non-negative integer below 2^53 (a double holds it exactly)", seed)
    return seed


def parse_controllers(ck, controllers) -> tuple:
    """The controllers (registry names or 'path/to/file.py:Class', cosim/loop.py) and {name: class}."""
    if not isinstance(controllers, list) or not controllers:
        ck.fail("controllers", f"a non-empty list of {', '.join(REGISTRY)} or 'path/to/file.py:Class'", controllers)
    classes = {}
    for i, c in enumerate(controllers):
        ck.string(c, f"controllers[{i}]", line=True)
        try:
            cls = loop.resolve(c, ck.path.parent)
        except loop.LoopError as e:
            raise ScenarioError(f"{show(ck.path)}: controllers[{i}]: {e}") from None
        name = loop.name_of(c)
        if name in classes or name in SECTIONS:
            ck.fail(f"controllers[{i}]", "each controller once, by a name no other controller or [controller] "
                                         "section has (its results would overwrite each other)", c)
        classes[name] = cls
    return tuple(controllers), classes


def parse_plant(ck, plant) -> Plant:
    ck.table(plant, "plant", ("fmu", "parameters"))
    return Plant(ck.string(plant.get("fmu", DEFAULT), "plant.fmu", line=True),
                 ck.numbers(plant.get("parameters", {}), "plant.parameters"))


def parse_reference(ck, ref, duration, dt) -> Reference:
    ck.table(ref, "reference", required=("kind",))
    kind = ck.string(ref["kind"], "reference.kind", REFERENCE_KINDS)
    ck.table(ref, "reference", ("kind",) + REFERENCE_KEYS[kind])
    values = {k: ck.number(ref[k], f"reference.{k}") for k in ("at", "value", "initial", "start") if k in ref}
    for k in ("at", "start"):
        if k in values and not 0 <= values[k] <= duration:
            ck.fail(f"reference.{k}", f"a time inside the run [0, {duration:g}] s", ref[k])
    segments = ()
    if kind in REFERENCE_ROWS:
        segments = ck.rows(ref.get("segments"), "reference.segments", REFERENCE_ROWS[kind])
    if kind == "sine":
        for i, row in enumerate(segments):
            if not 0 <= row[4] <= 0.5 / dt:
                ck.fail(f"reference.segments[{i}][4]", f"a frequency in [0, {0.5 / dt:g}] Hz (the Nyquist "
                                                       f"frequency of dt = {dt:g} s)", row[4])
    expr = ck.expression(ref.get("expr"), "reference.expr", derivatives=2) if kind == "expr" else None
    return Reference(kind=kind, segments=segments, expr=expr, **values)


def parse_stiffness(ck, st) -> Stiffness:
    ck.table(st, "stiffness", required=("kind",))
    kind = ck.string(st["kind"], "stiffness.kind", STIFFNESS_KINDS)
    ck.table(st, "stiffness", ("kind",) + STIFFNESS_KEYS[kind])
    rows = ()
    if kind in STIFFNESS_ROWS:
        part = STIFFNESS_KEYS[kind][0]
        rows = ck.rows(st.get(part), f"stiffness.{part}", STIFFNESS_ROWS[kind], {"expr": "expr"})
    if kind == "closed_loop":                 # the S_d formulas compile into one block: their nodes together
        nodes = sum(tree_size(with_derivatives(row[2])[0]) for row in rows)
        if nodes > MAX_NODES:
            ck.fail("stiffness.segments", f"formulas of at most {MAX_NODES} nodes together (they compile into one "
                                          f"block), got {nodes}")
    initial = ck.number(st["initial"], "stiffness.initial", positive=True) if "initial" in st else None
    return Stiffness(kind, pulses=rows if kind == "open_loop" else (),
                     segments=rows if kind == "closed_loop" else (), initial=initial)


def gain_set_table(ck, key, cls, values: dict, dt: float) -> dict:
    """A [controller.NAME] table with its `gains` key (a gain set, cosim/gains.py) replaced by the
    set's values at dt; the table's own parameters win over the set."""
    which = values["gains"]
    where = join(key, "gains")
    if not (isinstance(cls, type) and issubclass(cls, Block) and free_gains(cls)):
        ck.fail(where, "no gains key here: only a position controller that declares free gains has gain sets")
    if not isinstance(which, str) or not (which in SETS or which.endswith(".toml")):
        ck.fail(where, f"one of {', '.join(map(json.dumps, SETS))} or a gains file \"path/to/file.toml\"", which)
    try:
        chosen = gain_set(cls, which, dt, ck.path.parent)
    except GainsError as e:
        raise ScenarioError(f"{show(ck.path)}: {where}: {e}") from None
    return {**chosen, **{k: v for k, v in values.items() if k != "gains"}}


def parse_controller_parameters(ck, sections, classes: dict, dt: float) -> dict:
    known = {**classes, **SECTIONS}
    ck.table(sections, "controller", tuple(known))
    out = {}
    for name, values in sections.items():
        key = f"controller.{name}"
        cls = known[name]
        ck.table(values, key)
        if "gains" in values:
            values = gain_set_table(ck, key, cls, values, dt)
        if cls is None:                          # FMU start values, checked against the FMU by check()
            out[name] = ck.numbers(values, key)
            continue
        if isinstance(cls, type) and issubclass(cls, Block):
            for p, v in values.items():
                if p == "dt":
                    ck.fail(join(key, p), "no dt in a controller section (the sample time is the scenario's dt)")
                defaults = [d.value for n, d in cls.params.items() if n == p or (
                    n.rpartition("_")[0] == p and n.rpartition("_")[2].isdigit())]
                if defaults:
                    check_parameter_scale(ck, join(key, p), v, tuple(defaults) if len(defaults) > 1 else defaults[0])
            try:
                with_params(cls, values)
            except BlockError as e:
                raise ScenarioError(f"{show(ck.path)}: {key}: {e}") from None
        elif issubclass(cls, Controller):        # a plain-Python controller with checked parameters
            default = cls()
            for p, v in values.items():
                if p == "dt":
                    ck.fail(join(key, p), "no dt in a controller section (the sample time is the scenario's dt)")
                if p in cls.parameter_names():
                    check_parameter_scale(ck, join(key, p), v, getattr(default, p))
            try:
                default.with_params(**values)
            except ControllerError as e:
                raise ScenarioError(f"{show(ck.path)}: {key}: {e}") from None
        out[name] = dict(values)                 # any other class: checked when it is made (cosim/loop.py)
    return out


def flat(value):
    if isinstance(value, (list, tuple)):
        for v in value:
            yield from flat(v)
    else:
        yield value


def check_parameter_scale(ck, key, value, default):
    """A numeric override within PARAMETER_SCALE times the default's magnitude (at least 1)."""
    if isinstance(default, bool) or not isinstance(default, (int, float, tuple)):
        return
    defaults = [d for d in flat(default) if isinstance(d, (int, float)) and not isinstance(d, bool)]
    if not defaults or any(not finite(d) for d in defaults):
        return                                   # an unbounded default (a limit of inf): any number
    bound = PARAMETER_SCALE * max(1.0, *(abs(d) for d in defaults))
    for v in flat(value):
        if isinstance(v, (int, float)) and not isinstance(v, bool) and not (finite(v) and abs(v) <= bound):
            ck.fail(key, f"a finite number with magnitude at most {bound:g} ({PARAMETER_SCALE:g} times the "
                         f"default {shown(default, 30)})", v)


def parse_metrics(ck, metrics, duration, dt, stiffness, controllers) -> tuple:
    out, names = [], {}
    for i, m in enumerate(ck.array(metrics, "metrics")):
        key = f"metrics[{i}]"
        ck.table(m, key, ("kind", "window", "name", "paper", "tolerance"), required=("kind", "window"))
        kind = ck.string(m["kind"], f"{key}.kind", METRIC_KINDS)
        if kind == "stiffness_error" and stiffness.kind != "closed_loop":
            ck.fail(f"{key}.kind", "stiffness_error only with stiffness.kind = \"closed_loop\" (it compares "
                                   "S_b with S_d)", kind)
        window = ck.window(m["window"], f"{key}.window", duration, dt)
        paper = ck.table(m.get("paper", {}), f"{key}.paper", controllers)
        for c, v in paper.items():
            if kind == "max_min_error":
                if not (isinstance(v, list) and len(v) == 2):
                    ck.fail(f"{key}.paper.{c}", "[max, min] in mm", v)
                paper[c] = [ck.number(x, f"{key}.paper.{c}[{j}]") for j, x in enumerate(v)]
            else:
                paper[c] = ck.number(v, f"{key}.paper.{c}")
        name = ck.string(m.get("name") or f"{kind} {window[0]:g}-{window[1]:g} s", f"{key}.name", line=True)
        if name in names:
            ck.fail(f"{key}.name", f"a name no other metric has (metrics[{names[name]}] has it)", name)
        names[name] = i
        tolerance = ck.number(m.get("tolerance", 1.0), f"{key}.tolerance", positive=True)
        out.append(Metric(kind, window, name, dict(paper), tolerance))
    return tuple(out)


def parse_fmus(ck, fmus) -> tuple:
    out = []
    for i, f in enumerate(ck.array(fmus, "fmus")):
        key = f"fmus[{i}]"
        ck.table(f, key, ("name", "fmu", "inputs", "outputs", "parameters"), required=("name", "fmu"))
        name = ck.string(f["name"], f"{key}.name", line=True)
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name) or name in ("plant", "estimator"):
            ck.fail(f"{key}.name", "an identifier other than plant and estimator", name)
        if name in [x.name for x in out]:
            ck.fail(f"{key}.name", "a name no other FMU of the loop has", name)
        out.append(ExtraFmu(name, ck.string(f["fmu"], f"{key}.fmu", line=True),
                            ck.signals(f.get("inputs", {}), f"{key}.inputs"),
                            ck.signals(f.get("outputs", {}), f"{key}.outputs"),
                            ck.numbers(f.get("parameters", {}), f"{key}.parameters")))
    return tuple(out)


def parse_wiring(ck, wiring) -> dict:
    out = {}
    for k, sig in ck.table(wiring, "wiring").items():
        block, _, port = k.partition(".")
        if block not in NODES or not port:
            ck.fail(join("wiring", k), f"a key 'block.port' with block one of {', '.join(NODES)}")
        out.setdefault(block, {})[port] = ck.string(sig, join("wiring", k), line=True)
    return out


def parse_ablations(ck, names) -> tuple:

    for i, a in enumerate(ck.array(names, "ablations", f"a list of ablation names ({', '.join(ABLATIONS)})")):
        ck.string(a, f"ablations[{i}]", tuple(ABLATIONS))
        if a in names[:i]:
            ck.fail(f"ablations[{i}]", "each ablation once", a)
    return tuple(names)


def parse_record(ck, record) -> tuple:
    for i, r in enumerate(ck.array(record, "record", "a list of plant variable names")):
        ck.string(r, f"record[{i}]", line=True)
        if r in record[:i]:
            ck.fail(f"record[{i}]", "each variable once", r)
    return tuple(record)

