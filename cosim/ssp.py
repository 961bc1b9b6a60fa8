"""A scenario's loop as an SSP 1.0 archive: one FMU per node of the loop (the plant, the estimator,
the reference, the reader, the controller, the stiffness schedule or the closed stiffness loop),
their connections, their parameter values, and the default experiment, for any fixed-step FMI
master (libcosim, fmpy's `simulate_ssp`).

    export_ssp(load("scenarios/fig09_step_stiffness.toml"), "tde", "fig09_tde.ssp")

Such masters are Jacobi masters: every FMU steps from t to t + h with the inputs copied at t. So
every connection costs one communication step h, and the loop keeps the master's timing (docs/fmu.md
"The loop's timing": sample at t_k, command at the plant at t_k + delay) when h = delay / 2 and
each node samples at the instant that makes its values those of t_k:

* a source (a block without inputs: the reference, the stiffness reference, the schedule) is
  held at t_k (a sample-and-hold at offset 0, outputs `<port>_held`): a controller reads its value
  of t_k, and an FMU it drives holds that value over the step, as in the master;
* a sensor block (it reads FMU outputs: the reader, the self-sensing) reads at t_k the outputs of
  t_k: algebraic, its output at t_k + h is that of the inputs held over the step; sampled, it
  samples at t_k + h (offset + h) with the inputs set at t_k;
* a controller (it reads the sensors and sources) samples at t_k + delay (offset + delay) with the
  inputs set at t_k + h, and its command acts from t_k + delay, as in the master;
* an FMU output a controller reads directly (the estimator's S_b_est) is held at t_k inside its
  FMU (`<variable>_held`).

A loop this cannot time (a block reading a controller, a sensor driving an FMU, an algebraic
controller) is refused with the block's name. Each FMU carries the scenario's values as its start
values (an importer that ignores the .ssv runs the same loop); the .ssv lists each FMU's parameters.
"""

from __future__ import annotations

import functools
import tempfile
from dataclasses import dataclass
from pathlib import Path

from fmpy import read_model_description

from smarobot.fmu.build import build_fmu
from smarobot.fmu.ssp import Component, write_ssp
from smarobot.models.block import Param
from smarobot.models.diagram import Diagram
from smarobot.models.errors import SmarobotError
from smarobot.models.sampled import OFFSET, SampledBlock

from .blocks import NativeBlock
from .loop_fmu import LoopFmuError, assembled, copy_block, fmu_parts, hold_class, model_name

HELD = "_held"                 # suffix of an output sampled at t_k for the controllers


class SspExportError(SmarobotError, ValueError):
    """A loop that cannot be exported as SSP; the message names the block and why."""


@dataclass(frozen=True)
class SspLoop:
    diagrams: dict             # component name -> Diagram (one FMU each)
    connections: list          # (component, output, component, input)
    step: float                # the communication step h = delay / 2
    stop: float
    description: str = ""


@functools.lru_cache(maxsize=None)
def with_offset(cls) -> type:
    """`cls` (a SampledBlock) with an `offset` parameter if it declares none (models/sampled.py)."""
    if OFFSET in cls.params:
        return cls
    sub = type(cls.__name__, (cls,), {"params": {**cls.params, OFFSET: Param(0.0, "s", "first sample instant",
                                                                             min=0.0)},
                                      "__doc__": cls.__doc__, "__module__": cls.__module__})
    sub.__qualname__ = cls.__qualname__
    return sub


def ssp_loop(sc, controller: str) -> SspLoop:
    """The SSP layout of `controller`'s loop as `smarobot run` assembles it (see the module docstring)."""
    if sc.fmus:     # each node's FMU is built from its diagram, with the loop's holds inside it
        raise SspExportError(f"{sc.key('fmus')}: the SSP builds each node's FMU from its diagram, with the holds "
                             f"the loop's timing needs inside it; an [[fmus]] node ({sc.fmus[0].fmu}) is a built "
                             f"FMU: export the loop without it, or wire that FMU in your SSP tool")
    with assembled(sc, controller) as cosim:
        return layout(sc, controller, cosim)


