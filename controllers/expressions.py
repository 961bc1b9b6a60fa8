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

import sympy as sp
from smarobot.models.errors import SmarobotError

T = sp.Symbol("t", real=True)
MAX_LENGTH = 1000            # characters
MAX_DEPTH = 32               # nested operations and calls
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


def with_derivatives(text: str, derivatives: int = 0) -> list:
    """SymPy expressions in T: the formula and its first `derivatives` derivatives (validated by parse)."""
    exprs = [parse(text)]
    for _ in range(derivatives):
        # derivatives of abs/min/max: Heaviside and DiracDelta, which math cannot evaluate
        d = sp.diff(exprs[-1], T).replace(sp.DiracDelta, lambda *a: sp.S.Zero)
        exprs.append(d.replace(sp.Heaviside, lambda x, *rest: sp.Piecewise((1, x > 0), (0, True))))
    return exprs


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
    import numpy as np

    times = np.asarray(times, dtype=float)
    out = []
    for k, e in enumerate(with_derivatives(text, derivatives)):
        f = sp.lambdify(T, e, modules=["numpy"])
        with np.errstate(all="ignore"):
            try:
                v = np.broadcast_to(np.asarray(f(times)), times.shape)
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
