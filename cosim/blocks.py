"""Blocks of the block language as Python blocks of the co-simulation master, compiled once.

    from smarobot.cosim.blocks import native
    ctrl = native(TimeDelayController(B=0.02), dt=0.05)     # period set to dt
    ctrl.step(0.0, {"x_ref": 50.0, "x_ref_dot": 0.0, "x_ref_ddot": 0.0, "x_meas": 49.0})

A block's equations are SymPy expressions; running them per step would cost milliseconds. The
adapter compiles a block once: the block alone is compiled to a flat model (models/diagram.py, so
every declaration check applies), and its update and output expressions become the source of ONE
Python function with common subexpressions eliminated, Piecewise as conditional expressions and
the math module's functions. That function is the master's `step(t, u) -> dict` itself (no
wrapper): memories live in its closure, parameters are closure constants. The generated source is
cached per block class; parameter values and start values are bound when the block is reset.

Semantics, as in the FMU and models/reference.py:

* a SampledBlock samples at t_k = offset + k period (k from an integer counter, never
  accumulated). At a call whose t is a sample instant (within 1e-9 relative) the update runs
  first, from the values before the instant (pre()), then the outputs are computed from the new
  memories and the inputs of t: what a recorded point of the FMU shows just after its samples;
* the master calls each block at every communication point, so the period must be the master's
  step or a whole multiple of it, and the offset a whole multiple too (checked, with the numbers);
* a block without a clock is algebraic: outputs from t, inputs, parameters and memories.

A block with continuous states or state events is a plant, not a Python block: export it as an
FMU (smarobot export) and put it in the loop as an FMU node.
"""

from __future__ import annotations

import math

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from smarobot.models.block import TIME, Block, symbol
from smarobot.models.diagram import block_equations
from smarobot.models.functions import CUSTOM_FUNCTIONS
from smarobot.models.overrides import BlockError, with_params
from smarobot.models.sampled import COUNTER, OFFSET, PERIOD

SAMPLE_TOL = 1e-9          # relative: a call this close to a sample instant is at it (models/reference.py)
_NODE = "b"                # the block's name inside the one-block diagram


class _Printer(PythonCodePrinter):
    """Python source of an expression: math functions by bare name, models/functions.py's own."""

    def __init__(self, names: dict):
        super().__init__({"fully_qualified_modules": False, "strict": True})
        self._names = names                  # SymPy symbol name -> Python identifier

    def _print_Symbol(self, expr):
        return self._names.get(expr.name) or super()._print_Symbol(expr)

    def _print_maximum(self, expr):
        return f"max({self._print(expr.args[0])}, {self._print(expr.args[1])})"

    def _print_minimum(self, expr):
        return f"min({self._print(expr.args[0])}, {self._print(expr.args[1])})"

    def _print_unit_step(self, expr):
        return f"(1.0 if {self._print(expr.args[0])} >= 0 else 0.0)"

    def _print_on_branch(self, expr):                # the branch taken alone, as the C macro
        b, heating, cooling = (self._print(a) for a in expr.args)
        return f"(({heating}) if {b} > 0.5 else ({cooling}))"

    def _print_gauss_noise(self, expr):
        return f"gauss_noise({self._print(expr.args[0])}, {self._print(expr.args[1])})"

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.args
        if exp == 2:                     # x*x: exact, and cheaper than x**2
            b = self._print(base)
            return f"(({b})*({b}))" if not base.is_Atom else f"({b}*{b})"
        return super()._print_Pow(expr, rational)


_NAMESPACE = {**{k: getattr(math, k) for k in dir(math) if not k.startswith("_")},
              "gauss_noise": CUSTOM_FUNCTIONS["gauss_noise"].python}