def layout(sc, controller: str, cosim) -> SspLoop:
    delay, dt = cosim.delay, sc.dt
    if not delay > 0:
        raise SspExportError(f"{sc.key('delay')}: the SSP's fixed-step masters apply a command two communication "
                             f"steps after its sample: expected delay > 0 (the default is 0.002 s), got {delay:g}")
    h = delay / 2
    if abs(dt / h - round(dt / h)) > 1e-9 * (dt / h):
        raise SspExportError(f"{sc.key('delay')}: half the delay ({h:g} s) is the SSP's communication step and must "
                             f"divide dt = {dt:g} s")
    producer = {}              # signal -> (component, variable, kind): kind "fmu" or "block"
    for f in cosim.fmus:
        for var, sig in f.outputs.items():
            producer[sig] = (f.name, var, "fmu")
    natives = {}
    for b in cosim.blocks:
        if not isinstance(b.block, NativeBlock):
            raise SspExportError(f"block {b.name!r} is a plain Python class: only blocks of the block language "
                                 f"can be exported as FMUs")
        natives[b.name] = b
        for port, sig in b.outputs.items():
            producer[sig] = (b.name, port, "block")
    level = {}
    for name, b in natives.items():
        froms = [producer[sig] for sig in b.inputs.values()]
        if not froms:
            level[name] = 0
        elif all(kind == "fmu" for _, _, kind in froms):
            level[name] = 1
        else:
            level[name] = 2
    for name, b in natives.items():
        for port, sig in b.inputs.items():
            src = producer[sig]
            if src[2] == "block" and level[src[0]] == 2:
                raise SspExportError(f"block {name!r} reads {sig!r} from the controller {src[0]!r}: the SSP's timing "
                                     f"has sources, sensors and controllers, no block after a controller")
        if level[name] == 2 and not isinstance(b.block.block, SampledBlock):
            raise SspExportError(f"block {name!r} reads other blocks but is algebraic: the SSP's timing needs it "
                                 f"sampled (it samples at t_k + delay)")
    for f in cosim.fmus:
        for var, sig in f.inputs.items():
            src = producer[sig]
            if src[2] == "block" and level[src[0]] == 1:
                raise SspExportError(f"block {src[0]!r} reads FMU outputs and drives {f.name}.{var} directly: in the "
                                     f"SSP it would act one step after its sample, not after the delay")
    # held at t_k by their producer: what the controllers read of the FMUs and sources, and what the
    # sources drive (the master holds a source's value of t_k over the step)
    held = {(src[0], src[1]) for name, b in natives.items() if level[name] == 2
            for src in (producer[sig] for sig in b.inputs.values())
            if src[2] == "fmu" or level[src[0]] == 0}
    held |= {(src[0], src[1]) for f in cosim.fmus for src in (producer[sig] for sig in f.inputs.values())
             if src[2] == "block" and level[src[0]] == 0}

    diagrams, connections = {}, []
    base = model_name(sc, controller)
    for f in cosim.fmus:
        diagrams[f.name] = _fmu_node(sc, f, {var for c, var in held if c == f.name}, dt, f"{base}_{f.name}")
    for name, b in natives.items():
        offset = {0: None, 1: h, 2: delay}[level[name]]
        diagrams[name] = _block_node(name, b.block.block, {p for c, p in held if c == name}, dt, offset,
                                     f"{base}_{name}")
    for name, b in natives.items():
        for port, sig in b.inputs.items():
            comp, var, _ = producer[sig]
            connections.append((comp, var + (HELD if level[name] == 2 and (comp, var) in held else ""), name, port))
    for f in cosim.fmus:
        for var, sig in f.inputs.items():
            comp, out, _ = producer[sig]
            connections.append((comp, out + (HELD if (comp, out) in held else ""), f.name, var))
    return SspLoop(diagrams, connections, h, float(sc.duration),
                   f"{sc.title}: the loop with {controller}, one FMU per node (smarobot export {Path(sc.path).name} "
                   f"--controller {controller} -o FILE.ssp)"[:1000])


