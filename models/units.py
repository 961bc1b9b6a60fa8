"""Unit strings in Modelica/FMI syntax, parsed into SI base-unit exponents.

A unit is written as in Modelica: factors joined by "." (product) and "/" (quotient),
integer exponents written after the symbol ("m2", "s-1"), parentheses for grouping,
and "1" for dimensionless, e.g. "W/(m2.K)", "N.m2", "V.s2/mm".

Two ports may be connected when their units have the same base exponents, factor and
offset; that is all the diagram checks. The parsed form also feeds the FMU's
<UnitDefinitions>, so every unit an FMU uses is declared with its <BaseUnit>.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from .errors import SmarobotError

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
MAX_EXPONENT = 99         # of a symbol ("m99") and of a base unit in the whole unit: FMI's <BaseUnit>
                          # exponents are 32-bit integers, and no physical unit comes near this


class UnitError(SmarobotError, ValueError):
    """A unit string that cannot be parsed."""


@dataclass(frozen=True)
class Unit:
    """Exponents of the SI base units, with factor and offset: value_SI = factor*value + offset."""

    exponents: tuple = (0,) * len(BASE)
    factor: float = 1.0
    offset: float = 0.0

    def __mul__(self, other: "Unit") -> "Unit":
        return Unit(tuple(a + b for a, b in zip(self.exponents, other.exponents)),
                    self.factor * other.factor)

    def __pow__(self, n: int) -> "Unit":
        return Unit(tuple(a * n for a in self.exponents), self.factor ** n)

    def same_as(self, other: "Unit") -> bool:
        return (self.exponents == other.exponents
                and math.isclose(self.factor, other.factor, rel_tol=1e-12)
                and math.isclose(self.offset, other.offset, abs_tol=1e-12))

    def base_unit_attributes(self) -> dict:
        """The attributes of an FMI <BaseUnit> element (zero exponents and unit factor omitted)."""
        attrs = {name: str(e) for name, e in zip(BASE, self.exponents) if e}
        if self.factor != 1.0:
            attrs["factor"] = repr(self.factor)
        if self.offset != 0.0:
            attrs["offset"] = repr(self.offset)
        return attrs


def _base(name: str) -> Unit:
    e = [0] * len(BASE)
    e[BASE.index(name)] = 1
    return Unit(tuple(e))


_KG, _M, _S, _A, _K, _MOL, _CD, _RAD = (_base(n) for n in BASE)
_ONE = Unit()

# Named units: base units, SI derived units and the few non-SI units this project uses.
_NAMED = {
    "kg": _KG, "m": _M, "s": _S, "A": _A, "K": _K, "mol": _MOL, "cd": _CD, "rad": _RAD,
    "g": Unit(_KG.exponents, 1e-3),
    "N": _KG * _M * _S ** -2,
    "Pa": _KG * _M ** -1 * _S ** -2,
    "J": _KG * _M ** 2 * _S ** -2,
    "W": _KG * _M ** 2 * _S ** -3,
    "C": _A * _S,
    "V": _KG * _M ** 2 * _S ** -3 * _A ** -1,
    "Ohm": _KG * _M ** 2 * _S ** -3 * _A ** -2,
    "Hz": _S ** -1,
    "min": Unit(_S.exponents, 60.0),
    "h": Unit(_S.exponents, 3600.0),
    "deg": Unit(_RAD.exponents, math.pi / 180.0),
    "degC": Unit(_K.exponents, 1.0, 273.15),
}
_PREFIX = {"p": 1e-12, "n": 1e-9, "u": 1e-6, "m": 1e-3, "c": 1e-2, "k": 1e3, "M": 1e6, "G": 1e9}
_TOKEN = re.compile(r"\s*(?:(?P<num>1)(?![0-9A-Za-z])|(?P<sym>[A-Za-z]+)(?P<exp>[+-]?\d+)?|(?P<op>[./()]))")


def _symbol(sym: str) -> Unit:
    if sym in _NAMED:
        return _NAMED[sym]
    if len(sym) > 1 and sym[0] in _PREFIX and sym[1:] in _NAMED and sym[1:] != "degC":
        u = _NAMED[sym[1:]]
        return Unit(u.exponents, u.factor * _PREFIX[sym[0]])
    raise UnitError(f"unknown unit symbol {sym!r}")


def parse_unit(text: str) -> Unit:
    """Parse a unit string; raise UnitError naming the string on failure."""
    tokens, pos = [], 0
    text = text.strip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            raise UnitError(f"cannot parse unit {text!r} at {text[pos:]!r}")
        tokens.append(m)
        pos = m.end()
    if not tokens:
        raise UnitError("empty unit string (use '1' for dimensionless)")
    try:
        unit, rest = _product(tokens, 0)
    except UnitError as e:
        raise UnitError(f"cannot parse unit {text!r}: {e}") from None
    except OverflowError:
        raise UnitError(f"unit {text!r}: its factor to SI is outside the range of a double") from None
    if rest != len(tokens):
        raise UnitError(f"cannot parse unit {text!r}: unexpected {tokens[rest].group(0).strip()!r}")
    for name, e in zip(BASE, unit.exponents):
        if abs(e) > MAX_EXPONENT:
            raise UnitError(f"unit {text!r}: exponent {e} of {name} is out of range (at most {MAX_EXPONENT} in "
                            f"magnitude)")
    if not (math.isfinite(unit.factor) and unit.factor != 0.0 and 1e-300 < abs(unit.factor) < 1e300):
        raise UnitError(f"unit {text!r}: its factor {unit.factor!r} to SI is outside the range of a double")
    if unit.offset and not (len(tokens) == 1 and tokens[0].group("sym") == "degC"):
        unit = Unit(unit.exponents, unit.factor)  # "degC/s" is a temperature difference rate
    return unit


def _product(tokens, i):
    unit, i = _factor(tokens, i)
    while i < len(tokens) and tokens[i].group("op") in (".", "/"):
        op = tokens[i].group("op")
        rhs, i = _factor(tokens, i + 1)
        unit = unit * (rhs if op == "." else rhs ** -1)
    return unit, i


def _factor(tokens, i):
    if i >= len(tokens):
        raise UnitError("unit ends early")
    tok = tokens[i]
    if tok.group("num"):
        return _ONE, i + 1
    if tok.group("sym"):
        u = _symbol(tok.group("sym"))
        digits = tok.group("exp") or "1"
        n = int(digits) if len(digits) <= 6 else 10 ** 6
        if abs(n) > MAX_EXPONENT:
            raise UnitError(f"exponent {digits} of {tok.group('sym')!r} is out of range (at most {MAX_EXPONENT} "
                            f"in magnitude)")
        return (u if n == 1 else Unit(u.exponents, u.factor) ** n), i + 1
    if tok.group("op") == "(":
        unit, i = _product(tokens, i + 1)
        if i >= len(tokens) or tokens[i].group("op") != ")":
            raise UnitError("missing ')'")
        return unit, i + 1
    raise UnitError(f"unexpected {tok.group(0).strip()!r}")
