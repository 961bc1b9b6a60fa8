"""A scenario's whole loop as ONE diagram, hence one FMU: the plant's blocks (its diagram from the
catalog, with the scenario's start values), the controller, the reference, the reader, the
stiffness schedule or closed stiffness loop and, where the controller reads it, the
controller-side SMA-3 model (the StiffnessModel blocks as a second subsystem, prefixed
`estimator_`, with its start values).

    loop = loop_diagram(load("scenarios/fig09_step_stiffness.toml"), "estimated_force")
    build_fmu(loop.diagram.compile(), "fig09_estimated_force.fmu")      # or: export_loop(sc, name)

The diagram is made from the loop the Python master would run (cosim/runner.py assemble: the same
blocks, parameters, calibrated constants, wiring and start values), translated signal by signal,
and arranged so that, run in co-simulation with the scenario's dt as communication step, it
behaves as the master does. In the master, each communication step is: FMU outputs at t_k ->
the Python blocks in dependency order at t_k -> FMU inputs -> step. In one FMU every sampled block
samples at t_k simultaneously, from pre() values (docs/blocks.md), so:

* the reference, the reader and the schedule are algebraic blocks: at t_k they give the values of
  t_k and of the plant's outputs at t_k, as in the master;
* a sampled block read by another sampled block at the instant (the self-sensing, read by the
  stiffness controller and the position controller) gets an extra output `<port>_next`: its
  output just after a sample taken now, g(f(m, u), u), computed from pre() values. The readers
  are wired to it, so they see what the master's later block sees (in the master it has already
  run at t_k). Between samples it has no meaning, and only sampled blocks read it;
* a plant (or estimator) input driven by an algebraic block (the schedule's i_SMA-3) is held by a
  sample-and-hold (`hold_<signal>`) over each step, as the master holds every FMU input; a
  controller's output is a memory, already held from its sample;
* a recorded plant output that depends directly on a plant input is recorded through a hold that
  samples it at t_k before the instant's updates (`pre_<signal>`), as the master reads the plant's
  outputs before it sets the new inputs.

Its outputs are the signals `smarobot run` records (the CSV columns, same names); recorded
internal variables (e.g. `flex.x_f`) are variables of the FMU under their own names. Plant
inputs that nothing drives are constants at their start values. What the master does not have:
one integrator for the plant and the estimator together (the master steps two FMUs), hence
differences at the integrator's tolerance.
"""

from __future__ import annotations

import contextlib
import functools
import re
from dataclasses import dataclass, field
from pathlib import Path

import sympy as sp

from smarobot.fmu.build import build_fmu
from smarobot.models.block import Block, Memory, ModelError, Param, Port
from smarobot.models.catalog import CATALOG, resolve
from smarobot.models.diagram import Diagram
from smarobot.models.equations import replace_literally
from smarobot.models.errors import SmarobotError
from smarobot.models.sampled import SampledBlock

from .assembly import open_loops
from .blocks import NativeBlock
from .cache import BUILD
from .loop import name_of

NEXT = "_next"               # suffix of a sampled block's output as it is just after a sample taken now
TAKEN = "k_taken"            # the memory counting the samples a `_next` wrapper has taken
SOLVER = "solver."           # the exporter's integrator parameters: start values set at run time


class LoopFmuError(SmarobotError, ValueError):
    """A loop that cannot become one FMU; the message says what and why."""


@dataclass
class LoopDiagram:
    diagram: Diagram
    outputs: list                  # the recorded signals that are FMU outputs (CSV column names)
    variables: list                # recorded internal variables, FMU variables under their own names
    start: dict = field(default_factory=dict)   # start values for the importer (solver.*)
    dt: float = 0.05
    duration: float = 0.0


# --- the blocks the translation adds -------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def hold_class(unit: str) -> type:
    class Hold(SampledBlock):
        """y = u at the last sample instant: the master's hold of an FMU input over a step (and, read
        before the instant's updates, its reading of an FMU output at t_k)."""
        params = {"period": Param(0.05, "s", "sample period (the scenario's dt)", min=1e-9),
                  "offset": Param(0.0, "s", "first sample instant (a command's: the scenario's delay)", min=0.0)}
        inputs = {"u": Port(unit, "the held signal")}
        outputs = {"y": Port(unit, "the signal at the last sample")}
        memories = {"v": Memory(0.0, unit, "value at the last sample")}

        def update(self, k, x, u, p):
            return {"v": u.u}

        def output(self, t, x, u, p):
            return {"y": x.v}

    return Hold


