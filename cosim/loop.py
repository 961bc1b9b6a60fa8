"""Controllers as the runner meets them: named by the registry or by a file, made into master
blocks, and what each declares it needs. The runner never branches on a controller's name.

A scenario names a position controller by its registry name (controllers/__init__.py REGISTRY) or
by "path/to/file.py:Class" (a relative path is taken from the scenario's folder). The class is

* a block of the block language (usually a SampledBlock): it runs natively through
  cosim/blocks.py, its `period` set to the scenario's dt; the scenario's [controller.NAME] table
  overrides its parameters (numbers; true/false for flags; lists for vector parameters); or
* a plain Python class with the step() protocol (controllers/base.py Controller): `inputs`,
  `outputs`, `reset()`, `step(t, u) -> dict`. A Controller dataclass is made as
  `cls(dt=dt).with_params(**table)`; any other class as `cls(**table)`, with `dt=dt` when its
  constructor takes a `dt`.

Either kind may declare, as class attributes (docs/develop.md, "Adding a controller"):

    calibrated = ("n1", ...)                  parameters the runner sets from its calibration of the
                                              plant (cosim/calibration.py: n1..m3 of Eq 14,
                                              z_heating, z_cooling of Eq 35)
    plant_settings = {"driver.mode": 1.0}     plant start values the controller needs
    plots = {"input": (signal, scale, label)} what the figure shows: "input" (the command, scaled
                                              to volts; default the first output) and "force"
                                              (optional); scale is a number or a function of the
                                              scenario's plant parameters

Inputs are wired by signal name: x_ref, x_ref_dot, x_ref_ddot (reference), x_meas (Eq 34 reader),
S_b_est (the stiffness estimate: the runner adds the estimator only for a controller that reads
it) and any plant output; the outputs go to the plant inputs of the same names (V_sma2, PWM_sma2).
"""

from __future__ import annotations

import inspect
from pathlib import Path

from smarobot.controllers import REGISTRY, Controller
from smarobot.models.block import Block
from smarobot.models.catalog import load_object
from smarobot.models.errors import ModelError, SmarobotError

from .blocks import BlockError, NativeBlock, with_params

PROTOCOL = ("inputs", "outputs", "reset", "step")
PLOT_PANELS = ("input", "force")


class LoopError(SmarobotError, ValueError):
    """A controller that cannot be found, made or put in the loop; the message says why."""


def is_file_spec(spec: str) -> bool:
    return ":" in spec


def name_of(spec: str) -> str:
    """The controller's name in results and in [controller.NAME]: the registry name, or the class name."""
    return spec.rpartition(":")[2] if is_file_spec(spec) else spec


def resolve(spec: str, base: Path | None = None) -> type:
    """The controller class named by `spec`; LoopError (one line) if there is none or it is no controller."""
    if not isinstance(spec, str):
        raise LoopError(f"expected a controller name or 'path/to/file.py:Class', got {spec!r}")
    if not is_file_spec(spec):
        if spec not in REGISTRY:
            raise LoopError(f"expected one of {', '.join(REGISTRY)} or a 'path/to/file.py:Class', got {spec!r}")
        return REGISTRY[spec]
    where = spec.rpartition(":")[0]
    if not where.endswith(".py"):
        raise LoopError(f"controller {spec!r}: expected 'path/to/file.py:Class' (a .py file, then ':' and the class)")
    try:
        cls = load_object(spec, "controller", base)
    except ModelError as e:
        raise LoopError(str(e)) from None
    check_class(cls, spec)
    return cls


