"""The scenario schema as typed data: frozen sections, keyword construction, kinds listed once."""

import dataclasses
from pathlib import Path

import pytest

from smarobot.controllers import ControllerError, position_reference
from smarobot.controllers.references import REFERENCE_KINDS
from smarobot.cosim.scenario import (REFERENCE_KEYS, Metric, Plant, Reference, Scenario, Stiffness, load)

ROOT = Path(__file__).resolve().parents[2]


def test_sections_are_frozen_and_scenario_takes_keywords_only():
    sc = load(ROOT / "scenarios" / "fig09_step_stiffness.toml")
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.dt = 0.1
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.reference.kind = "sine"
    with pytest.raises(TypeError):
        Scenario(sc.path, "t", "", 1.0, 0.1)                  # no positional construction
    shorter = dataclasses.replace(sc, controllers=("tde",))
    assert shorter.controllers == ("tde",) and sc.controllers == ("estimated_force", "tde")


def test_fig09_reads_into_typed_sections():
    sc = load(ROOT / "scenarios" / "fig09_step_stiffness.toml")
    assert sc.plant == Plant("SoftRobot", {"flex.adc_bits": 12.0})
    assert sc.reference == Reference(kind="step", at=10.0, value=50.0)
    assert sc.reference.parameters() == {"kind": "step", "at": 10.0, "value": 50.0}
    assert sc.stiffness == Stiffness("open_loop", pulses=((100.0, 120.0, 1.2), (220.0, 240.0, 0.8),
                                                          (340.0, 360.0, 0.6)))
    assert isinstance(sc.metrics[0], Metric) and sc.metrics[0].window == (10.0, 100.0)
    assert (sc.steps, len(sc.times()), sc.times()[-1]) == (9200, 9201, 460.0)
    assert len(sc.sha256) == 64


def test_the_loader_kinds_are_the_blocks_kinds():
    """REFERENCE_KEYS is the loader's one list of kinds; position_reference accepts exactly these."""
    assert tuple(REFERENCE_KEYS) == REFERENCE_KINDS
    rows = {"sine": ((0.0, 1.0, 1.0, 1.0, 1.0),), "square": ((0.0, 1.0, 1.0),)}
    for kind in REFERENCE_KEYS:
        position_reference(kind, segments=rows.get(kind, ()), expr="t" if kind == "expr" else "")
    with pytest.raises(ControllerError, match="is not one of step, square, sine, expr"):
        position_reference(kind="ramp")


def test_every_paper_scenario_loads_into_the_schema():
    for p in sorted((ROOT / "scenarios").glob("*.toml")):
        sc = load(p)
        assert sc.reference.kind in REFERENCE_KEYS and sc.steps * sc.dt == pytest.approx(sc.duration, rel=1e-12)
