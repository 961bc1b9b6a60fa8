"""Parameters of the controller declarations (cosim/blocks.py with_params: what a scenario's
[controller.NAME] table goes through), the registry, and the plain-Python Controller base."""

import dataclasses
import math

import pytest

from smarobot.controllers import (REGISTRY, Controller, ControllerError, EstimatedForceController,
                                  IncrementalPI, StiffnessSmcRbf, TimeDelayController)
from smarobot.controllers.base import sat, saturate
from smarobot.cosim.blocks import BlockError, native, with_params


@pytest.mark.parametrize("cls", [EstimatedForceController, TimeDelayController, IncrementalPI, StiffnessSmcRbf])
def test_unknown_parameter_is_named(cls):
    with pytest.raises(BlockError, match=rf"{cls.__name__} has no parameter 'qq'"):
        with_params(cls, {"qq": 1.0})


def test_unknown_parameter_lists_known_ones():
    with pytest.raises(BlockError) as info:
        with_params(TimeDelayController, {"qq": 1.0})
    assert "(parameters: period, B, lam, zeta, tau_f, filter_u, V_min, V_max, u_start)" in str(info.value)


def test_vectors_are_listed_once():
    with pytest.raises(BlockError, match=r"D_e\[9\], D_de\[9\], sigma"):
        with_params(EstimatedForceController, {"qq": 1.0})


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_rejected(value):
    with pytest.raises(BlockError, match=r"EstimatedForceController\.q: expected a finite number"):
        with_params(EstimatedForceController, {"q": value})


@pytest.mark.parametrize("value", ["3.7", None, True, [1.0]])
def test_non_number_rejected(value):
    with pytest.raises(BlockError, match=r"TimeDelayController\.B"):
        with_params(TimeDelayController, {"B": value})


def test_flags_take_true_and_false():
    assert with_params(EstimatedForceController, {"anti_windup": False}).param_value("anti_windup") == 0.0
    with pytest.raises(BlockError, match=r"anti_windup: expected true, false, 0 or 1, got 'no'"):
        with_params(EstimatedForceController, {"anti_windup": "no"})


def test_vector_parameter_needs_a_list_of_its_length():
    b = with_params(EstimatedForceController, {"D_e": [0.0] * 9})
    assert [b.param_value(f"D_e_{i}") for i in range(9)] == [0.0] * 9
    with pytest.raises(BlockError, match=r"EstimatedForceController\.D_e: expected a list of 9 numbers"):
        with_params(EstimatedForceController, {"D_e": [0.0, 1.0]})


def test_a_bound_of_the_declaration_is_checked():
    with pytest.raises(BlockError, match=r"'period': value 0 is below its declared minimum"):
        with_params(TimeDelayController, {"period": 0.0})


def test_with_params_returns_a_changed_copy():
    c = TimeDelayController()
    d = with_params(c, {"B": 0.01, "lam": 2})
    assert (c.param_value("B"), c.param_value("lam")) == (0.0273, 0.5)
    assert (d.param_value("B"), d.param_value("lam")) == (0.01, 2)
    # d's first output: 0.01*(lam zeta e) = 0.01*(2*0.2*10)
    assert native(d, 0.05).step(0.0, {"x_ref": 10.0, "x_ref_dot": 0.0, "x_ref_ddot": 0.0, "x_meas": 0.0})["V_sma2"] \
        == pytest.approx(0.04, rel=1e-12)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_every_registry_entry_is_a_position_controller_that_exports(name):
    """A registry entry: a scenario's name (a Python name, no ':' of a file), a block or a Controller
    class, the node "controller" of the loop, exported by its registry name and by its class name
    alike with the parameters prefixed `controller.`."""
    from smarobot.controllers.exportable import diagram
    from smarobot.controllers.nodes import BLOCKS, CONTROLLER, NODES, node_name
    from smarobot.models.block import Block

    cls = REGISTRY[name]
    assert name.isidentifier() and name not in NODES
    assert isinstance(cls, type) and issubclass(cls, (Block, Controller))
    assert node_name(cls) == CONTROLLER and BLOCKS[cls.__name__] is cls
    for spec in (name, cls.__name__, f"{cls.__module__}:{cls.__name__}"):
        d = diagram(spec)
        assert list(d.blocks) == [CONTROLLER] and type(d.blocks[CONTROLLER]) is cls, spec


def test_the_registry_names_each_class_once():
    assert len(set(REGISTRY.values())) == len(REGISTRY)


@pytest.mark.parametrize("cls", list(REGISTRY.values()) + [StiffnessSmcRbf])
def test_every_parameter_has_a_unit_and_a_description(cls):
    for name, p in cls.params.items():
        assert p.unit and p.description, f"{cls.__name__}.{name}"


# -- the plain-Python protocol --------------------------------------------------------------------

@dataclasses.dataclass
class Gain(Controller):
    inputs = ("e",)
    outputs = ("u",)
    k: float = 2.0

    def step(self, t, u):
        return {"u": self.k * u["e"]}


def test_controller_with_params_and_names():
    g = Gain().with_params(k=3.0)
    assert g.step(0.0, {"e": 2.0}) == {"u": 6.0}
    assert Gain.parameter_names() == ["dt", "k"]
    with pytest.raises(ControllerError, match=r"Gain has no parameter 'q' \(parameters: dt, k\)"):
        Gain().with_params(q=1.0)
    with pytest.raises(ControllerError, match=r"Gain\.k: expected a finite number"):
        Gain().with_params(k="2")


def test_base_step_not_implemented():
    with pytest.raises(NotImplementedError):
        Controller().step(0.0, {})


def test_saturate_and_sat():
    assert [saturate(v, 0.0, 6.0) for v in (-1.0, 0.0, 3.2, 6.0, 7.5)] == [0.0, 0.0, 3.2, 6.0, 6.0]
    assert [sat(v) for v in (-2.0, -0.25, 0.0, 0.75, 1.5)] == [-1.0, -0.25, 0.0, 0.75, 1.0]
