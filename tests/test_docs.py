"""docs/model.md lists every parameter of every catalog model with the code's value and unit."""

import re
from pathlib import Path

import pytest

from smarobot.fmu.codegen import SOLVER_PARAMS
from smarobot.models.catalog import CATALOG, resolve

DOC = Path(__file__).resolve().parents[1] / "docs" / "model.md"


def documented() -> dict:
    rows = {}
    for line in DOC.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 4 and re.fullmatch(r"-?[\d.]+(e[+-]?\d+)?", cells[-3] if len(cells) == 5 else cells[1]):
            if len(cells) == 5:              # diagram | parameter | value | unit | source
                rows[(cells[0], cells[1])] = (float(cells[2]), cells[3], cells[4])
            else:                            # parameter | value | unit | source
                rows[("*", cells[0])] = (float(cells[1]), cells[2], cells[3])
    return rows


@pytest.mark.parametrize("name", list(CATALOG))
def test_every_parameter_is_documented(name):
    rows = documented()
    model = resolve(name).compile()
    for p in model.params:
        # a sub-diagram of the plant (StiffnessModel) shares the plant's rows
        row = rows.get((name, p.name)) or rows.get(("SoftRobot", p.name))
        assert row, f"docs/model.md has no row for {name} {p.name}"
        value, unit, source = row
        assert value == pytest.approx(p.start, rel=1e-9), p.name
        assert unit == p.unit, p.name
        assert source, p.name


def test_integrator_parameters_are_documented():
    rows = documented()
    for p in SOLVER_PARAMS:
        value, unit, source = rows[("*", p.name)]
        assert (value, unit) == (p.start, p.unit) and source


@pytest.mark.parametrize("name", list(CATALOG))
def test_every_fmu_variable_has_a_description_and_unit(name):
    from smarobot.fmu.codegen import FmuLayout

    missing = [v.name for v in FmuLayout(resolve(name).compile()).variables if not (v.description and v.unit)]
    assert missing == [], f"{name}: variables without a description or unit: {missing}"
