"""A scenario's loops run as their whole-loop FMUs (cosim/loop_fmu.py) for the studies: the same
`Run` as cosim/runner.py's master (the signals under the same names and units, the metrics and
tie bands from cosim/metrics.py with the loop FMU as the plant they read parameters from), at
the loop FMU's speed.

    runs = run_scenario_fast(sc)       # each loop as its FMU; the master where it cannot be one

Compiling a loop FMU costs seconds (SymPy, then cc), so one FMU is compiled per loop *structure*
(`structure_key`: the translated diagram's blocks, their classes and declarations, connections,
outputs and recorded variables; not the values) into build/loops/, and every configuration sets
its values as start values at instantiation (`start_values`: every parameter, state and memory
start of the translated diagram, and the solver.* values). A process keeps one instance per
structure and resets it between runs.

What the key leaves out, and why:
* the parameter values, which no block of the block language reads as a Python number (its
  equations see them as symbols). `value_shaped` checks that per class, once per process: a class
  whose equations change when its values do has its values in the key;
* the diagram's experiment (duration and dt): only the FMU's DefaultExperiment, advice to an
  importer that this runner, stepping on the scenario's dt itself, does not read;
* the numbers of an `expr` reference's formula (Fig. 10's offset and amplitude are drawn per
  configuration): the formula's numbers become parameters of the block (`lift_numbers`), so its
  shape is the structure and its numbers are values.

Loops that cannot be one FMU ([[fmus]] nodes, plain-Python controllers, a plant that is not a
catalog diagram: cosim.loop_fmu.LoopFmuError) run on the Python master, without an error; so do
ablations (cosim/ablations.py), each a variant scenario run once.
"""

from __future__ import annotations

import atexit
import dataclasses
import functools
import hashlib
import inspect
from pathlib import Path

import numpy as np
import sympy as sp

import smarobot.controllers as controllers_pkg
import smarobot.fmu as fmu_pkg
import smarobot.models as models_pkg
from smarobot.common.files import locked
from smarobot.common.progress import Progress
from smarobot.controllers.expressions import T, with_derivatives
from smarobot.controllers.references import POSITION_OUTPUTS
from smarobot.fmu.build import build_fmu
from smarobot.models.block import Block, ModelError, Param
from smarobot.models.diagram import block_equations

from .assembly import Loops, open_loops
from .cache import BUILD
from .checks import budget
from .loop_fmu import LoopFmuError, translate
from .master import Result
from .plant import FmuError, FmuPlant
from .runner import Run, ablation_runs, finished, run_scenario
from .scenario import Scenario

LOOP_BUILD = "loops"          # build/loops/<model>-<key>.fmu
_instances: dict = {}         # structure key -> FmuPlant: one per structure in this process


# --- the structure of a loop and its values ----------------------------------------------------
def _sources_mtime() -> float:
    """The newest source a loop FMU is generated from: the block language, the exporter, the
    controllers and the translation."""
    roots = [Path(p.__file__).parent for p in (models_pkg, fmu_pkg, controllers_pkg)]
    files = [f for r in roots for f in r.rglob("*") if f.suffix in (".py", ".c", ".h", ".j2")]
    files += [Path(__file__).with_name("loop_fmu.py"), Path(__file__)]
    return max(f.stat().st_mtime for f in files)


def _class_key(cls: type) -> list:
    """A block class as the generated C sees it: its name chain, declarations and the data a
    generated class is made from (a reference's formulas); a class from a user's file adds the
    file's contents (it is not among the sources _sources_mtime watches)."""
    chain = [f"{c.__module__}.{c.__qualname__}" for c in cls.__mro__ if issubclass(c, Block)]
    decl = [repr(getattr(cls, g)) for g in ("params", "inputs", "outputs", "states", "memories")]
    data = [repr(v) for v in (getattr(cls, a, None) for a in ("formula", "formulas", "lifted_shape"))
            if isinstance(v, (str, tuple))]
    own = []
    if not cls.__module__.startswith("smarobot."):
        try:
            own.append(hashlib.sha256(Path(inspect.getsourcefile(cls)).read_bytes()).hexdigest())
        except (OSError, TypeError):
            own.append(repr(id(cls)))           # no file to read: this process's class only
    return chain + decl + data + own


def _moved(decl: Param) -> float:
    """Another valid value of a parameter (inside its bounds)."""
    for v in (decl.value * 1.25 + 0.5, decl.value * 0.8 - 0.5):
        v = min(max(v, decl.min if decl.min is not None else v), decl.max if decl.max is not None else v)
        if v != decl.value:
            return v
    return decl.value


