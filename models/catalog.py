"""Diagrams by name, so tools can say `smarobot export VanDerPol`.

A diagram is named by its catalog name, by "package.module:Class", or by
"path/to/file.py:Class" for a diagram that is not installed.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

from .block import ModelError
from .diagram import Diagram

CATALOG = {
    "SoftRobot": "smarobot.models.soft_robot:SoftRobot",
    "StiffnessModel": "smarobot.models.soft_robot:StiffnessModel",
    "FirstOrderLag": "smarobot.models.examples.first_order_lag:FirstOrderLag",
    "VanDerPol": "smarobot.models.examples.van_der_pol:VanDerPol",
    "BouncingBall": "smarobot.models.examples.bouncing_ball:BouncingBall",
    "Thermostat": "smarobot.models.examples.thermostat:Thermostat",
    "SampledPILoop": "smarobot.models.examples.sampled_pi:SampledPILoop",
}
DEFAULT = "SoftRobot"


def resolve(spec: str | None = None) -> Diagram:
    """The Diagram instance named by spec (default: DEFAULT)."""
    spec = spec or DEFAULT
    target = CATALOG.get(spec, spec)
    if ":" not in target:
        raise ModelError(f"unknown diagram {spec!r}: expected one of {', '.join(CATALOG)}, "
                         f"'package.module:Class' or 'file.py:Class'")
    obj = load_object(target, "diagram")
    where, _, attr = target.rpartition(":")
    if isinstance(obj, type) and issubclass(obj, Diagram):
        obj = obj()
    if not isinstance(obj, Diagram):
        raise ModelError(f"{where}:{attr} is not a Diagram (it is {type(obj).__name__})")
    return obj


def load_object(target: str, what: str, base: Path | None = None):
    """The object named by "package.module:Name" or "path/to/file.py:Name" (a relative path is
    taken from `base`, default the working directory). Loading a file runs it: user code, by design.
    Errors are one line naming the file or module and the name."""
    where, sep, attr = target.rpartition(":")
    if not sep or not where:
        raise ModelError(f"{what} {target!r}: expected 'package.module:Name' or 'path/to/file.py:Name'")
    if not attr.isidentifier():
        raise ModelError(f"{what} {target!r}: {attr!r} is not a Python name (letters, digits and '_')")
    if where.endswith(".py"):
        path = Path(where)
        if base is not None and not path.is_absolute():
            path = Path(base) / path
        if not path.is_file():
            raise ModelError(f"{what} file {str(path)!r} does not exist")
        mod_spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(mod_spec)
        try:
            mod_spec.loader.exec_module(module)
        except Exception as e:
            raise ModelError(f"{where}: cannot load: {type(e).__name__}: {e}") from None
    else:
        try:
            module = importlib.import_module(where)
        except ImportError as e:
            raise ModelError(f"cannot import module {where!r} for {what} {target!r}: {e}") from None
    obj = getattr(module, attr, None)
    if obj is None:
        raise ModelError(f"{where} has no {what} {attr!r}")
    return obj
