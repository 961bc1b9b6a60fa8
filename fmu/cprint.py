"""The generated model's C: SymPy's C99 printer, narrowed to what the runtime provides, with the
project's functions, exact literals and shared subexpressions (fmu/codegen.py renders it into
the templates)."""

from __future__ import annotations

import contextlib
import math

import sympy as sp
from sympy.printing.c import C99CodePrinter

from smarobot.models.block import ModelError
from smarobot.models.equations import EXACT_INTEGER


class CPrinter(C99CodePrinter):
    """C99 with symbols mapped to array slots and compact ternaries for Piecewise."""

    def __init__(self, names: dict):
        super().__init__()
        self._names = names

    def with_names(self, extra: dict) -> "CPrinter":
        """This printer with more symbols mapped (the hoisted subexpressions' slots)."""
        return type(self)({**self._names, **extra})

    def _print_Symbol(self, expr):
        return self._names.get(expr) or super()._print_Symbol(expr)

    def _print_Function(self, expr):
        c_name = getattr(expr.func, "c_name", None)   # models/functions.py
        if c_name:
            return f"{c_name}({', '.join(self._print(a) for a in expr.args)})"
        return super()._print_Function(expr)

    # Numbers as doubles, exactly: an integer literal beyond 2^63 would wrap in C (10**20 * k gave 7.77e18),
    # and C divides integers in integer arithmetic. models/equations.py refuses those a double cannot hold.
    def _print_Integer(self, expr):
        n = int(expr)
        if abs(n) <= EXACT_INTEGER:
            return f"{n}.0"
        x = float(n)                          # OverflowError beyond 1.8e308: refused before printing
        if int(x) != n:
            raise ModelError(f"the integer {n} is not exact as a double (it would be {x!r})")
        return repr(x)

    def _print_Rational(self, expr):
        return self._double(float(expr), expr)

    def _print_Float(self, expr):
        return self._double(float(expr), expr)

    @staticmethod
    def _double(x: float, expr) -> str:
        if not math.isfinite(x):
            raise ModelError(f"the constant {expr} is outside the range of a double")
        text = repr(x)
        return text if ("." in text or "e" in text or "n" in text) else text + ".0"

    def _print_BooleanTrue(self, expr):      # a folded condition may hold literal booleans;
        return "1"                            # C99's true/false need <stdbool.h>

    def _print_BooleanFalse(self, expr):
        return "0"

    def _print_Piecewise(self, expr):
        if expr.args[-1].cond != sp.true:
            raise ValueError(f"Piecewise without a default branch cannot be compiled: {expr}")
        text = self._print(expr.args[-1].expr)
        for e, c in reversed(expr.args[:-1]):
            text = f"(({self._print(c)}) ? ({self._print(e)}) : ({text}))"
        return text


def node_types(expr) -> set:
    """The classes of expr's nodes, each shared subtree visited once: expr.has() walks the tree, which
    for a sampled update with substituted inputs is far larger than the expression's DAG."""
    seen, kinds, todo = set(), set(), [expr]
    while todo:
        e = todo.pop()
        if id(e) not in seen:
            seen.add(id(e))
            kinds.add(type(e))
            todo.extend(e.args)
    return {k for t in kinds for k in t.__mro__}


def prepared(expr: sp.Expr) -> sp.Expr:
    """Rewrite what C cannot print: Heaviside (from differentiating Min/Max), DiracDelta."""
    expr = sp.sympify(expr)
    kinds = node_types(expr)
    if sp.Derivative in kinds:   # of floor/ceiling (quantisers): zero almost everywhere
        expr = expr.replace(lambda e: isinstance(e, sp.Derivative) and e.expr.func in (sp.floor, sp.ceiling),
                            lambda e: sp.S.Zero)
        expr = expr.replace(lambda e: isinstance(e, sp.Subs), lambda e: e.doit())
        if expr.has(sp.Derivative):
            raise ValueError(f"cannot differentiate for the Jacobian: {expr.atoms(sp.Derivative)}")
    if sp.DiracDelta in kinds:
        expr = expr.replace(sp.DiracDelta, lambda *a: sp.S.Zero)
    if sp.Heaviside in kinds:
        expr = expr.replace(sp.Heaviside, lambda a, *rest: sp.Piecewise((1, a > 0), (0, True)))
    return expr