@functools.lru_cache(maxsize=None)
def _constant_class(unit: str) -> type:
    class Constant(Block):
        """y = value: a plant input that nothing in the loop drives, at its start value."""
        params = {"value": Param(0.0, unit, "the constant value")}
        outputs = {"y": Port(unit, "the value")}

        def output(self, t, x, u, p):
            return {"y": p.value}

    return Constant


@functools.lru_cache(maxsize=None)
def with_next(cls) -> type:
    """`cls` (a SampledBlock) with, for each output o, an output o_next: o just after a sample taken
    now, g(f(m, u), u), from the pre() memories and the inputs of the instant (the update's k is
    the number of samples taken so far, counted in a memory, as the flat model's counter)."""
    ports = cls.output_ports()
    clash = [f"{o}{NEXT}" for o in ports if f"{o}{NEXT}" in ports or f"{o}{NEXT}" in cls.inputs] + \
        [TAKEN for _ in (0,) if TAKEN in cls.memories or TAKEN in cls.states]
    if clash:
        raise LoopFmuError(f"{cls.__name__} already declares {clash[0]!r}, the name the loop FMU gives to its "
                           f"output just after a sample; rename it")

    class Next(cls):
        outputs = {**ports, **{f"{o}{NEXT}": Port(p.unit, f"{o} just after a sample taken now (read by the "
                                                          f"sampled blocks of the same instant)")
                               for o, p in ports.items()}}
        memories = {**cls.memories, TAKEN: Memory(0.0, "1", "samples taken (the index k of the next one)")}

        def update(self, k, x, u, p):
            return {**cls.update(self, k, x, u, p), TAKEN: getattr(x, TAKEN) + 1}

        def output(self, t, x, u, p):
            now = cls.output(self, t, x, u, p)
            new = cls.update(self, getattr(x, TAKEN), x, u, p)
            subs = {getattr(x, n): sp.sympify(e) for n, e in new.items()}
            return {**now, **{f"{o}{NEXT}": replace_literally(sp.sympify(e), subs) for o, e in now.items()}}

    Next.__name__ = Next.__qualname__ = cls.__name__
    Next.__doc__ = cls.__doc__
    return Next


class _Loop(Diagram):
    literal_substitution = True       # models/diagram.py: the loop's Piecewise trees printed to C unchanged


def copy_block(blk: Block, cls: type | None = None, params: dict | None = None, start: dict | None = None) -> Block:
    cls = cls or type(blk)
    try:
        return cls(start={**blk.start_values, **(start or {})}, **{**blk.param_values, **(params or {})})
    except ModelError as e:
        raise LoopFmuError(str(e)) from None


# --- the translation -----------------------------------------------------------------------------
def model_name(sc, controller: str) -> str:
    name = re.sub(r"\W", "_", f"{sc.name}_{name_of(controller)}")
    return name if name[:1].isalpha() else f"loop_{name}"


def loop_diagram(sc, controller: str | None = None) -> LoopDiagram:
    """The loop of `controller` (a registry name or 'file.py:Class'; default: the scenario's first)
    as one diagram (see the module docstring)."""
    controller = controller or sc.controllers[0]
    with assembled(sc, controller) as cosim:
        return translate(sc, controller, cosim)


@contextlib.contextmanager
def assembled(sc, controller: str):
    """The master's loop of `controller` as `smarobot run` assembles it (cosim/assembly.py: plant start
    values, calibration, estimator), not run; its FMUs closed afterwards."""
    if sc.fmus:
        raise LoopFmuError(f"{sc.key('fmus')}: the loop FMU compiles the plant's diagram; an [[fmus]] node "
                           f"({sc.fmus[0].fmu}) is an FMU, not a diagram")
    known = {ls.name: ls.controller for ls in sc.loops}
    sc = sc.replace(controllers=(known.get(controller, controller),))      # its loop alone
    with open_loops(sc) as loops:
        yield loops.ready(controller)


