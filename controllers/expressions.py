"""Safe arithmetic expressions in t from scenario files, turned into SymPy (no eval).

Allowed: numbers, t, pi, e, + - * / ** and unary minus, and the functions sin, cos, tan,
exp, log, sqrt, abs, min, max, atan, tanh. A formula is at most MAX_LENGTH characters and
MAX_DEPTH levels deep; numbers above 1e15 and constant exponents above 64 are rejected
(they would hang SymPy or overflow).

Evaluation is guarded: a value that is not a finite real number (1/(t-5) at t = 5,
exp(exp(exp(t))) once it overflows, sqrt of a negative number) raises ExpressionError
naming the formula and the time, never ZeroDivisionError or OverflowError. `evaluate`
computes a formula on a whole time grid at once, so a scenario can be checked before it runs.
"""

from __future__ import annotations

import ast
import math
from functools import lru_cache

import numpy as np
import sympy as sp

from smarobot.models.errors import SmarobotError

T = sp.Symbol("t", real=True)
MAX_LENGTH = 1000            # characters
MAX_DEPTH = 32               # nested operations and calls
MAX_NODES = 5_000           # nodes of the formula and of each derivative the runner takes, written out
MAX_WORK = 2_000_000_000     # nodes x time-grid points of a formula evaluated on a run's grid (a few seconds)
MAX_MINMAX_ARGS = 8          # arguments of one min or max call (SymPy compares every pair of them)
MAX_MINMAX_TOTAL = 24        # arguments of all min and max calls of a formula together
CHUNK = 1 << 16              # time points evaluated at once
_FUNCS = {"sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "exp": sp.exp, "log": sp.log, "sqrt": sp.sqrt,
          "abs": sp.Abs, "min": sp.Min, "max": sp.Max, "atan": sp.atan, "tanh": sp.tanh}
_NAMES = {"t": T, "pi": sp.pi, "e": sp.E}
_BINOPS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
           ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a**b}
_ORDER = ("", "the first derivative of ", "the second derivative of ")


class ExpressionError(SmarobotError, ValueError):
    """A formula that is not allowed, or a value that is not finite; `text` is the formula and
    `t` the time of a failed evaluation (None at parse time)."""
    def __init__(self, message: str, text: str | None = None, t: float | None = None):
        super().__init__(message)
        self.text, self.t = text, t


