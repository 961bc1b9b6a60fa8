"""What a block equation may be: an expression both printers (fmu/codegen.py's C, cosim/blocks.py's
Python) print exactly, or a one-line refusal saying why.

`as_expression(value)` takes what deriv(), output(), update() or an event returned for one
name: a SymPy expression or a real number (int, float, NumPy scalar). Anything else is refused
without being converted: a string is never passed to sympify (which would evaluate it as Python
code), nor an object with its own _sympy_ method.

`problem(expr)` walks the expression (each shared subtree once) and returns why it cannot be
compiled, or None:

* node kinds outside ALLOWED (the arithmetic, the C99 math functions both printers share,
  Piecewise with a default branch and its conditions, pi and E, models/functions.py's own):
  an unknown SymPy Function, an Integral, a Derivative, a Matrix, Mod (C's fmod and Python's %
  differ for negative numbers), an imaginary unit;
* constants that are not finite (nan, oo, zoo) or outside the range of a double (a Float of
  1e400, an integer beyond 1.8e308, a non-zero Float below 1e-308 that would be 0);
* an integer beyond 2^53 that a double does not hold exactly (C prints every integer as a
  double; 2**64 is exact and allowed, 10**20 + 1 is not).
"""

from __future__ import annotations

import math
import numbers

import sympy as sp
from sympy.core.function import AppliedUndef
from sympy.core.relational import Relational
from sympy.functions.elementary.piecewise import ExprCondPair
from sympy.logic.boolalg import And, BooleanFalse, BooleanTrue, Not, Or, Xor

from .functions import CUSTOM_FUNCTIONS

EXACT_INTEGER = 2 ** 53           # every integer up to this is a double; beyond, only some are

_FUNCTIONS = (sp.exp, sp.log, sp.sin, sp.cos, sp.tan, sp.asin, sp.acos, sp.atan, sp.atan2, sp.sinh, sp.cosh,
              sp.tanh, sp.asinh, sp.acosh, sp.atanh, sp.Abs, sp.sign, sp.floor, sp.ceiling, sp.erf, sp.erfc,
              sp.Min, sp.Max, sp.Heaviside)
ALLOWED = (sp.Symbol, sp.Add, sp.Mul, sp.Pow, sp.Piecewise, ExprCondPair, Relational, And, Or, Not, Xor, sp.ITE,
           BooleanTrue, BooleanFalse, *_FUNCTIONS, *(f for f in CUSTOM_FUNCTIONS.values() if isinstance(f, type)))
ALLOWED_NAMES = ("+ - * / **, exp, log, sin, cos, tan, asin, acos, atan, atan2, sinh, cosh, tanh, asinh, acosh, "
                 "atanh, Abs, sign, floor, ceiling, erf, erfc, Min, Max, Heaviside, Piecewise with "
                 "a default (True) branch, pi, E and " + ", ".join(CUSTOM_FUNCTIONS))


class NotAnExpression(ValueError):
    """A value returned for an equation that is not a SymPy expression or a real number."""


def as_expression(value):
    """`value` as a SymPy object without evaluating anything: a SymPy Basic as is, a real number as
    a SymPy number; anything else (a string above all) raises NotAnExpression."""
    if isinstance(value, sp.Basic):
        return value
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        raise NotAnExpression(f"is a bool ({value!r}); give a number or a SymPy expression")
    if isinstance(value, (str, bytes)):
        raise NotAnExpression(f"is a string ({_short(value)}); give a SymPy expression (strings are not parsed: "
                              f"SymPy would evaluate them as Python code)")
    if isinstance(value, numbers.Integral):
        return sp.Integer(int(value))
    if isinstance(value, numbers.Real):
        v = float(value)
        if not math.isfinite(v):
            raise NotAnExpression(f"is {v!r}, not a finite number")
        return sp.Float(v)
    raise NotAnExpression(f"is a {type(value).__name__} ({_short(value)}), not an expression; give a number or a "
                          f"SymPy expression of the block's symbols")


