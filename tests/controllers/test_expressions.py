"""The safe formula parser: arithmetic in t only, no code."""

import math

import pytest
import sympy as sp

from smarobot.controllers.expressions import T, ExpressionError, compile_expr, parse

REL = 1e-12


@pytest.mark.parametrize("text", [
    "__import__('os')", "t.real", "lambda: 1", "().__class__", "open('x')", "[1, 2]", "x + 1",
    "t if t else 1", "t == 1", "sin(t, key=1)", "1j", "True", "'a'", "1 +", "eval('1')", "t % 2",
])
def test_rejects(text):
    with pytest.raises(ExpressionError):
        parse(text)


def test_error_names_what_is_not_allowed():
    with pytest.raises(ExpressionError, match="'t.real'"):
        parse("t.real")
    with pytest.raises(ExpressionError, match="__import__"):
        parse("__import__('os')")


def test_rejects_non_strings():
    with pytest.raises(ExpressionError):
        parse(5)


def test_accepts_eq37_formula():
    f, df = compile_expr("750 + 100*sin(0.05*(t - 172))", derivatives=1)
    assert f(200.0) == pytest.approx(750 + 100 * math.sin(1.4), rel=REL)
    assert df(200.0) == pytest.approx(5.0 * math.cos(1.4), rel=REL)


def test_parse_gives_sympy():
    assert sp.simplify(parse("2*t**2 - t/4") - (2 * T**2 - T / 4)) == 0


def test_constants_and_functions():
    f, = compile_expr("pi + e + sqrt(4) + exp(0) + log(e) + atan(1) + tanh(0) + abs(-3) + max(t, 2) + min(t, 2)")
    assert f(5.0) == pytest.approx(math.pi + math.e + 2 + 1 + 1 + math.pi / 4 + 0 + 3 + 5 + 2, rel=REL)
    g, = compile_expr("-t + +t - cos(t) + tan(t)")
    assert g(0.3) == pytest.approx(-math.cos(0.3) + math.tan(0.3), rel=REL)


def test_second_derivative():
    f, df, ddf = compile_expr("3*t**3", derivatives=2)
    assert (f(2.0), df(2.0), ddf(2.0)) == pytest.approx((24.0, 36.0, 36.0), rel=REL)


@pytest.mark.parametrize("text, message", [
    ("10**10**7", "too large"),
    ("1/0", "not finite"),
    ("log(0)", "not finite"),
    ("sin()", "sin()"),
    ("1e300", "too large"),
])
def test_numbers_that_would_hang_or_be_infinite_are_rejected(text, message):
    with pytest.raises(ExpressionError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse(text)
