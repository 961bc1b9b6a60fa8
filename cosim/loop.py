"""Controllers as the runner meets them: named by the registry or by a file, made into master
blocks, and what each declares it needs. The runner never branches on a controller's name; the
scenario's loop around a controller is cosim/spec.py's LoopSpec.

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
import math
import numbers
import warnings
import weakref
from collections.abc import Mapping
from pathlib import Path

from smarobot.controllers import REGISTRY, Controller
from smarobot.models.block import Block
from smarobot.models.catalog import load_object
from smarobot.models.errors import ModelError, SmarobotError, describe

from .blocks import BlockError, NativeBlock, with_params

PROTOCOL = ("inputs", "outputs", "reset", "step")
PLOT_PANELS = ("input", "force")


class LoopError(SmarobotError, ValueError):
    """A controller that cannot be found, made or put in the loop; the message says why."""


class ControllerFailure(SmarobotError):
    """A user's plain-Python controller that raised (SystemExit included) or returned something
    other than a finite number for each of its outputs; the message is one line naming the
    controller's file and class, the method and the simulated time."""


# The file each controller class was loaded from ("path/to/file.py:Class"), for messages.
_ORIGIN: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def origin(cls) -> str:
    """A controller class as a user named it: 'path/to/file.py:Class', else its class name."""
    try:
        return _ORIGIN.get(cls) or cls.__name__
    except TypeError:
        return repr(cls)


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
    key = _file_key(spec, base)
    if key is not None and key in _LOADED:       # the file ran once for this content: the same class
        return _LOADED[key]
    try:
        cls = load_object(spec, "controller", base)
    except ModelError as e:
        raise LoopError(str(e)) from None
    if isinstance(cls, type):
        try:
            _ORIGIN[cls] = spec
        except Exception:                    # noqa: BLE001 - a class that cannot be weakly referenced or hashed
            pass
    try:
        check_class(cls, spec)
    except (LoopError, KeyboardInterrupt):
        raise
    except BaseException as e:               # noqa: BLE001 - a declaration whose reading runs user code
        raise LoopError(f"controller {spec!r}: reading its declarations raised {describe(e)}") from None
    if key is not None:
        _LOADED[key] = cls
    return cls


_LOADED: dict = {}       # (file, its mtime and size, class name) -> class: a controller file runs once


def _file_key(spec: str, base) -> tuple | None:
    where, _, attr = spec.rpartition(":")
    path = Path(where)
    if base is not None and not path.is_absolute():
        path = Path(base) / path
    try:
        info = path.resolve().stat()
    except (OSError, RuntimeError, ValueError):
        return None
    return (str(path.resolve()), info.st_mtime_ns, info.st_size, info.st_ino, attr)


def _names(value) -> bool:
    """A tuple or list of signal names (a dict: its keys, as a block declares its ports)."""
    return isinstance(value, (tuple, list, dict)) and all(isinstance(n, str) and n for n in value)


