"""The flat model spec: what a Diagram compiles to and what the FMU exporter and the
Python reference simulator both consume.

Every expression is written in the symbols of parameters, inputs, continuous states,
memories and `time` only; the connections have been substituted away. State events are
`Event`s (zero crossings), time events of sampled blocks are `Clock`s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import sympy as sp
from sympy.core.basic import Basic
from sympy.core.containers import Tuple
from sympy.functions.elementary.piecewise import ExprCondPair

from .block import TIME, symbol


@dataclass
class Variable:
    """One named model variable; `expr` is set for derivatives, outputs and locals."""

    name: str
    kind: str            # parameter | input | state | memory | output | local
    unit: str = "1"
    description: str = ""
    start: float | None = None
    min: float | None = None
    max: float | None = None
    expr: sp.Expr | None = None      # outputs and locals: the value; states: the derivative
    tunable: bool = False            # parameters: changeable during the simulation (Param.tunable)

    @property
    def symbol(self) -> sp.Symbol:
        return symbol(self.name)


@dataclass
class Event:
    """A zero-crossing indicator and the updates it fires (values use pre() semantics)."""

    name: str
    indicator: sp.Expr
    direction: int
    updates: dict = field(default_factory=dict)   # variable name -> expression


@dataclass
class Clock:
    """A sampled block's clock: it ticks at offset + k period (k = 0, 1, ...).

    At a tick every update is evaluated with the values from just before it (pre()) and
    all are assigned at once; `counter` (a memory, the number of ticks so far) is among the
    updates, incremented by one. `period` and `offset` are expressions in parameters.
    """

    name: str
    period: sp.Expr
    offset: sp.Expr
    counter: str
    updates: dict = field(default_factory=dict)   # variable name -> expression


@dataclass
class FlatModel:
    name: str
    description: str = ""
    params: list = field(default_factory=list)
    inputs: list = field(default_factory=list)
    states: list = field(default_factory=list)
    memories: list = field(default_factory=list)
    outputs: list = field(default_factory=list)
    locals: list = field(default_factory=list)
    events: list = field(default_factory=list)
    clocks: list = field(default_factory=list)       # Clock: the sampled blocks' sample instants
    experiment: dict = field(default_factory=dict)   # start_time, stop_time, step_size

    time = TIME

    @cached_property
    def by_name(self) -> dict:
        return {v.name: v for v in self.variables()}

    def variables(self):
        for group in (self.params, self.inputs, self.states, self.memories, self.outputs, self.locals):
            yield from group

    def variable(self, name: str) -> Variable:
        try:
            return self.by_name[name]
        except KeyError:
            raise KeyError(f"model {self.name!r} has no variable {name!r}") from None

    def derivatives(self) -> list:
        return [v.expr for v in self.states]

    def jacobian(self):
        """Symbolic d(derivatives, outputs)/d(states, inputs): rows, columns, matrix. A Piecewise is
        differentiated branch by branch, its conditions kept as they are (`_BranchWise`)."""
        rows = [v.expr for v in self.states] + [v.expr for v in self.outputs]
        cols = [v.symbol for v in self.states] + [v.symbol for v in self.inputs]
        if not rows or not cols:
            return rows, cols, sp.zeros(len(rows), len(cols))
        jac = sp.Matrix([_branchwise(e) for e in rows]).jacobian(cols)
        return rows, cols, jac.applyfunc(lambda e: _branchwise(e, sp.Piecewise))


class _BranchWise(sp.Piecewise):
    """A Piecewise whose derivative is taken branch by branch, d/dx Piecewise((e_i, c_i)) =
    Piecewise((de_i/dx, c_i)), as sympy's own, without rebuilding the pairs: sympy re-folds every
    condition that contains a Piecewise (the loop's clips and stops) each time it makes a pair,
    which made the loop FMU's Jacobian 14 s of SymPy instead of 0.5 s. Only `jacobian` sees it: the
    matrix it returns holds plain Piecewise."""

    def _eval_derivative(self, x):
        pairs = [Tuple.__new__(ExprCondPair, sp.diff(e, x), c) for e, c in self.args]
        if all(p.expr == pairs[0].expr for p in pairs):
            return pairs[0].expr                  # the branches agree (often all 0): no Piecewise
        return Basic.__new__(_BranchWise, *pairs)


def _branchwise(expr, cls=_BranchWise):
    """`expr` with every Piecewise a `cls` (_BranchWise, or back to Piecewise), its pairs and
    conditions reused as they are."""
    if not expr.args:
        return expr
    args = tuple(_branchwise(a, cls) for a in expr.args)
    if isinstance(expr, sp.Piecewise):
        return Basic.__new__(cls, *(Tuple.__new__(ExprCondPair, *a.args) for a in args))
    if isinstance(expr, ExprCondPair):
        return Tuple.__new__(ExprCondPair, *args)
    if all(a is b for a, b in zip(args, expr.args)):
        return expr
    return expr.func(*args)