def check_class(cls, spec: str) -> None:
    """A block class or a class with the step() protocol, whose declarations are well formed."""
    if not isinstance(cls, type):
        raise LoopError(f"controller {spec!r} is not a class (it is {type(cls).__name__})")
    if not issubclass(cls, Block):
        missing = [a for a in PROTOCOL if not hasattr(cls, a)]
        if missing:
            raise LoopError(f"controller {spec!r} is neither a block nor a class with the step() protocol: "
                            f"no {', '.join(missing)} (controllers/base.py Controller)")
        if not all(isinstance(n, str) for n in (*cls.inputs, *cls.outputs)) or not cls.outputs:
            raise LoopError(f"controller {spec!r}: inputs and outputs must be sequences of signal names, "
                            f"with at least one output")
    outputs = tuple(cls.outputs)
    for signal, scale, label in plots(cls).values():
        if signal not in outputs:
            raise LoopError(f"controller {spec!r}: plots names {signal!r}, which is not one of its outputs "
                            f"({', '.join(outputs)})")
    if not isinstance(plant_settings(cls), dict):
        raise LoopError(f"controller {spec!r}: plant_settings must be a dict of plant variable -> number")
    if not all(isinstance(n, str) for n in calibrated(cls)):
        raise LoopError(f"controller {spec!r}: calibrated must be a tuple of parameter names")


def calibrated(cls) -> tuple:
    return tuple(getattr(cls, "calibrated", ()))


def plant_settings(cls) -> dict:
    return getattr(cls, "plant_settings", {})


def plots(cls) -> dict:
    """{panel: (signal, scale, label)}; by default the first output is the input panel."""
    given = dict(getattr(cls, "plots", None) or {})
    if "input" not in given:
        first = tuple(cls.outputs)[0]
        given["input"] = (first, 1.0, first)
    bad = [k for k in given if k not in PLOT_PANELS]
    if bad:
        raise LoopError(f"{cls.__name__}.plots: unknown panel {bad[0]!r} (panels: {', '.join(PLOT_PANELS)})")
    for panel, entry in given.items():
        if not (isinstance(entry, tuple) and len(entry) == 3 and isinstance(entry[0], str)
                and (isinstance(entry[1], (int, float)) or callable(entry[1])) and isinstance(entry[2], str)):
            raise LoopError(f"{cls.__name__}.plots[{panel!r}]: expected (signal, scale, label) with a number or "
                            f"a function of the plant's parameters as the scale, got {entry!r}")
    return given


def make(cls, dt: float, values: dict, where: str):
    """A master block of `cls` at sample time dt with the parameters `values`."""
    try:
        if issubclass(cls, Block):
            timing = {"period": dt} if "period" in cls.params else {}
            return NativeBlock(with_params(cls, {**timing, **values}), dt)
        if issubclass(cls, Controller):
            return cls(dt=dt).with_params(**values)
        kwargs = dict(values)
        try:
            takes_dt = "dt" in inspect.signature(cls).parameters
        except (TypeError, ValueError):
            takes_dt = False
        if takes_dt:
            kwargs.setdefault("dt", dt)
        return cls(**kwargs)
    except (BlockError, SmarobotError) as e:
        raise LoopError(f"{where}: {e}") from None
    except TypeError as e:                   # a plain class that does not take these parameters
        raise LoopError(f"{where}: {cls.__name__}(...) rejected the parameters {sorted(values)}: {e}") from None


# --- the loop of a scenario ----------------------------------------------------------------------
ESTIMATE = "S_b_est"         # the input through which a controller reads the stiffness estimate


def controller_class(sc, spec: str) -> type:
    try:
        return resolve(spec, Path(sc.path).parent)
    except LoopError as e:
        raise _scenario_error(sc, f"controllers[{list(sc.controllers).index(spec)}]: {e}") from None


def reads_estimate(sc, spec: str) -> bool:
    """Does the controller read the stiffness estimate (so the runner must provide one)?"""
    return ESTIMATE in tuple(controller_class(sc, spec).inputs)


def _closed_loop(sc) -> bool:
    return sc.stiffness.kind == "closed_loop"