def check_class(cls, spec: str) -> None:
    """A block class or a class with the step() protocol, whose declarations are well formed."""
    if not isinstance(cls, type):
        raise LoopError(f"controller {spec!r} is not a class (it is {type(cls).__name__})")
    if not issubclass(cls, Block):
        missing = [a for a in PROTOCOL if not hasattr(cls, a)]
        if missing:
            raise LoopError(f"controller {spec!r} is neither a block nor a class with the step() protocol: "
                            f"no {', '.join(missing)} (controllers/base.py Controller)")
        if not (_names(cls.inputs) and _names(cls.outputs)) or not cls.outputs:
            raise LoopError(f"controller {spec!r}: inputs and outputs must be tuples of signal names, "
                            f"with at least one output")
        both = sorted(set(cls.inputs) & set(cls.outputs))
        if both or len(set(cls.inputs)) != len(cls.inputs) or len(set(cls.outputs)) != len(cls.outputs):
            raise LoopError(f"controller {spec!r}: each port once (inputs and outputs are distinct signal names)")
        for method in ("reset", "step"):
            if not callable(getattr(cls, method)):
                raise LoopError(f"controller {spec!r}: {method} must be a method")
    outputs = tuple(cls.outputs)
    for signal, scale, label in plots(cls).values():
        if signal not in outputs:
            raise LoopError(f"controller {spec!r}: plots names {signal!r}, which is not one of its outputs "
                            f"({', '.join(outputs)})")
    settings = plant_settings(cls)
    if not isinstance(settings, dict) or not all(
            isinstance(k, str) and isinstance(v, numbers.Real) and not isinstance(v, bool) and _finite(v)
            for k, v in settings.items()):
        raise LoopError(f"controller {spec!r}: plant_settings must be a dict of plant variable -> finite number")
    try:
        names = calibrated(cls)
    except TypeError:
        names = (None,)
    if not all(isinstance(n, str) for n in names):
        raise LoopError(f"controller {spec!r}: calibrated must be a tuple of parameter names")
    try:
        recorded = diagnostics(cls)
    except TypeError:
        recorded = (None,)
    if not all(isinstance(n, str) and n in outputs for n in recorded):
        raise LoopError(f"controller {spec!r}: diagnostics must be a tuple of its outputs ({', '.join(outputs)})")


def _finite(v) -> bool:
    try:
        return math.isfinite(v)
    except (OverflowError, TypeError, ValueError):   # an integer beyond float
        return False


def calibrated(cls) -> tuple:
    return tuple(getattr(cls, "calibrated", ()))


def diagnostics(cls) -> tuple:
    """Outputs the controller declares as recorded only (no FMU input or block reads them)."""
    return tuple(getattr(cls, "diagnostics", ()))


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


def plot_scales(cls, parameters: dict) -> dict:
    """plots(cls) with each scale a number: a scale given as a function of the plant's parameters
    is called here, once (user code: what it raises or returns is one line naming it)."""
    out = {}
    for panel, (signal, scale, label) in plots(cls).items():
        if callable(scale):
            where = f"controller {origin(cls)}: plots[{panel!r}] scale"
            try:
                scale = scale(dict(parameters))
            except KeyboardInterrupt:
                raise
            except BaseException as e:       # noqa: BLE001 - user code
                raise ControllerFailure(f"{where} raised {describe(e)}") from None
            if isinstance(scale, bool) or not isinstance(scale, numbers.Real) or not _finite(scale):
                raise ControllerFailure(f"{where} returned {_short(scale)}; expected a finite number")
        out[panel] = (signal, float(scale), label)
    return out


def make(cls, dt: float, values: dict, where: str):
    """A master block of `cls` at sample time dt with the parameters `values`. A class that is not
    a block is user code: it is made here (its __init__, and reset() for a Controller), and runs
    behind Guarded, so whatever it raises or returns is one line naming it, the method and the time."""
    try:
        if issubclass(cls, Block):
            timing = {"period": dt} if "period" in cls.params else {}
            return NativeBlock(with_params(cls, {**timing, **values}), dt)
        if issubclass(cls, Controller):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                made = cls(dt=dt).with_params(**values)
            return Guarded(made, origin(cls))
        kwargs = dict(values)
        try:
            takes_dt = "dt" in inspect.signature(cls).parameters
        except (TypeError, ValueError):
            takes_dt = False
        if takes_dt:
            kwargs.setdefault("dt", dt)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                made = cls(**kwargs)
            return Guarded(made, origin(cls))
        except TypeError as e:               # a plain class that does not take these parameters
            raise LoopError(f"{where}: {cls.__name__}(...) rejected the parameters {sorted(values)}: "
                            f"{describe(e)}") from None
    except (BlockError, SmarobotError) as e:
        who = origin(cls)
        named = f"controller {who}: " if who != getattr(cls, "__name__", who) and who not in str(e) else ""
        raise LoopError(f"{where}: {named}{e}") from None
    except KeyboardInterrupt:
        raise
    except BaseException as e:               # noqa: BLE001 - the user's __init__ (or a block's)
        raise LoopError(f"{where}: controller {origin(cls)}: __init__ (making it, before the run, t = 0 s) "
                        f"raised {describe(e)}") from None