def _equations(blk: Block) -> tuple:
    """A block's equations, compared structurally (==; srepr would take seconds on the plant's)."""
    eq = block_equations(blk)
    return eq["deriv"], eq["out"], eq["events"], eq["sample"]


@functools.lru_cache(maxsize=None)
def value_shaped(cls: type) -> bool:
    """Whether the equations of `cls` change with its parameter values (a block that reads a value
    as a Python number shapes its equations at generation time): its equations with the declared
    values against those with every value moved. A class that cannot be made so counts as shaped."""
    if not cls.params:
        return False
    try:
        return _equations(cls()) != _equations(cls(**{k: _moved(d) for k, d in cls.params.items()}))
    except (ModelError, ValueError, TypeError, ArithmeticError):
        return True


def structure_key(ld) -> str:
    """The hash of a translated loop's structure (see the module docstring)."""
    d = ld.diagram
    blocks = []
    for name in sorted(d.blocks):
        blk = d.blocks[name]
        values = sorted(blk.param_values.items()) if value_shaped(type(blk)) else []
        blocks.append([name, _class_key(type(blk)), values])
    parts = [d.name, blocks, sorted(map(list, d.connections)), sorted(d.outputs.items()), list(ld.outputs),
             list(ld.variables), sorted(ld.start)]
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:20]


def start_values(ld) -> dict:
    """A configuration's values for its loop FMU: every parameter, state and memory start value of
    the translated diagram under its FMU name, and the solver.* values."""
    start = dict(ld.start)
    for name, blk in ld.diagram.blocks.items():
        start.update({f"{name}.{k}": blk.param_value(k) for k in blk.params})
        start.update({f"{name}.{k}": blk.start_value(k) for k in (*blk.states, *blk.memories)})
    return start


# --- an expr reference's numbers as parameters -------------------------------------------------
def _liftable(expr) -> list:
    """The numbers of a formula that become parameters: not 0 or +-1, not an exponent."""
    exponents = {p.exp for p in expr.atoms(sp.Pow)}
    return sorted({a for a in expr.atoms(sp.Number) if abs(a) != 1 and a != 0 and a not in exponents},
                  key=sp.default_sort_key)


@functools.lru_cache(maxsize=None)
def _lifted_class(shape: str, n: int, base: sp.Expr) -> type:
    """An expr reference whose formula `base` (`shape` its srepr: the numbers replaced by c_0 ..
    c_n-1) reads its numbers as parameters; its derivatives taken in them."""
    c = sp.symbols(f"c_0:{n}", real=True) if n else ()
    exprs = [base]
    for _ in range(2):
        d = sp.diff(exprs[-1], T).replace(sp.DiracDelta, lambda *a: sp.S.Zero)
        exprs.append(d.replace(sp.Heaviside, lambda x, *rest: sp.Piecewise((1, x > 0), (0, True))))

    class LiftedExprReference(Block):
        __doc__ = "x_d = a formula in t whose numbers are the parameters c_i, from `start_time` on; `initial` before."
        params = {"start_time": Param(0.0, "s", "time from which the formula applies (the scenario's start)"),
                  "initial": Param(0.0, "mm", "x_d before start", tunable=True),
                  **{f"c_{i}": Param(0.0, "1", f"the formula's number {i}") for i in range(n)}}
        outputs = POSITION_OUTPUTS

        def output(self, t, x, u, p):
            subs = {T: t, **{c[i]: getattr(p, f"c_{i}") for i in range(n)}}
            return {name: sp.Piecewise((p.initial if j == 0 else 0, t < p.start_time), (exprs[j].xreplace(subs),
                                                                                          True))
                    for j, name in enumerate(POSITION_OUTPUTS)}

    LiftedExprReference.lifted_shape = shape
    return LiftedExprReference


def lift_numbers(blk: Block) -> Block:
    """An expr reference (controllers/references.py) as the same formula with its numbers as
    parameters; any other block as it is."""
    formula = getattr(type(blk), "formula", None)
    if not isinstance(formula, str) or set(type(blk).params) != {"start_time", "initial"}:
        return blk

    expr = with_derivatives(formula)[0]
    numbers = _liftable(expr)
    c = sp.symbols(f"c_0:{len(numbers)}", real=True) if numbers else ()
    base = expr.xreplace(dict(zip(numbers, c)))
    cls = _lifted_class(sp.srepr(base), len(numbers), base)
    return cls(**blk.param_values, **{f"c_{i}": float(v) for i, v in enumerate(numbers)})


def lifted(ld):
    """The translated loop with its expr references' numbers as parameters (lift_numbers)."""
    blocks = {name: lift_numbers(blk) for name, blk in ld.diagram.blocks.items()}
    if all(blocks[n] is ld.diagram.blocks[n] for n in blocks):
        return ld
    d = ld.diagram
    diagram = type(d)(name=d.name, blocks=blocks, connections=d.connections, outputs=d.outputs,
                      experiment=d.experiment, description=d.description)
    return dataclasses.replace(ld, diagram=diagram)