class Compiled:
    """The generated source of one block class and what binding it needs."""

    def __init__(self, cls):
        self.cls = cls
        if not (isinstance(cls, type) and issubclass(cls, Block)):
            raise BlockError(f"{cls!r} is not a block class (a subclass of smarobot.models Block)")
        kind = cls.__name__
        blk = cls()
        # The block's own equations, checked as Diagram.compile checks them, in its own symbols
        # (no flattening: substituting through the shared subexpressions of a controller's
        # update costs seconds).
        raw = block_equations(blk, _NODE, "NativeBlock")
        if blk.states or raw["events"]:
            what = "continuous states" if blk.states else "state events"
            raise BlockError(f"{kind}: a block with {what} cannot run as a Python block of the master; "
                             f"put it in a diagram, export it as an FMU and add it to the loop as an FMU node")
        self.sampled = raw["sample"] is not None
        self.inputs, self.outputs = tuple(cls.inputs), tuple(cls.outputs)
        self.params = list(cls.params)
        self.memories = list(cls.memories) + ([COUNTER] if self.sampled else [])
        counter = symbol(f"{_NODE}.{COUNTER}")
        names = {raw["p"][n].name: f"P{i}" for i, n in enumerate(self.params)}
        names.update({raw["x"][n].name: f"M{i}" for i, n in enumerate(cls.memories)})
        names.update({raw["u"][n].name: f"U{i}" for i, n in enumerate(self.inputs)})
        names[TIME.name] = "time"
        mem = [f"M{i}" for i in range(len(self.memories))]
        if self.sampled:
            names[counter.name] = mem[-1]
        printer = _Printer(names)
        constants = []                       # computed once per reset: subexpressions of parameters only
        lines = ["    def step(time, u):"]
        if mem or self.sampled:
            lines.append(f"        nonlocal {', '.join(mem + (['TN'] if self.sampled else []))}")
        lines += [f"        U{i} = u[{n!r}]" for i, n in enumerate(self.inputs)]
        if self.sampled:
            updates = {raw["x"][n]: e for n, e in raw["sample"].items()}
            updates[counter] = counter + 1
            symbols = [raw["x"][n] for n in cls.memories] + [counter]
            targets = [s for s in symbols if s in updates]
            period, offset = raw["p"][PERIOD], raw["p"].get(OFFSET, sp.S.Zero)
            lines.append("        if time >= TN:")
            lines += ["            " + ln for ln in _assignments(printer, [updates[s] for s in targets],
                                                                 [names[s.name] for s in targets], "S", constants)]
            lines.append(f"            TN = ({printer.doprint(offset)}) + {mem[-1]}*({printer.doprint(period)})")
            lines.append(f"            TN -= {SAMPLE_TOL!r}*max(1.0, abs(TN))")
            self._timing = sp.lambdify([raw["p"][n] for n in self.params], [period, offset], "math")
        out_exprs = [raw["out"][n] for n in self.outputs]
        temps = [f"Y{i}" for i in range(len(self.outputs))]
        lines += ["        " + ln for ln in _assignments(printer, out_exprs, temps, "C", constants)]
        lines.append("        return {" + ", ".join(f"{n!r}: Y{i}" for i, n in enumerate(self.outputs)) + "}")
        lines.append("    def memories():")
        lines.append("        return [" + ", ".join(mem) + "]")
        lines.append("    return step, memories")
        head = [f"def make({', '.join(['P%d' % i for i in range(len(self.params))] + mem + ['TN'])}):"]
        self.source = "\n".join(head + ["    " + c for c in constants] + lines) + "\n"
        scope = dict(_NAMESPACE)
        exec(compile(self.source, f"<native {kind}>", "exec"), scope)     # our own generated source
        self.make = scope["make"]

    def timing(self, values: list) -> tuple:
        """(period, offset) of a sampled block at the parameter values."""
        period, offset = self._timing(*values)
        return float(period), float(offset)