def _short(value, limit: int = 40) -> str:
    try:
        text = repr(value)
    except Exception:                   # noqa: BLE001 - an object whose repr raises, or a huge integer
        text = f"a {type(value).__name__}"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _digits(n: int) -> str:
    n = abs(int(n))
    return f"an integer of {len(str(n))} digits" if n >= 10 ** 30 else str(n)


def _number_problem(e) -> str | None:
    if e is sp.nan or e is sp.zoo or e in (sp.oo, -sp.oo):
        return f"the constant {e}, which is not a finite number"
    if isinstance(e, sp.Integer):
        n = int(e)
        if abs(n) > EXACT_INTEGER:
            try:
                exact = int(float(n)) == n
            except OverflowError:
                return f"{_digits(n)}, beyond the range of a double (1.8e308)"
            if not exact:
                return (f"the integer {_digits(n)}, which exceeds 2^53 and a double does not hold exactly (it would "
                        f"be {float(n)!r}); write it as a float if that is meant")
        return None
    if isinstance(e, sp.Rational):      # p/q: printed as the double nearest to it
        for part in (e.p, e.q):
            if abs(part) > EXACT_INTEGER:
                try:
                    float(part)
                except OverflowError:
                    return f"the fraction {_short(e)} with {_digits(part)}, beyond the range of a double"
        v = float(e)
        if not math.isfinite(v) or v == 0.0:
            return f"the fraction {_short(e)}, outside the range of a double"
        return None
    if isinstance(e, sp.Float):
        v = float(e)
        if not math.isfinite(v):
            return f"the constant {_short(e)}, beyond the range of a double (1.8e308)"
        if v == 0.0 and e != 0:
            return f"the constant {_short(e)}, below the range of a double (it would be 0)"
        return None
    if e is sp.pi or e is sp.E:
        return None
    return f"the constant {_short(e)} ({type(e).__name__})"


def problem(expr) -> str | None:
    """Why `expr` cannot be compiled exactly (see the module docstring), or None."""
    seen, todo = set(), [expr]
    while todo:
        e = todo.pop()
        if id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, sp.Number) or isinstance(e, sp.NumberSymbol) or e is sp.zoo or e is sp.nan:
            why = _number_problem(e)
            if why:
                return f"uses {why}"
            continue
        if e is sp.I or isinstance(e, sp.core.numbers.ImaginaryUnit):
            return "uses the imaginary unit I (a complex value); equations are real"
        if isinstance(e, sp.MatrixBase) or isinstance(e, sp.MatrixExpr):
            return f"is a matrix ({_short(e)}); give one expression per name"
        if isinstance(e, AppliedUndef):
            return (f"uses the function {e.func.__name__}, which SymPy does not define and neither C nor Python "
                    f"can evaluate (allowed: {ALLOWED_NAMES})")
        if isinstance(e, sp.Piecewise) and e.args[-1].cond != sp.true:
            return (f"uses a Piecewise without a default branch ({_short(e, 60)}): its value where no condition "
                    f"holds is undefined; end it with (value, True)")
        if not isinstance(e, ALLOWED):
            kind = getattr(getattr(e, "func", None), "__name__", type(e).__name__)
            return f"uses {kind} ({_short(e, 60)}), which cannot be compiled to C (allowed: {ALLOWED_NAMES})"
        todo.extend(e.args)
    return None


_LITERAL = (ExprCondPair, sp.Piecewise)


def replace_literally(expr, subs: dict):
    """expr with symbols replaced (xreplace), Piecewise and their (expr, cond) pairs rebuilt without
    folding or collapsing, relations without canonicalisation; shared subtrees done once."""
    memo = {}

    def walk(node):
        if node in subs:
            return subs[node]
        if not node.args:
            return node
        key = id(node)
        hit = memo.get(key)
        if hit is not None:
            return hit[1]
        args = tuple(walk(a) for a in node.args)
        if args == node.args:
            new = node
        elif isinstance(node, _LITERAL):
            new = sp.Basic.__new__(type(node), *args)
        elif isinstance(node, Relational):
            new = node.func(*args, evaluate=False)
        else:
            new = node.func(*args)
        memo[key] = (node, new)          # node kept alive: its id stays unique
        return new

    return walk(expr)