def parse(text: str) -> sp.Expr:
    """The SymPy expression of `text`; ExpressionError names what is not allowed."""
    if not isinstance(text, str):
        raise ExpressionError(f"expected an expression string, got {text!r}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"the formula is {len(text)} characters long (at most {MAX_LENGTH})", text)
    try:
        tree = ast.parse(text, mode="eval")
    except (SyntaxError, ValueError) as e:          # ValueError: a NUL character
        raise ExpressionError(f"cannot parse {text!r}: {getattr(e, 'msg', None) or e}", text) from None
    except (RecursionError, MemoryError):
        raise ExpressionError(f"{text[:40]!r}... is nested too deeply (at most {MAX_DEPTH} levels)", text) from None
    calls = [len(n.args) for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
             and n.func.id in ("min", "max")]
    # SymPy compares every pair of a call's arguments symbolically (a 30-argument max: minutes); many small
    # calls are cheap (ten two-argument ramps check in 0.3 s), so each call and their sum are bounded apart
    if calls and max(calls) > MAX_MINMAX_ARGS:
        raise ExpressionError(f"{_clip(text)} has a min or max of {max(calls)} arguments (at most "
                              f"{MAX_MINMAX_ARGS} in one call)", text)
    if sum(calls) > MAX_MINMAX_TOTAL:
        raise ExpressionError(f"{_clip(text)} gives min and max {sum(calls)} arguments in all (at most "
                              f"{MAX_MINMAX_TOTAL})", text)
    return _convert(tree.body, text, 0)


def _finite(value, node, text):
    if value.is_number:
        try:
            why = "" if value.is_finite is not False and math.isfinite(float(value)) else "is not finite"
        except OverflowError:                        # an integer beyond float
            why = "is not finite"
        except TypeError:                            # a complex number
            why = "is not a real number"
        if why:
            raise ExpressionError(f"{ast.unparse(node)!r} in {text!r} {why}", text)
    return value


def _convert(node, text, depth):
    if depth > MAX_DEPTH:
        raise ExpressionError(f"{text[:40]!r}... is nested too deeply (at most {MAX_DEPTH} levels)", text)
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        if abs(node.value) > 1e15:
            raise ExpressionError(f"the number {node.value!r} in {text!r} is too large", text)
        return sp.Float(node.value) if isinstance(node.value, float) else sp.Integer(node.value)
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        left, right = _convert(node.left, text, depth + 1), _convert(node.right, text, depth + 1)
        if isinstance(node.op, ast.Pow) and right.is_number and abs(float(right)) > 64:
            raise ExpressionError(f"the exponent {right} in {text!r} is too large (at most 64)", text)
        return _finite(_BINOPS[type(node.op)](left, right), node, text)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _convert(node.operand, text, depth + 1)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCS and not node.keywords:
        args = [_convert(a, text, depth + 1) for a in node.args]
        try:
            value = _FUNCS[node.func.id](*args)
        except (TypeError, ValueError) as e:
            raise ExpressionError(f"{ast.unparse(node)!r} in {text!r}: {e}", text) from None
        return _finite(value, node, text)
    what = ast.unparse(node) if hasattr(ast, "unparse") else type(node).__name__
    raise ExpressionError(f"{what!r} is not allowed in {text!r} (use t, numbers, + - * / **, "
                          f"{', '.join(_FUNCS)})", text)


def tree_size(expr) -> int:
    """The number of nodes of `expr` written out as a tree (what printing and lambdify see), counted
    over its DAG (each shared subtree once, so a huge tree costs no more than its DAG)."""
    memo = {}

    def size(e):
        key = id(e)
        if key not in memo:
            memo[key] = 1 + sum(size(a) for a in e.args)
        return memo[key]
    return _iterative(size, expr, memo)


def _iterative(f, expr, memo):
    """f(expr) with memo filled bottom-up first (no deep recursion on deep trees)."""
    order, todo, seen = [], [expr], set()
    while todo:
        e = todo.pop()
        if id(e) in seen:
            continue
        seen.add(id(e))
        order.append(e)
        todo.extend(e.args)
    keep = order                      # the ids stay valid while the nodes are referenced here
    for e in reversed(order):
        f(e)
    del keep
    return f(expr)


_FUNCTION_NODES = (sp.sin, sp.cos, sp.tan, sp.exp, sp.log, sp.atan, sp.tanh)


def derivative_size(expr) -> int:
    """An estimate, from `expr` alone and in time linear in its DAG, of the tree size of its derivative
    in T as SymPy writes it. It over-counts a little: a product of k factors gives k terms of k - 1
    factors each, and a min or max of k arguments compares each argument with the others (the
    shapes whose derivatives grow fastest)."""
    sizes, memo = {}, {}

    def s(e):
        key = id(e)
        if key not in sizes:
            sizes[key] = 1 + sum(s(a) for a in e.args)
        return sizes[key]

    def d(e):
        key = id(e)
        if key in memo:
            return memo[key]
        if not e.args:
            out = 1
        elif isinstance(e, sp.Add):
            out = 1 + sum(d(a) for a in e.args)
        elif isinstance(e, sp.Mul):
            out = 1 + sum(1 + d(a) + s(e) - s(a) for a in e.args)
        elif isinstance(e, sp.Pow):
            base, exp = e.args
            out = s(e) + d(base) + 4 if exp.is_number else 2 * s(e) + d(base) + d(exp) + 6
        elif isinstance(e, (sp.Min, sp.Max)):
            out = 1 + sum(d(a) for a in e.args) + 2 * len(e.args) * s(e)
        elif isinstance(e, sp.Piecewise):
            out = 1 + sum(d(c.expr) + s(c.cond) + 1 for c in e.args)
        elif isinstance(e, (sp.Abs, *_FUNCTION_NODES)):
            out = 2 * s(e) + d(e.args[0]) + 4
        elif isinstance(e, (sp.core.relational.Relational, sp.logic.boolalg.Boolean)):
            out = s(e)
        else:
            out = 2 * s(e) + sum(d(a) for a in e.args) + 4
        memo[key] = out
        return out

    order, todo, seen = [], [expr], set()
    while todo:
        e = todo.pop()
        if id(e) not in seen:
            seen.add(id(e))
            order.append(e)
            todo.extend(e.args)
    for e in reversed(order):         # bottom-up: no deep recursion
        s(e)
        d(e)
    return d(expr)


def with_derivatives(text: str, derivatives: int = 0) -> list:
    """SymPy expressions in T: the formula and its first `derivatives` derivatives (validated by parse).

    Budget: the formula and each derivative have at most MAX_NODES nodes written out as a tree; each
    derivative's size is estimated (derivative_size) before SymPy computes it, so a formula whose
    derivatives would explode (a max of 30 arguments, a product of 30 factors) is refused at once
    instead of keeping the check busy for minutes."""
    return list(_with_derivatives(text, derivatives))


@lru_cache(maxsize=128)
def _with_derivatives(text: str, derivatives: int) -> tuple:
    exprs = [parse(text)]
    n = tree_size(exprs[0])
    if n > MAX_NODES:
        raise ExpressionError(f"{_clip(text)} has {n} nodes written out (at most {MAX_NODES})", text)
    for k in range(derivatives):
        estimate = derivative_size(exprs[-1])
        if estimate > MAX_NODES:
            raise ExpressionError(f"{_ORDER[k + 1]}{_clip(text)} would have about {estimate} nodes (at most "
                                  f"{MAX_NODES}; the runner takes two derivatives of a reference formula: min or max "
                                  f"of many arguments and long products grow fastest)", text)
        # derivatives of abs/min/max: Heaviside and DiracDelta, which math cannot evaluate
        d = sp.diff(exprs[-1], T).replace(sp.DiracDelta, lambda *a: sp.S.Zero)
        d = d.replace(sp.Heaviside, lambda x, *rest: sp.Piecewise((1, x > 0), (0, True)))
        n = tree_size(d)
        if n > MAX_NODES:
            raise ExpressionError(f"{_ORDER[k + 1]}{_clip(text)} has {n} nodes written out (at most {MAX_NODES})",
                                  text)
        exprs.append(d)
    return tuple(exprs)


def _clip(text: str) -> str:
    return repr(text) if len(text) <= 60 else repr(text[:57] + "...")


def _not_finite(text, order, t, value="") -> ExpressionError:
    got = f" ({value})" if value else ""
    return ExpressionError(f"{_ORDER[order]}{text!r} is not a finite number at t = {t:g} s{got}", text, t)


def _guarded(f, text, order):
    def value(t):
        try:
            v = f(t)
        except (ArithmeticError, ValueError, TypeError) as e:   # 1/0, overflow, a math domain error
            raise _not_finite(text, order, t, str(e)) from None
        if v.__class__ is not float:
            if isinstance(v, complex) or not isinstance(v, (int, float)):
                raise _not_finite(text, order, t, f"got {v!r}")
            v = float(v)
        if v - v != 0.0:                                         # inf or nan, without a function call
            raise _not_finite(text, order, t)
        return v
    return value


def compile_expr(text: str, derivatives: int = 0):
    """A list of float functions of t: the expression and its first `derivatives` derivatives.
    Each raises ExpressionError (naming the formula and t) for a value that is not finite."""
    return [_guarded(sp.lambdify(T, e, modules=["math", {"sign": lambda x: (x > 0) - (x < 0)}]), text, k)
            for k, e in enumerate(with_derivatives(text, derivatives))]


def evaluate(text: str, times, derivatives: int = 0) -> list:
    """The expression and its first `derivatives` derivatives on an array of times (NumPy, at
    once); ExpressionError names the first time where one is not a finite real number."""
    times = np.asarray(times, dtype=float)
    exprs = with_derivatives(text, derivatives)
    work = sum(tree_size(e) for e in exprs) * times.size
    if work > MAX_WORK:
        raise ExpressionError(f"{_clip(text)} and its {derivatives} derivatives on {times.size} time points are "
                              f"{work:.3g} node evaluations (at most {MAX_WORK:.0e}): shorten the run, lengthen dt or "
                              f"simplify the formula", text)
    out = []
    for k, e in enumerate(exprs):
        f = sp.lambdify(T, e, modules=["numpy"])
        with np.errstate(all="ignore"):
            try:                        # in chunks: the temporaries of a long grid stay small
                v = np.concatenate([np.broadcast_to(np.asarray(f(c)), c.shape)
                                    for c in np.array_split(times, max(1, -(-times.size // CHUNK)))]) \
                    if times.size else np.asarray(f(times))
                v = np.broadcast_to(v, times.shape)
            except (ArithmeticError, ValueError, TypeError) as err:  # a Python integer beyond float
                raise _not_finite(text, k, float(times[0]) if times.size else 0.0, str(err)) from None
        if np.iscomplexobj(v) or v.dtype == object:
            v = np.array([complex(x) for x in v.ravel()]).reshape(v.shape)
            bad = np.flatnonzero(v.imag != 0)
            if bad.size:
                raise _not_finite(text, k, float(times[bad[0]]), f"complex {v[bad[0]]}")
            v = v.real
        v = v.astype(float)
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise _not_finite(text, k, float(times[bad[0]]), f"{v[bad[0]]}")
        out.append(v)
    return out
