"""The co-simulation master: FMUs and Python blocks wired by signal name, at a fixed step.

Every value exchanged is a named signal on one bus. An FMU maps its variables to signals
(by default its outputs and inputs keep their own names); a Python block (a Controller)
maps its ports to signals. At each communication point t_k:

  1. the bus holds the FMU outputs at t_k;
  2. the Python blocks run in dependency order and put their outputs on the bus;
  3. every FMU gets the inputs that the source blocks (no inputs: schedules of time) drive;
     the row of t_k is recorded;
  4. every FMU steps to t_k + delay; then it gets the commands (the inputs driven by blocks that
     read signals) and steps on to t_k + dt (Jacobi: all FMUs with the same inputs); outputs are read.

So a controller samples the plant's outputs at t_k and its command reaches the plant at
t_k + delay (the loop's timing, docs/fmu.md "The loop's timing": what the loop FMU and any
fixed-step FMI master running the loop's SSP export give too). delay = 0 is the plain master
(one step, the command acts from t_k); delay = dt applies it at the next sample.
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
    def __init__(self, dt: float, fmus: list, blocks: list, record: list | None = None, units: dict | None = None,
                 delay: float = 0.0):
        if not dt > 0:
            raise WiringError(f"the communication step must be positive, got {dt}")
        if not 0 <= delay <= dt:
            raise WiringError(f"the command delay must lie in [0, dt = {dt:g}] s, got {delay}")
        self.dt, self.fmus, self.delay = dt, fmus, float(delay)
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
        # the commands: what blocks that read signals put out (a source's output acts at once)
        self.command_signals = {sig for b in blocks if b.inputs for sig in b.outputs.values()}
        self.commands = {f.name: [var for var, sig in f.inputs.items() if sig in self.command_signals] for f in fmus}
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
        split = self.delay > 0
        for f in self.fmus:
            f.plant.reset(f.start)
            get = f.plant.getter(list(f.outputs))
            # with a delay, the sources' inputs are set at t_k and the commands at t_k + delay
            late = self.commands[f.name] if split else []
            early = [var for var in f.inputs if var not in late]
            put = f.plant.setter(early) if early else None
            put_late = f.plant.setter(late) if late else None
            io.append((f, get, put, f.plant.stepper(), list(f.outputs.values()), [f.inputs[v] for v in early],
                       put_late, [f.inputs[v] for v in late]))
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
        for _, get, _, _, out_sigs, *_ in io:
            bus.update(zip(out_sigs, get()))
        delay = self.delay if any(late for *_, late in io) else 0.0
        for k in range(n + 1):
            t = k * dt      # never a sum of steps: t_k exactly as fmpy's simulate_fmu and the loop FMU's clocks
            for step, ins, outs in plan:
                y = step(t, {port: bus[sig] for port, sig in ins})
                for port, sig in outs:
                    bus[sig] = y[port]
            for f, _, put, _, _, in_sigs, *_ in io:
                if put:
                    put([bus[s] for s in in_sigs])
            rec[k] = [bus[s] for s in signals]
            if k == n:
                break
            t_next = (k + 1) * dt
            if delay:
                t_cmd = t_next if delay >= dt else t + delay
                for f, _, _, do_step, *_ in io:
                    f.plant.time = t
                    do_step(t_cmd - t)
                for *_, put_late, late_sigs in io:
                    if put_late:
                        put_late([bus[s] for s in late_sigs])
                t = t_cmd
            if t_next > t:
                h = t_next - t              # exact (Sterbenz) for t >= t_next/2, so the FMUs end the step on t_k+1
                for f, _, _, do_step, *_ in io:
                    f.plant.time = t
                    do_step(h)
            for _, get, _, _, out_sigs, *_ in io:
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
