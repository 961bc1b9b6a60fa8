"""Diagrams by name, so tools can say `smarobot export VanDerPol`.

A diagram is named by its catalog name, by "package.module:Class", or by
"path/to/file.py:Class" for a diagram that is not installed. A block (a Block class, e.g. a
sampled controller) named the same way is exported alone: `block_diagram` wraps it into a
one-block Diagram whose inputs and outputs are the block's ports and whose parameters (a sampled
block's `period` among them) are the FMU's, named `<instance>.<parameter>`. The instance name is
the caller's (default "block"): the models know nothing of the loop above them, whose blocks and
node names are the controllers' (controllers/nodes.py, controllers/exportable.py).
"""

from __future__ import annotations

import importlib
import importlib.util
import warnings
from pathlib import Path

from .block import Block, ModelError
from .diagram import Diagram
from .errors import describe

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
BLOCK_EXPERIMENT = {"stop_time": 10.0}      # a block alone: its sample period is the default step


def block_diagram(block, name: str | None = None, instance: str = "block") -> Diagram:
    """A one-block Diagram of `block` (a Block class or instance): the block's inputs and outputs are
    the diagram's (same names), its parameters the FMU's (`instance.parameter`). The diagram is
    named after the class (the FMU's modelIdentifier); a sampled block's period is the default
    step size."""
    blk = block() if isinstance(block, type) else block
    if not isinstance(blk, Block):
        raise ModelError(f"expected a block (a smarobot.models Block), got {type(blk).__name__}")
    cls = type(blk)
    both = sorted(set(cls.inputs) & set(cls.outputs))
    if both:
        raise ModelError(f"block {cls.__name__}: {both[0]!r} is both an input and an output; a block exported "
                         f"alone needs distinct port names (they become the FMU's variables)")
    experiment = dict(BLOCK_EXPERIMENT)
    if "period" in cls.params:
        experiment["step_size"] = blk.param_value("period")
    doc = (cls.__doc__ or "").strip().splitlines()
    return Diagram(name=name or cls.__name__, blocks={instance: blk},
                   inputs={p: f"{instance}.{p}" for p in cls.inputs},
                   outputs={p: f"{instance}.{p}" for p in cls.outputs}, experiment=experiment,
                   description=f"{cls.__name__} alone: {' '.join(doc[0].split())}" if doc else f"{cls.__name__} alone")


def resolve(spec: str | None = None, instance=None) -> Diagram:
    """The Diagram instance named by spec (default: DEFAULT); a block is wrapped by block_diagram,
    its instance named `instance(block class)` (default: "block")."""
    spec = spec or DEFAULT
    target = CATALOG.get(spec, spec)
    if ":" not in target:
        raise ModelError(f"unknown diagram {spec!r}: expected one of {', '.join(CATALOG)}, "
                         f"'package.module:Class' or 'file.py:Class'")
    obj = load_object(target, "diagram")
    where, _, attr = target.rpartition(":")

    try:                                      # a file's class: making it runs the user's __init__
        if isinstance(obj, type) and issubclass(obj, Diagram):
            obj = obj()
        elif isinstance(obj, Block) or isinstance(obj, type) and issubclass(obj, Block):
            cls = obj if isinstance(obj, type) else type(obj)
            obj = block_diagram(obj, instance=instance(cls) if instance else "block")
    except (ModelError, KeyboardInterrupt):
        raise
    except BaseException as e:                # noqa: BLE001 - SystemExit too
        raise ModelError(f"{where}:{attr}: __init__ (making it) raised {_raised(e)}") from None
    if not isinstance(obj, Diagram):
        what = f"the class {obj.__name__}, of neither kind" if isinstance(obj, type) else type(obj).__name__
        raise ModelError(f"{where}:{attr} is not a Diagram or a Block (it is {what}): only the block language exports")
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
            with warnings.catch_warnings():      # the file's own warnings: not lines of smarobot's output
                warnings.simplefilter("ignore")
                mod_spec.loader.exec_module(module)
        except KeyboardInterrupt:
            raise
        except BaseException as e:          # noqa: BLE001 - the file's own code: SystemExit too
            raise ModelError(f"{where}: cannot load: importing the file (which runs its code, for {what} "
                             f"{attr}) raised {_raised(e)}") from None
    else:
        try:
            module = importlib.import_module(where)
        except KeyboardInterrupt:
            raise
        except BaseException as e:          # noqa: BLE001
            raise ModelError(f"cannot import module {where!r} for {what} {target!r}: {_raised(e)}") from None
    try:
        obj = getattr(module, attr, None)
    except KeyboardInterrupt:
        raise
    except BaseException as e:              # noqa: BLE001 - a module __getattr__
        raise ModelError(f"{where}: reading {attr} raised {_raised(e)}") from None
    if obj is None:
        raise ModelError(f"{where} has no {what} {attr!r}")
    return obj


def _raised(e: BaseException) -> str:

    return describe(e)