def translate(sc, controller: str, cosim) -> LoopDiagram:
    """The diagram of an assembled master loop (cosim.master.CoSimulation, not run)."""
    blocks, connections, start = {}, [], {}
    producer = {}                 # signal -> "block.port" in the diagram
    fmu_inputs = []               # (signal, [diagram input refs]) of the FMU nodes
    feedthrough = set()           # signals of FMU outputs that depend directly on an FMU input
    internal = []                 # recorded internal FMU variables

    def add(name, blk):
        if name in blocks:
            raise LoopFmuError(f"the loop FMU has two blocks named {name!r}")
        blocks[name] = blk

    for node in cosim.fmus:
        parts = fmu_parts(sc, node)
        sub, prefix = parts.diagram, "" if node.name == "plant" else f"{node.name}_"
        start |= parts.solver
        for b, blk in parts.blocks.items():
            add(prefix + b, blk)
        connections += [(prefix + a, prefix + c) for a, c in sub.connections]
        deps = _input_dependencies(node)
        for var, sig in node.outputs.items():
            if var in sub.outputs:
                producer[sig] = prefix + sub.outputs[var]
                if deps.get(var):
                    feedthrough.add(sig)
            else:
                internal.append((sig, prefix + var if prefix else var))
        connections += [(prefix + a, prefix + c) for a, c in parts.connections]
        for top, (targets, initial) in parts.inputs.items():   # with its start value: what it holds before a command
            fmu_inputs.append((node.inputs[top], [prefix + t for t in targets], initial))

    natives = {}
    for b in cosim.blocks:
        if not isinstance(b.block, NativeBlock):
            kind = b.block.who if hasattr(b.block, "who") else type(b.block).__name__
            raise LoopFmuError(f"block {b.name!r} ({kind}) is a plain Python class: only blocks of "
                               f"the block language (sampled or algebraic) can be compiled into the loop FMU")
        natives[b.name] = b
        for port, sig in b.outputs.items():
            producer[sig] = f"{b.name}.{port}"
    sampled = {name for name, b in natives.items() if isinstance(b.block.block, SampledBlock)}

    def source(sig, reader):
        if sig not in producer:
            raise LoopFmuError(f"{reader} reads the signal {sig!r}, which is no block output or FMU output of the "
                               f"loop FMU (recorded internal variables cannot be wired)")
        return producer[sig]

    # a sampled block read at the instant by another sampled block: its `_next` outputs
    nexts = set()
    for name, b in natives.items():
        for port, sig in b.inputs.items():
            src = source(sig, f"{name}.{port}").split(".")[0]
            if src in sampled and name in sampled:
                nexts.add(src)
            elif src in sampled and name not in sampled and _feeds_sampled(name, natives, sampled):
                raise LoopFmuError(f"the algebraic block {name!r} reads the sampled block {src!r} and feeds a sampled "
                                   f"block: the loop FMU cannot order that instant as the master does")
    for name, b in natives.items():
        blk = b.block.block
        add(name, copy_block(blk, cls=with_next(type(blk))) if name in nexts else blk)
        for port, sig in b.inputs.items():
            ref = source(sig, f"{name}.{port}")
            src = ref.split(".")[0]
            if name in sampled and src in nexts:
                ref += NEXT
            connections.append((ref, f"{name}.{port}"))

    # FMU inputs: from a sampled block's memory directly, from an algebraic block through a hold; a
    # command (from a block that reads signals) through a second hold that samples at t_k + delay
    holds = {}
    for sig, refs, initial in fmu_inputs:
        if sig not in holds:
            ref = source(sig, f"the FMU input {sig!r}")
            if ref.split(".")[0] not in sampled:
                ref = _hold(add, blocks, ref, sc.dt, f"hold_{sig}", connections)
            if sig in cosim.command_signals and cosim.delay > 0:
                ref = _hold(add, blocks, ref, sc.dt, f"delay_{sig}", connections, offset=cosim.delay, initial=initial)
            holds[sig] = ref
        connections += [(holds[sig], r) for r in refs]

    outputs, names = {}, []
    for sig in cosim.signals:
        if sig not in producer:
            continue
        ref = producer[sig]
        if sig in feedthrough:
            ref = _hold(add, blocks, ref, sc.dt, f"pre_{sig}", connections)
        outputs[sig] = ref
        names.append(sig)
    variables = [var for sig, var in internal if sig in cosim.signals]
    d = _Loop(name=model_name(sc, controller), blocks=blocks, connections=connections, outputs=outputs,
                experiment={"stop_time": float(sc.duration), "step_size": float(sc.dt)},
                description=f"{sc.title}: the whole loop with {controller} (smarobot export {Path(sc.path).name} "
                            f"--controller {controller})"[:1000])
    return LoopDiagram(d, names, variables, start, float(sc.dt), float(sc.duration))


