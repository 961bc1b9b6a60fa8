import math

import pytest

from smarobot.models.units import UnitError, parse_unit


@pytest.mark.parametrize("text, exponents, factor", [
    ("m", {"m": 1}, 1.0),
    ("mm", {"m": 1}, 1e-3),
    ("N.m2", {"kg": 1, "m": 3, "s": -2}, 1.0),
    ("W/(m2.K)", {"kg": 1, "s": -3, "K": -1}, 1.0),
    ("J/(kg.K)", {"m": 2, "s": -2, "K": -1}, 1.0),
    ("V.s2/mm", {"kg": 1, "m": 1, "s": -1, "A": -1}, 1e3),
    ("1/s", {"s": -1}, 1.0),
    ("kg/mm3", {"kg": 1, "m": -3}, 1e9),
    ("GPa", {"kg": 1, "m": -1, "s": -2}, 1e9),
    ("deg", {"rad": 1}, math.pi / 180),
    ("Ohm", {"kg": 1, "m": 2, "s": -3, "A": -2}, 1.0),
])
def test_parse(text, exponents, factor):
    u = parse_unit(text)
    names = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
    assert dict((n, e) for n, e in zip(names, u.exponents) if e) == exponents
    assert u.factor == pytest.approx(factor, rel=1e-12)


def test_celsius_has_offset_and_its_rate_does_not():
    assert parse_unit("degC").offset == 273.15
    assert parse_unit("degC/s").offset == 0.0
    assert parse_unit("degC").base_unit_attributes() == {"K": "1", "offset": "273.15"}


def test_same_as_compares_dimension_factor_and_offset():
    assert parse_unit("N.m").same_as(parse_unit("J"))
    assert not parse_unit("mm").same_as(parse_unit("m"))
    assert not parse_unit("degC").same_as(parse_unit("K"))


@pytest.mark.parametrize("text, fragment", [
    ("furlong", "unknown unit symbol 'furlong'"),
    ("m/(s", "missing ')'"),
    ("", "empty unit string"),
    ("m..s", "cannot parse unit 'm..s'"),
])
def test_errors_name_the_unit(text, fragment):
    with pytest.raises(UnitError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        parse_unit(text)
