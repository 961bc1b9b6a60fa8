"""The loop's node-name table (controllers/nodes.py): one name per node, the class of each fixed
node, and the node a block class takes (its FMU parameter prefix when exported alone)."""

import pytest

from smarobot.controllers import REGISTRY, on_off_stiffness, position_reference, stiffness_reference
from smarobot.controllers.exportable import diagram
from smarobot.controllers.nodes import BLOCKS, CONTROLLER, FIXED, NODES, node_name
from smarobot.cosim.spec import SECTIONS as LOOP_SECTIONS
from smarobot.models import Param, Port, SampledBlock


def test_node_names_are_unique_python_names():
    assert len(set(NODES)) == len(NODES) and all(n.isidentifier() for n in NODES)
    assert set(FIXED) <= set(NODES)


def test_every_fixed_node_is_its_class_and_its_table():
    """A fixed node's class takes that node, exports under it, and a scenario's [controller.NODE]
    table of a loop block is named as the node (the stiffness controller: `stiffness_controller`, not the
    plant's `stiffness` block nor the scenario's [stiffness] section)."""
    for name, cls in FIXED.items():
        assert node_name(cls) == name and BLOCKS[cls.__name__] is cls
        assert list(diagram(cls.__name__).blocks) == [name]
    assert set(LOOP_SECTIONS) <= set(NODES)
    for name, cls in LOOP_SECTIONS.items():
        if cls is not None:
            assert FIXED[name] is cls


def test_blocks_made_from_a_scenario_take_their_node_by_what_they_drive():
    assert node_name(type(position_reference("step"))) == "reference"
    assert node_name(type(position_reference("square", segments=((1.0, 2.0, 30.0),)))) == "reference"
    assert node_name(type(stiffness_reference(((0.0, 10.0, "700"),)))) == "stiffness_reference"
    assert node_name(type(on_off_stiffness(((1.0, 2.0, 1.0),)))) == "schedule"


def test_any_other_block_is_a_position_controller():
    class Gain(SampledBlock):
        params = {"period": Param(0.05, "s", "sample period", min=1e-6), "K": Param(1.0, "V/mm", "gain")}
        inputs = {"x_meas": Port("mm", "measured position")}
        outputs = {"V_sma2": Port("V", "command")}

        def output(self, t, x, u, p):
            return {"V_sma2": p.K * u.x_meas}

    assert node_name(Gain) == CONTROLLER
    assert all(node_name(cls) == CONTROLLER for cls in REGISTRY.values())


@pytest.mark.parametrize("spec, message", [
    ("NoSuchBlock", "unknown diagram 'NoSuchBlock': expected a catalog diagram (SoftRobot"),
    ("smarobot.controllers.base:Controller", "is not a Diagram or a Block (it is the class Controller"),
])
def test_an_unknown_or_plain_python_name_is_one_line(spec, message):
    from smarobot.models.errors import ModelError

    with pytest.raises(ModelError, match=message.replace("(", r"\(")):
        diagram(spec)
