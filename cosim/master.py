"""The co-simulation master: FMUs and Python blocks wired by signal name, at a fixed step.

Every value exchanged is a named signal on one bus. An FMU maps its variables to signals
(by default its outputs and inputs keep their own names); a Python block (a Controller)
maps its ports to signals. At each communication point t_k:

  1. the bus holds the FMU outputs at t_k;
  2. the Python blocks run in dependency order and put their outputs on the bus;
  3. every FMU gets its inputs from the bus; the row of t_k is recorded;
  4. every FMU steps to t_k + dt (Jacobi: all with the inputs of t_k); outputs are read.

So a controller sees the plant's outputs of the same instant and acts on the next step:
the one-step delay inherent in co-simulation (FMPy #401).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from smarobot.common.progress import Progress
from smarobot.cosim.plant import FmuPlant
from smarobot.models.errors import SmarobotError


class WiringError(SmarobotError, ValueError):
    """A signal consumed but never produced, produced twice, or a cycle among Python blocks."""


class BlockFailure(SmarobotError, ArithmeticError):
    """A Python block's step raised an arithmetic error (a formula divided by zero, overflowed)."""

    def __init__(self, block: str, t: float, error: Exception):
        super().__init__(f"block {block!r} at t = {t:g} s: {error}")
        self.block, self.t, self.error = block, t, error


@dataclass
class FmuNode:
    name: str
    plant: FmuPlant
    inputs: dict = field(default_factory=dict)      # FMU variable -> signal
    outputs: dict = field(default_factory=dict)     # FMU variable -> signal
    start: dict = field(default_factory=dict)       # parameter / start values


@dataclass
class BlockNode:
    name: str
    block: object                                   # a Controller
    inputs: dict = field(default_factory=dict)      # port -> signal
    outputs: dict = field(default_factory=dict)     # port -> signal


def block_node(name, block, wiring: dict | None = None) -> BlockNode:
    """A block whose ports keep their names unless `wiring` maps "port" -> signal."""
    wiring = wiring or {}
    unknown = set(wiring) - set(block.inputs) - set(block.outputs)
    if unknown:
        raise WiringError(f"block {name!r} has no port {', '.join(sorted(unknown))} "
                          f"(ports: {', '.join(block.inputs + block.outputs)})")
    return BlockNode(name, block, {p: wiring.get(p, p) for p in block.inputs},
                     {p: wiring.get(p, p) for p in block.outputs})


def fmu_node(name, plant: FmuPlant, inputs=None, outputs=None, start=None) -> FmuNode:
    """An FMU node; by default its outputs are signals of the same name and its inputs are
    taken from signals of the same name (those that are produced)."""
    outs = outputs if outputs is not None else {v.name: v.name for v in plant.md.modelVariables
                                                 if v.causality == "output"}
    ins = inputs if inputs is not None else {v.name: v.name for v in plant.md.modelVariables
                                             if v.causality == "input"}
    plant.check_names(list(outs) + list(ins))
    return FmuNode(name, plant, dict(ins), dict(outs), dict(start or {}))


@dataclass
class Result:
    time: np.ndarray
    signals: dict                                   # name -> array
    units: dict

    def __getitem__(self, name):
        return self.time if name == "time" else self.signals[name]