# --- the compiled FMU, one per structure -----------------------------------------------------------
def loop_fmu_path(ld, key: str) -> Path:

    return BUILD / LOOP_BUILD / f"{ld.diagram.name}-{key}.fmu"


def build(ld, key: str | None = None) -> Path:
    """The loop FMU of this structure: compiled into build/loops/ unless there (and newer than its
    sources); one process compiles, the others wait for it and use it."""
    path = loop_fmu_path(ld, key or structure_key(ld))
    sources = _sources_mtime()

    def stale():
        return not path.exists() or path.stat().st_mtime < sources
    if stale():
        with locked(path):
            if stale():
                build_fmu(ld.diagram.compile(), path)
    return path


def instance(ld, key: str) -> FmuPlant:
    """This process's instance of the structure's loop FMU (built if needed)."""
    fmu = _instances.get(key)
    if fmu is None:
        fmu = _instances[key] = FmuPlant(build(ld, key), instance_name="loop")
    return fmu


@atexit.register
def close_instances():
    """Close this process's loop FMU instances (their unpacked folders are removed)."""
    while _instances:
        _instances.popitem()[1].close()


# --- the runs --------------------------------------------------------------------------------------
def translated(sc: Scenario, controller: str, loops: Loops):
    """(the lifted LoopDiagram, its structure key) of a controller's calibrated loop, or LoopFmuError."""
    if sc.fmus:
        raise LoopFmuError(f"{sc.key('fmus')}: an [[fmus]] node is an FMU, not a diagram")
    ld = lifted(translate(sc, controller, loops.ready(controller)))
    return ld, structure_key(ld)


def run_loop(sc: Scenario, ls, loops: Loops, progress: bool = False) -> Run:
    """One controller's loop run as its loop FMU (the master's Run); the master where it cannot be one."""
    cosim = loops.ready(ls.controller)
    try:
        ld, key = translated(sc, ls.controller, loops)
    except LoopFmuError:
        return run_scenario(sc.replace(controllers=(ls.controller,), ablations=()), progress, loops)[0]
    budget(sc, [cosim])
    missing = [s for s in cosim.signals if s not in ld.outputs and s not in ld.variables]
    if missing:                      # translate() makes every recorded signal an output or a variable
        raise LoopFmuError(f"the loop FMU of {ls.name} records no {missing[0]!r}")
    fmu, name = instance(ld, key), ls.name
    try:
        result = _run(fmu, start_values(ld), cosim.signals, sc.dt, sc.duration, progress)
    except FmuError as e:            # an instance in the error state is not reset: the next run opens a new one
        _instances.pop(key, None)
        fmu.close()
        raise FmuError(f"{sc.key(f'the run with {name}')}: {e}") from None
    result.units.update({s: cosim.units.get(s, "") for s in cosim.signals})
    return finished(sc, ls, result, fmu)


def _run(fmu: FmuPlant, start: dict, signals: list, dt: float, duration: float, progress: bool) -> Result:
    """The loop FMU stepped as the master steps (t_k = k dt, the step (k + 1) dt - t_k), recording
    `signals` at every communication point."""
    n = int(round(duration / dt))
    fmu.reset(start)
    get, step = fmu.getter(list(signals)), fmu.stepper()
    rec = np.empty((n + 1, len(signals)))
    rec[0] = get()
    bar = Progress(n, enabled=progress)
    for k in range(n):
        t = k * dt
        fmu.time = t
        step((k + 1) * dt - t)
        rec[k + 1] = get()
        bar.update(k)
    bar.close()
    return Result(dt * np.arange(n + 1), {s: rec[:, j] for j, s in enumerate(signals)}, {})


def run_scenario_fast(sc: Scenario, progress: bool = False) -> list:
    """cosim.runner.run_scenario with each controller's loop as its loop FMU (run_loop); the
    ablations on the master."""
    with open_loops(sc) as loops:
        runs = [run_loop(sc, ls, loops, progress) for ls in sc.loops]
    return runs + ablation_runs(sc, progress)


def prepare_fast(sc: Scenario) -> None:
    """Build (or find in build/loops/) the loop FMU of each of the scenario's loops that can be one."""
    with open_loops(sc) as loops:
        for ls in sc.loops:
            try:
                ld, key = translated(sc, ls.controller, loops)
            except LoopFmuError:
                continue
            build(ld, key)


__all__ = ["build", "lift_numbers", "prepare_fast", "run_loop", "run_scenario_fast", "start_values",
           "structure_key", "value_shaped"]
