"""Safe arithmetic expressions in t from scenario files, turned into SymPy (no eval).

Allowed: numbers, t, pi, e, + - * / ** and unary minus, and the functions sin, cos, tan,
exp, log, sqrt, abs, min, max, atan, tanh.
"""

from __future__ import annotations

import ast

import sympy as sp
from smarobot.models.errors import SmarobotError

T = sp.Symbol("t", real=True)
_FUNCS = {"sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "exp": sp.exp, "log": sp.log, "sqrt": sp.sqrt,
          "abs": sp.Abs, "min": sp.Min, "max": sp.Max, "atan": sp.atan, "tanh": sp.tanh}
_NAMES = {"t": T, "pi": sp.pi, "e": sp.E}
_BINOPS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
           ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a**b}


class ExpressionError(SmarobotError, ValueError):
    pass


def parse(text: str) -> sp.Expr:
    """The SymPy expression of `text`; ExpressionError names what is not allowed."""
    if not isinstance(text, str):
        raise ExpressionError(f"expected an expression string, got {text!r}")
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as e:
        raise ExpressionError(f"cannot parse {text!r}: {e.msg}") from None
    return _convert(tree.body, text)


def _convert(node, text):
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        if abs(node.value) > 1e15:
            raise ExpressionError(f"the number {node.value!r} in {text!r} is too large")
        return sp.Float(node.value) if isinstance(node.value, float) else sp.Integer(node.value)
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        left, right = _convert(node.left, text), _convert(node.right, text)
        if isinstance(node.op, ast.Pow) and right.is_number and abs(float(right)) > 64:
            raise ExpressionError(f"the exponent {right} in {text!r} is too large (at most 64)")
        value = _BINOPS[type(node.op)](left, right)
        if value.is_number and not value.is_finite:
            raise ExpressionError(f"{ast.unparse(node)!r} in {text!r} is not finite")
        return value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _convert(node.operand, text)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCS and not node.keywords:
        args = [_convert(a, text) for a in node.args]
        try:
            value = _FUNCS[node.func.id](*args)
        except (TypeError, ValueError) as e:
            raise ExpressionError(f"{ast.unparse(node)!r} in {text!r}: {e}") from None
        if value.is_number and not value.is_finite:
            raise ExpressionError(f"{ast.unparse(node)!r} in {text!r} is not finite")
        return value
    what = ast.unparse(node) if hasattr(ast, "unparse") else type(node).__name__
    raise ExpressionError(f"{what!r} is not allowed in {text!r} (use t, numbers, + - * / **, "
                          f"{', '.join(_FUNCS)})")


def with_derivatives(text: str, derivatives: int = 0) -> list:
    """SymPy expressions in T: the formula and its first `derivatives` derivatives (validated by parse)."""
    exprs = [parse(text)]
    for _ in range(derivatives):
        # derivatives of abs/min/max: Heaviside and DiracDelta, which math cannot evaluate
        d = sp.diff(exprs[-1], T).replace(sp.DiracDelta, lambda *a: sp.S.Zero)
        exprs.append(d.replace(sp.Heaviside, lambda x, *rest: sp.Piecewise((1, x > 0), (0, True))))
    return exprs


def compile_expr(text: str, derivatives: int = 0):
    """A list of float functions of t: the expression and its first `derivatives` derivatives."""
    return [sp.lambdify(T, e, modules=["math", {"sign": lambda x: (x > 0) - (x < 0)}])
            for e in with_derivatives(text, derivatives)]