class CoSimulation:
    def __init__(self, dt: float, fmus: list, blocks: list, record: list | None = None, units: dict | None = None):
        if not dt > 0:
            raise WiringError(f"the communication step must be positive, got {dt}")
        self.dt, self.fmus = dt, fmus
        produced = {}
        for f in fmus:
            for sig in f.outputs.values():
                self._produce(produced, sig, f"FMU {f.name!r}")
        for b in blocks:
            for sig in b.outputs.values():
                self._produce(produced, sig, f"block {b.name!r}")
        # FMU inputs nobody produces keep their start values
        for f in fmus:
            f.inputs = {var: sig for var, sig in f.inputs.items() if sig in produced}
        for b in blocks:
            for port, sig in b.inputs.items():
                if sig not in produced:
                    raise WiringError(f"block {b.name!r} input {port!r} reads signal {sig!r}, which nothing produces "
                                      f"(signals: {', '.join(sorted(produced))})")
        self.blocks = self._order(blocks, produced)
        self.signals = sorted(produced) if record is None else list(record)
        for sig in self.signals:
            if sig not in produced:
                raise WiringError(f"cannot record {sig!r}: no FMU or block produces it")
        self.units = dict(units or {})
        for f in fmus:
            for var, sig in list(f.outputs.items()) + list(f.inputs.items()):
                self.units.setdefault(sig, f.plant.unit(var))
        for b in blocks:                          # a block of the block language declares its units
            declared = getattr(b.block, "units", {})
            for port, sig in b.outputs.items():
                if declared.get(port):
                    self.units.setdefault(sig, declared[port])

    @staticmethod
    def _produce(produced, sig, who):
        if sig in produced:
            raise WiringError(f"signal {sig!r} is produced twice: by {produced[sig]} and by {who}")
        produced[sig] = who

    @staticmethod
    def _order(blocks, produced):
        by_signal = {sig: b for b in blocks for sig in b.outputs.values()}
        order, state = [], {}

        def visit(b, path):
            if state.get(b.name) == 2:
                return
            if state.get(b.name) == 1:
                raise WiringError(f"the Python blocks form a loop without an FMU in it: {' -> '.join(path + [b.name])}")
            state[b.name] = 1
            for sig in b.inputs.values():
                if sig in by_signal:
                    visit(by_signal[sig], path + [b.name])
            state[b.name] = 2
            order.append(b)

        for b in blocks:
            visit(b, [])
        return order

    def run(self, duration: float, progress: bool = True) -> Result:
        dt, n = self.dt, int(round(duration / self.dt))
        io = []
        for f in self.fmus:
            f.plant.reset(f.start)
            get = f.plant.getter(list(f.outputs))
            put = f.plant.setter(list(f.inputs)) if f.inputs else None
            io.append((f, get, put, f.plant.stepper(), list(f.outputs.values()), list(f.inputs.values())))
        for b in self.blocks:
            b.block.reset()
        plan = [(b.block.step, list(b.inputs.items()), list(b.outputs.items())) for b in self.blocks]
        try:
            return self._run(n, dt, io, plan, progress)
        except (ArithmeticError, ValueError, TypeError) as e:     # caught outside the loop: no cost per step
            if isinstance(e, SmarobotError):
                raise
            where = _frame_of(e, self._run.__code__)     # the time and the block, read off the loop's frame
            t, step = where.get("t", math.nan), where.get("step")
            failed = next((b.name for b, (s, _, _) in zip(self.blocks, plan) if s == step), "?")
            if isinstance(e, TypeError):                 # a value that is not a real number reached an FMU or a row
                producers = {sig: b.name for b in self.blocks for sig in b.outputs.values()}
                bad = next(((sig, v) for sig, v in (where.get("bus") or {}).items()
                            if not isinstance(v, (int, float)) or isinstance(v, bool)), None)
                if bad is None:
                    raise
                failed = producers.get(bad[0], failed)
                e = ValueError(f"its signal {bad[0]!r} is {bad[1]!r} ({type(bad[1]).__name__}), not a real number")
            raise BlockFailure(failed, t, e) from None

    def _run(self, n, dt, io, plan, progress) -> Result:
        bus = {}
        rec = np.empty((n + 1, len(self.signals)))
        signals = self.signals
        bar = Progress(n, enabled=progress)
        for _, get, _, _, out_sigs, _ in io:
            bus.update(zip(out_sigs, get()))
        for k in range(n + 1):
            t = k * dt      # never a sum of steps: t_k exactly as fmpy's simulate_fmu and the loop FMU's clocks
            for step, ins, outs in plan:
                y = step(t, {port: bus[sig] for port, sig in ins})
                for port, sig in outs:
                    bus[sig] = y[port]
            for f, _, put, _, _, in_sigs in io:
                if put:
                    put([bus[s] for s in in_sigs])
            rec[k] = [bus[s] for s in signals]
            if k == n:
                break
            h = (k + 1) * dt - t            # exact (Sterbenz), so the FMUs end the step exactly on t_k+1
            for f, _, _, do_step, _, _ in io:
                f.plant.time = t
                do_step(h)
            for _, get, _, _, out_sigs, _ in io:
                bus.update(zip(out_sigs, get()))
            bar.update(k)
        bar.close()
        return Result(dt * np.arange(n + 1), {s: rec[:, j] for j, s in enumerate(signals)},
                      {s: self.units.get(s, "") for s in signals})


def _frame_of(error: BaseException, code) -> dict:
    """The local variables of the frame running `code` in the error's traceback ({} if none)."""
    tb = error.__traceback__
    while tb is not None:
        if tb.tb_frame.f_code is code:
            return tb.tb_frame.f_locals
        tb = tb.tb_next
    return {}