def plant_settings_for(sc, spec: str) -> dict:
    """The plant start values the loop's controllers declare (position and, in closed loop, stiffness):
    {variable: (value, the declaring class's name)}."""
    from smarobot.controllers import StiffnessSmcRbf

    classes = [controller_class(sc, spec)] + ([StiffnessSmcRbf] if _closed_loop(sc) else [])
    return {name: (value, cls.__name__) for cls in classes for name, value in plant_settings(cls).items()}


def _scenario_error(sc, message):
    from .scenario import ScenarioError

    return ScenarioError(f"{sc.key(message)}")


def make_for(sc, cls, key: str, auto: dict | None = None):
    """The master block of `cls` in scenario `sc`: `auto` values, then the [controller.KEY] table."""
    values = {**(auto or {}), **sc.controller_parameters.get(key, {})}
    try:
        return make(cls, sc.dt, values, f"controller.{key}")
    except LoopError as e:
        raise _scenario_error(sc, str(e)) from None


def _calibrated(sc, cls, cal: dict | None) -> dict:
    """The parameters `cls` takes from the runner's calibration (all of them, or a clear error)."""
    names = calibrated(cls)
    if cal is None:                           # checking only: the calibration has not run
        return {}
    missing = [n for n in names if n not in cal]
    if missing:
        raise _scenario_error(sc, f"{cls.__name__} declares calibrated {missing[0]!r}, which the calibration "
                                  f"does not provide (it provides {', '.join(k for k in cal if k != 'loop')})")
    return {n: cal[n] for n in names}


def position_controller(sc, spec: str, cal: dict | None = None):
    """The master block of the scenario's controller `spec`, calibrated and with its overrides."""
    cls = controller_class(sc, spec)
    return make_for(sc, cls, name_of(spec), _calibrated(sc, cls, cal))


def blocks(sc, spec: str, cal: dict | None, sensing: dict | None = None, sensing_wiring: dict | None = None) -> list:
    """The Python blocks of the loop around controller `spec`, as master BlockNodes: reference,
    reader, stiffness schedule or closed stiffness loop, and the controller. `sensing` are
    parameters of the self-sensing that the runner derives from the plant (its R3 filter),
    `sensing_wiring` its default wiring (the measured R3); the scenario's own tables win."""
    from smarobot.controllers import (FlexSensorReader, SelfSensingStiffness, StiffnessSmcRbf, on_off_stiffness,
                                      position_reference, stiffness_reference)

    from .master import block_node

    w = sc.wiring
    try:
        nodes = [block_node("reference", NativeBlock(position_reference(**sc.reference.parameters()), sc.dt),
                            w.get("reference")),
                 block_node("reader", make_for(sc, FlexSensorReader, "reader"), w.get("reader"))]
        ctrl = position_controller(sc, spec, cal)
        wiring = dict(w.get("controller", {}))
        if _closed_loop(sc):
            st = sc.stiffness
            nodes.append(block_node("stiffness_reference", NativeBlock(stiffness_reference(
                st.segments, st.initial), sc.dt), w.get("stiffness_reference")))
            auto = {**(sensing or {}), **_calibrated(sc, SelfSensingStiffness, cal)}
            nodes.append(block_node("self_sensing", make_for(sc, SelfSensingStiffness, "self_sensing", auto),
                                    {**(sensing_wiring or {}), **(w.get("self_sensing") or {})}))
            nodes.append(block_node("stiffness_controller", make_for(sc, StiffnessSmcRbf, "stiffness"),
                                    w.get("stiffness_controller")))
            if ESTIMATE in ctrl.inputs:
                wiring.setdefault(ESTIMATE, "S_a")
        else:
            nodes.append(block_node("schedule", NativeBlock(on_off_stiffness(sc.stiffness.pulses), sc.dt),
                                    w.get("schedule")))
    except SmarobotError as e:
        from .scenario import ScenarioError

        if isinstance(e, ScenarioError):
            raise
        raise _scenario_error(sc, str(e)) from None
    nodes.append(block_node("controller", ctrl, wiring))
    return nodes
