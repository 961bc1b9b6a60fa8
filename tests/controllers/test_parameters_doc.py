"""docs/controllers.md lists every parameter of the controller declarations with the code's default and unit."""

from pathlib import Path

import pytest

from smarobot.controllers import (REGISTRY, FlexSensorReader, SelfSensingStiffness, StiffnessSmcRbf)

DOC = Path(__file__).resolve().parents[2] / "docs" / "controllers.md"
CLASSES = [*REGISTRY.values(), StiffnessSmcRbf, SelfSensingStiffness, FlexSensorReader]


def documented() -> dict:
    rows = {}
    for line in DOC.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0] in {c.__name__ for c in CLASSES}:
            rows[(cells[0], cells[1])] = (cells[2], cells[3], cells[4])
    return rows


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_controller_parameter_is_documented(cls):
    rows = documented()
    for name, p in cls.params.items():
        base, _, index = name.rpartition("_")
        if base and index.isdigit() and f"{base}_0" in cls.params:          # a vector: one row
            size = sum(1 for n in cls.params if n.rpartition("_")[0] == base and n.rpartition("_")[2].isdigit())
            row = rows.get((cls.__name__, f"{base}_0..{size - 1}"))
            assert row, f"docs/controllers.md has no row for {cls.__name__} {base}_0..{size - 1}"
            values = [float(v) for v in row[0].split(",")]
            assert values[int(index)] == pytest.approx(p.value, rel=1e-9), name
        else:
            row = rows.get((cls.__name__, name))
            assert row, f"docs/controllers.md has no row for {cls.__name__} {name}"
            assert float(row[0]) == pytest.approx(p.value, rel=1e-9), name
        assert row[1] == p.unit and row[2], name