class Guarded:
    """A user's plain-Python controller behind the master's block protocol. Its reset() and step()
    are the user's code: anything they raise (SystemExit included) and any return that is not a
    mapping with a finite real number for each declared output becomes a ControllerFailure, one
    line naming the controller ('file.py:Class'), the method and the simulated time."""

    def __init__(self, inner, who: str):
        self.inner, self.who = inner, who
        try:
            inputs, outputs = getattr(inner, "inputs"), getattr(inner, "outputs")
            units = getattr(inner, "units", {})
            self._reset, self._step = inner.reset, inner.step
        except KeyboardInterrupt:
            raise
        except BaseException as e:           # noqa: BLE001
            raise ControllerFailure(f"controller {who}: reading its inputs and outputs raised {describe(e)}") from None
        if not (_names(inputs) and _names(outputs) and outputs):
            raise ControllerFailure(f"controller {who}: inputs and outputs must be tuples of signal names, with "
                                    f"at least one output (the instance has {_short(inputs)} and {_short(outputs)})")
        self.inputs, self.outputs = tuple(inputs), tuple(outputs)
        self.units = {k: v for k, v in units.items() if isinstance(k, str) and isinstance(v, str)} \
            if isinstance(units, dict) else {}

    def reset(self):
        try:
            with warnings.catch_warnings():      # a warning printed by user code would break the one line
                warnings.simplefilter("ignore")
                self._reset()
        except KeyboardInterrupt:
            raise
        except BaseException as e:           # noqa: BLE001 - user code
            raise ControllerFailure(f"controller {self.who}: reset (before the run, t = 0 s) raised "
                                    f"{describe(e)}") from None

    def step(self, t, u):
        try:
            with warnings.catch_warnings():      # an overflow warning: the non-finite value is refused below
                warnings.simplefilter("ignore")
                y = self._step(t, u)
        except KeyboardInterrupt:
            raise
        except BaseException as e:           # noqa: BLE001 - user code
            raise ControllerFailure(f"controller {self.who}: step at t = {t:g} s raised {describe(e)}") from None
        where = f"controller {self.who}: step at t = {t:g} s returned"
        if not isinstance(y, Mapping):
            raise ControllerFailure(f"{where} {_short(y)} ({type(y).__name__}); expected a dict of its outputs "
                                    f"({', '.join(self.outputs)}) -> finite numbers")
        out = {}
        try:
            for port in self.outputs:
                if port not in y:
                    raise ControllerFailure(f"{where} no value for its output {port!r} (it returned the keys "
                                            f"{_short(list(y))})")
                v = y[port]
                if type(v).__name__ == "ndarray" and getattr(v, "shape", None) == () and v.dtype.kind in "iuf":
                    v = v.item()                 # a NumPy 0-d array of a real number
                if isinstance(v, bool) or not isinstance(v, numbers.Real) or not _finite(v):
                    raise ControllerFailure(f"{where} {_short(v)} ({type(v).__name__}) for {port!r}; expected a "
                                            f"finite real number")
                out[port] = float(v)
        except (ControllerFailure, KeyboardInterrupt):
            raise
        except BaseException as e:           # noqa: BLE001 - a mapping or number whose methods raise
            raise ControllerFailure(f"{where} a value that cannot be read: {describe(e)}") from None
        return out

    def __repr__(self):
        return f"guarded({self.who})"


def _short(value, limit: int = 60) -> str:
    try:
        text = repr(value)
    except BaseException:                    # noqa: BLE001
        text = f"a {type(value).__name__}"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."