def _assignments(printer, exprs, targets, prefix, constants=None) -> list:
    """Lines computing exprs into targets at once (pre() values: all read before any is written).

    Common subexpressions of parameters only are appended to `constants` (computed once, when
    the block is reset) instead of being recomputed at every call."""
    if not exprs:
        return []
    temps = sp.numbered_symbols(f"_{prefix}")
    subs, reduced = sp.cse(exprs, symbols=temps)
    lines, hoisted = [], set()
    for sym, e in subs:
        printer._names[sym.name] = sym.name
        line = f"{sym.name} = {printer.doprint(e)}"
        if constants is not None and all(printer._names.get(f.name, "").startswith("P") or f.name in hoisted
                                         for f in e.free_symbols):
            hoisted.add(sym.name)
            constants.append(line)
        else:
            lines.append(line)
    values = [repr(float(e)) if e.is_Number else printer.doprint(e) for e in reduced]
    if len(targets) == 1:
        lines.append(f"{targets[0]} = {values[0]}")
    else:
        lines.append(f"{', '.join(targets)} = {', '.join(values)}")
    return lines


_CACHE: dict = {}


def compiled(cls) -> Compiled:
    """The compiled form of a block class (made once per class)."""
    c = _CACHE.get(cls)
    if c is None:
        c = _CACHE[cls] = Compiled(cls)
    return c


class NativeBlock:
    """A block of the block language behind the master's block protocol (cosim/master.py):
    `inputs`, `outputs`, `reset()`, `step(t, u) -> dict`. `step` is the generated function."""

    def __init__(self, block: Block, dt: float | None = None):
        if isinstance(block, type):
            block = block()
        if not isinstance(block, Block):
            raise BlockError(f"expected a block (an instance of a smarobot.models Block), got {block!r}")
        self.block = block
        self.code = compiled(type(block))
        self.inputs, self.outputs = self.code.inputs, self.code.outputs
        self.units = {n: p.unit for n, p in type(block).output_ports().items()}
        self.params = {n: block.param_value(n) for n in self.code.params}
        if dt is not None:
            self._check_grid(dt)
        self.reset()

    @property
    def kind(self) -> str:
        return type(self.block).__name__

    def _check_grid(self, dt: float):
        if not self.code.sampled:
            return
        period, offset = self.code.timing([self.params[n] for n in self.code.params])
        for name, value, least in ((PERIOD, period, 1), (OFFSET, offset, 0)):
            n = round(value / dt)
            if n < least or abs(value - n * dt) > SAMPLE_TOL * max(value, dt):
                what = "the master's step dt or a whole multiple of it" if name == PERIOD else \
                       "0 or a whole multiple of the master's step dt"
                raise BlockError(f"{self.kind}: {name} {value:g} s is not {what} (dt = {dt:g} s): the master "
                                 f"calls Python blocks only at its communication points")

    def reset(self):
        b, code = self.block, self.code
        values = [self.params[n] for n in code.params]
        starts = [0.0 if n == COUNTER else b.start_value(n) for n in code.memories]
        first = -math.inf
        if code.sampled:
            _, offset = code.timing(values)
            first = offset - SAMPLE_TOL * max(1.0, abs(offset))
        self.step, self._memories = code.make(*values, *starts, first)

    def memories(self) -> dict:
        """The block's memories now (after the last step), by name."""
        return dict(zip(self.code.memories, self._memories()))

    def vector(self, name: str) -> list:
        """A vector memory declared with vector(name, n, ...), as a list."""
        m = self.memories()
        out = []
        while f"{name}_{len(out)}" in m:
            out.append(m[f"{name}_{len(out)}"])
        if not out:
            raise BlockError(f"{self.kind} has no vector memory {name!r} (memories: {', '.join(m)})")
        return out

    def __repr__(self):
        return f"native({self.kind})"


def native(block, dt: float | None = None, **params) -> NativeBlock:
    """`block` (an instance or a class) compiled for the master; `params` override its parameters.
    With dt given, a sampled block's period is set to dt unless the instance or `params` set it."""
    cls = block if isinstance(block, type) else type(block)
    given = {} if isinstance(block, type) else block.param_values
    if dt is not None and PERIOD in cls.params and PERIOD not in params and PERIOD not in given:
        params[PERIOD] = dt
    return NativeBlock(with_params(block, params), dt)


__all__ = ["BlockError", "Compiled", "NativeBlock", "compiled", "native", "with_params"]