@dataclass
class FmuParts:
    """An FMU node of the master's loop as the blocks of its diagram, with the node's start values."""
    diagram: Diagram               # the catalog diagram it was built from
    blocks: dict                   # name -> a copy of the diagram's block with the node's values, and a
                                   # constant (const_<input>) for each input nothing drives
    connections: list              # those of the constants (the diagram's own: diagram.connections)
    inputs: dict                   # driven top-level input -> ([block.port targets], start value)
    solver: dict                   # the solver.* start values (FMU parameters the exporter adds)


def fmu_parts(sc, node) -> FmuParts:
    """The blocks of an FMU node (a catalog diagram's FMU) carrying the start values the master
    gives it: parameters, states and memories into the blocks; a driven input's into `inputs`, an
    undriven one's into a constant block, as the master leaves it at its start value."""
    sub = _fmu_diagram(sc, node)
    own_start, values, solver = {}, {}, {}
    for var, value in node.start.items():
        if var.startswith(SOLVER):
            solver[var] = float(value)
            continue
        b, _, part = var.partition(".")
        if var in sub.inputs:
            values[var] = float(value)
        elif b in sub.blocks and (part in sub.blocks[b].params or part in sub.blocks[b].states
                                  or part in sub.blocks[b].memories):
            own_start.setdefault(b, ({}, {}))[0 if part in sub.blocks[b].params else 1][part] = float(value)
        else:
            raise LoopFmuError(f"{node.name}: start value for {var!r}, which is no parameter, state, memory "
                               f"or input of the {sub.name} diagram")
    blocks = {}
    for b, blk in sub.blocks.items():
        params, starts = own_start.get(b, ({}, {}))
        blocks[b] = copy_block(blk, params=params, start=starts)
    inputs, connections = {}, []
    for top, targets in sub.inputs.items():
        targets = [targets] if isinstance(targets, str) else list(targets)
        b, port = targets[0].split(".")
        decl = sub.blocks[b].input_ports()[port]
        initial = values.get(top, decl.start)
        if top in node.inputs:
            inputs[top] = (targets, initial)
        else:
            blocks[f"const_{top}"] = _constant_class(decl.unit)(value=initial)
            connections += [(f"const_{top}.y", t) for t in targets]
    return FmuParts(sub, blocks, connections, inputs, solver)


def _hold(add, blocks, ref, dt, name, connections, offset=0.0, initial=0.0) -> str:
    b, port = ref.split(".")
    unit = blocks[b].output_ports()[port].unit
    add(name, hold_class(unit)(period=dt, offset=offset, start={"v": float(initial)}))
    connections.append((ref, f"{name}.u"))
    return f"{name}.y"


def _feeds_sampled(name, natives, sampled) -> bool:
    mine = set(natives[name].outputs.values())
    return any(sig in mine for other in sampled for sig in natives[other].inputs.values())


def _fmu_diagram(sc, node) -> Diagram:
    """The diagram an FMU node of the loop was built from: a catalog diagram, its catalog build."""
    name = node.plant.md.modelName
    built = Path(node.plant.path).resolve() == (BUILD / f"{name}.fmu").resolve()
    if name not in CATALOG or not built:
        raise LoopFmuError(f"{node.name}: {Path(node.plant.path).name} is not a catalog diagram's FMU; the loop FMU "
                           f"compiles the plant from its diagram (plant.fmu = a catalog name, e.g. SoftRobot)")
    return resolve(name)


def _input_dependencies(node) -> dict:
    """FMU output variable -> does it depend directly on an FMU input (the FMU's model structure)?"""
    inputs = {v.name for v in node.plant.md.modelVariables if v.causality == "input"}
    return {o.variable.name: any(d.name in inputs for d in (o.dependencies or [])) for o in node.plant.md.outputs}


def export_loop(sc, controller: str | None = None, path=None, fmi_version: int = 2):
    """Build the loop FMU (default path build/<scenario>_<controller>.fmu; FMI 2.0, or 3.0 with
    fmi_version=3); returns (path, LoopDiagram, its flat model)."""
    if path is not None and Path(path).suffix != ".fmu":      # before the compile, not after it
        raise LoopFmuError(f"output file {str(path)!r} must end in .fmu")
    loop = loop_diagram(sc, controller)
    model = loop.diagram.compile()
    out = build_fmu(model, path or BUILD / f"{model.name}.fmu", fmi_version=fmi_version)
    return Path(out), loop, model


__all__ = ["FmuParts", "LoopDiagram", "LoopFmuError", "assembled", "copy_block", "export_loop", "fmu_parts",
           "hold_class", "loop_diagram", "model_name", "translate", "with_next"]