@contextlib.contextmanager
def printing(targets: list):
    """What cannot be printed (models/equations.py refuses it in a declaration; a derivative taken for
    the Jacobian may still hold it) as a one-line ModelError naming the targets."""
    try:
        yield
    except ModelError as e:
        raise ModelError(f"{c_targets(targets)}: {e}") from None
    except Exception as e:                 # noqa: BLE001 - SymPy's printer errors (PrintMethodNotImplementedError)
        raise ModelError(f"{c_targets(targets)}: cannot be printed as C ({' '.join(str(e).split())[:200]})") from None


def c_statements(printer: CPrinter, targets: list, exprs: list, indent: str = "    ") -> str:
    """`target = expr;` lines, sharing common subexpressions as local constants (errors: `printing`)."""
    with printing(targets):
        return c_statements_of(printer, targets, exprs, indent)


def c_targets(targets) -> str:
    shown = ", ".join(targets[:3]) + (f", ... ({len(targets)})" if len(targets) > 3 else "")
    return f"the C of {shown}"


def _cse(exprs: list) -> tuple:
    """SymPy's common subexpressions of the prepared expressions: (temporaries, reduced expressions)."""
    return sp.cse([prepared(e) for e in exprs], symbols=sp.numbered_symbols("s"), order="none")


def c_statements_of(printer: CPrinter, targets: list, exprs: list, indent: str = "    ") -> str:
    if not exprs:
        return ""
    subs, reduced = _cse(exprs)
    lines = [f"{indent}const double {s} = {printer.doprint(e)};" for s, e in subs]
    lines += [f"{indent}{t} = {printer.doprint(e)};" for t, e in zip(targets, reduced)]
    return "\n".join(lines)


def c_hoisted(printer: CPrinter, targets: list, exprs: list, fixed: set, slot: str, indent: str = "    ",
              each_indent: str = "        ") -> tuple:
    """c_statements in parts: (the common subexpressions that read only `fixed` symbols, as
    `slot[j] = ...;` lines; the statements of every target, reading those from slot; for each
    target the lines that compute it alone, `return ...;` last; the number of slots).

    With `fixed` the parameters, inputs and memories, the first part is constant while the solver
    integrates (it holds them), so it is computed once per solver call instead of at every stage;
    the third is what locating one indicator's crossing needs. The same subexpressions, printed
    alike, in the same order: every part gives the values c_statements gives, bit for bit."""
    if not exprs:
        return "", "", [], 0
    with printing(targets):
        subs, reduced = _cse(exprs)
        constant, names = set(), {}
        for sym, e in subs:
            if e.free_symbols <= (fixed | constant):
                constant.add(sym)
                names[sym] = f"{slot}[{len(names)}]"
        p = printer.with_names(names)
        first = [f"{indent}{names[sym]} = {p.doprint(e)};" for sym, e in subs if sym in constant]
        rest = [(sym, e, p.doprint(e)) for sym, e in subs if sym not in constant]
        results = [p.doprint(e) for e in reduced]
        statements = [f"{indent}const double {sym} = {text};" for sym, _, text in rest]
        statements += [f"{indent}{t} = {text};" for t, text in zip(targets, results)]
        each = []
        for e, text in zip(reduced, results):
            need = set(e.free_symbols)
            for sym, se, _ in reversed(rest):       # a temporary reads only earlier ones
                if sym in need:
                    need |= se.free_symbols
            lines = [f"{each_indent}const double {sym} = {t};" for sym, _, t in rest if sym in need]
            each.append("\n".join(lines + [f"{each_indent}return {text};"]))
        return "\n".join(first), "\n".join(statements), each, len(names)


def c_double(x, missing: str = "0.0") -> str:
    if x is None:
        return missing
    x = float(x)
    if x == float("inf"):
        return "INFINITY"
    if x == float("-inf"):
        return "-INFINITY"
    return repr(x) if ("." in repr(x) or "e" in repr(x)) else repr(x) + ".0"


def c_string(s: str) -> str:
    """A C string literal of any text: printable ASCII as is (backslash, double quote and
    question mark escaped, the last against trigraphs), every other byte of its UTF-8 as a
    3-digit octal escape."""
    out = []
    for b in s.encode("utf-8"):
        ch = chr(b)
        if ch in '\\"?':
            out.append("\\" + ch)
        elif 0x20 <= b < 0x7F:
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def xml_number(x) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise ModelError(f"cannot write {x} into modelDescription.xml (a finite number is expected)")
    return repr(x)