def _fmu_node(sc, node, held: set, dt: float, name: str) -> Diagram:
    """An FMU node's diagram with the master's start values; `held` outputs also sampled at t_k."""
    try:
        parts = fmu_parts(sc, node)
    except LoopFmuError as e:
        raise SspExportError(str(e)) from None
    sub, blocks = parts.diagram, dict(parts.blocks)
    connections = list(sub.connections) + parts.connections
    inputs = {top: targets if len(targets) > 1 else targets[0] for top, (targets, _) in parts.inputs.items()}
    outputs = _with_held({var: sub.outputs[var] for var in node.outputs if var in sub.outputs}, held, blocks,
                         connections, dt)
    return Diagram(name=name, blocks=blocks, connections=connections, inputs=inputs, outputs=outputs,
                   experiment={**sub.experiment}, description=f"{node.name} of the loop ({sub.name})")


def _block_node(name: str, blk, held: set, dt: float, offset, model: str) -> Diagram:
    cls = type(blk)
    if offset is not None and isinstance(blk, SampledBlock):
        own = blk.param_value(OFFSET) if OFFSET in cls.params else 0.0
        blk = copy_block(blk, cls=with_offset(cls), params={OFFSET: own + offset})
    blocks, connections = {name: blk}, []
    outputs = _with_held({port: f"{name}.{port}" for port in cls.output_ports()}, held, blocks, connections, dt,
                         keep=False)
    doc = (cls.__doc__ or "").strip().splitlines()
    return Diagram(name=model, blocks=blocks, connections=connections,
                   inputs={p: f"{name}.{p}" for p in cls.input_ports()}, outputs=outputs,
                   experiment={"step_size": dt}, description=f"{name} of the loop: {doc[0] if doc else cls.__name__}")


def _with_held(outputs: dict, held: set, blocks: dict, connections: list, dt: float, keep: bool = True) -> dict:
    """`outputs` (name -> block.port) with, for each name in `held`, `<name>_held`: a sample-and-hold
    at t_k (offset 0) added to `blocks` and `connections`; `keep=False` drops the unheld output."""
    out = dict(outputs)
    for var in sorted(held):
        b, port = outputs[var].split(".")
        hold = f"held_{var}"
        blocks[hold] = hold_class(blocks[b].output_ports()[port].unit)(period=dt)
        connections.append((outputs[var], f"{hold}.u"))
        out[var + HELD] = f"{hold}.y"
        if not keep:
            del out[var]
    return out


def parameters(fmu: Path) -> dict:
    """The FMU's parameters at their start values (the .ssv: what the scenario set, for the record
    and for importers that apply parameter sets)."""
    md = read_model_description(str(fmu), validate=False)
    return {v.name: float(v.start) for v in md.modelVariables
            if v.causality == "parameter" and v.type == "Real" and v.start is not None}


def export_ssp(sc, controller: str, path) -> tuple:
    """Build one FMU per node and write the SSP archive `path` (.ssp); returns (its path, the SspLoop)."""
    path = Path(path)
    if path.suffix != ".ssp":
        raise SspExportError(f"output file {str(path)!r} must end in .ssp")
    loop = ssp_loop(sc, controller)
    try:                                      # as build_fmu does for an .fmu: the folder is made
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SspExportError(f"cannot write {str(path)!r}: {e.strerror or e}") from None
    with tempfile.TemporaryDirectory(prefix="smarobot-ssp-") as tmp:      # the FMUs live on in the archive only
        components = []
        for comp, d in loop.diagrams.items():
            fmu = build_fmu(d.compile(), Path(tmp) / f"{comp}.fmu")
            components.append(Component(comp, fmu, parameters(fmu)))
        out = write_ssp(path, model_name(sc, controller), components, loop.connections, -loop.step, loop.stop,
                        loop.step, description=loop.description)
    return out, loop


__all__ = ["SspExportError", "SspLoop", "export_ssp", "layout", "ssp_loop", "with_offset"]
