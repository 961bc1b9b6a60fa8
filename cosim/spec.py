"""A scenario's loop, described once: which blocks it has, by one name each, their classes, the
scenario's tables and wiring for each, and whether it needs the controller-side SMA-3 model.

    ls = sc.loop("tde")                         # made with the typed scenario, one per controller
    ls.cls, ls.name, [node.name for node in ls.nodes], ls.estimator

A LoopSpec is frozen and made when the scenario is loaded (cosim/scenario.py), from the classes
the loader resolved: the checks, the runner, the loop FMU, the analysis, the sweeps and the
claims read it, and none of them resolves a controller's name again. A node's name is the same
everywhere: the scenario's [controller.NAME] table and [wiring] "NAME.port" keys, the master's
node, the loop FMU's block (its parameters `NAME.p`), the recorded signals' owner.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from smarobot.controllers import on_off_stiffness, position_reference, stiffness_reference
from smarobot.controllers.nodes import (CONTROLLER, ESTIMATOR, FIXED, READER, REFERENCE, SCHEDULE, SELF_SENSING,
                                        STIFFNESS, STIFFNESS_REFERENCE)

from . import loop

# [controller.NAME] tables besides the position controllers' own: the class whose parameters they set
# (None: the estimator, whose table holds start values of its FMU). The node names: controllers/nodes.py.
SECTIONS = {**FIXED, ESTIMATOR: None}
ESTIMATE = "S_b_est"        # the input through which a controller reads the stiffness estimate
ESTIMATOR_PORTS = ("i_sma3", "S_b_est")     # the estimator's signals, renamed by [wiring] "estimator.PORT"


@dataclass(frozen=True)
class Node:
    """One block of the loop (or the estimator FMU: cls None)."""

    name: str
    cls: type | None
    wiring: dict = field(default_factory=dict)     # port -> signal: the scenario's [wiring] "NAME.port"
    table: dict = field(default_factory=dict)      # the scenario's [controller.NAME] values
    block: object = None                           # a block made from the scenario's data (references, schedule)


@dataclass(frozen=True)
class LoopSpec:
    """The loop of one position controller in a scenario."""

    controller: str            # as the scenario names it: a registry name or "path/to/file.py:Class"
    name: str                  # its name in results and in [controller.NAME]: registry or class name
    cls: type
    nodes: tuple               # Node, in the master's order
    closed_loop: bool          # stiffness.kind = "closed_loop"
    estimator: bool            # an SMA-3 model FMU gives S_b_est (open-loop or no stiffness control)

    @property
    def origin(self) -> str:
        """The controller as a user named it, for messages: 'path/to/file.py:Class' or its registry name."""
        return loop.origin(self.cls) if loop.is_file_spec(self.controller) else self.name

    @property
    def reads_estimate(self) -> bool:
        return ESTIMATE in tuple(self.cls.inputs)

    def node(self, name: str) -> Node | None:
        return next((n for n in self.nodes if n.name == name), None)

    @property
    def blocks(self) -> dict:
        """{node name: block class} of the loop's blocks (what [wiring] keys refer to)."""
        return {n.name: n.cls for n in self.nodes if n.cls is not None}

    def plant_settings(self) -> dict:
        """The plant start values the loop's controllers declare: {variable: (value, declaring class)}."""
        classes = [self.cls] + ([FIXED[STIFFNESS]] if self.closed_loop else [])
        return {name: (value, cls.__name__) for cls in classes for name, value in loop.plant_settings(cls).items()}


def loop_spec(controller: str, cls: type, reference: dict, stiffness, wiring: dict, tables: dict) -> LoopSpec:
    """The loop of `controller` (its class resolved by the loader) with the scenario's reference
    parameters, stiffness section, [wiring] and [controller.*] tables."""
    name = loop.name_of(controller)

    def node(n, node_cls, block=None, table_key=None):
        return Node(n, node_cls, dict(wiring.get(n, {})), dict(tables.get(table_key or n, {})), block)

    ref = position_reference(**reference)
    nodes = [node(REFERENCE, type(ref), ref), node(READER, FIXED[READER])]
    closed = stiffness.kind == "closed_loop"
    if closed:
        s_ref = stiffness_reference(stiffness.segments, stiffness.initial)
        nodes += [node(STIFFNESS_REFERENCE, type(s_ref), s_ref), node(SELF_SENSING, FIXED[SELF_SENSING]),
                  node(STIFFNESS, FIXED[STIFFNESS])]
    else:
        schedule = on_off_stiffness(stiffness.pulses)
        nodes.append(node(SCHEDULE, type(schedule), schedule))
    nodes.append(node(CONTROLLER, cls, table_key=name))
    estimator = not closed and ESTIMATE in tuple(cls.inputs)
    if estimator:
        nodes.append(node(ESTIMATOR, None))
    return LoopSpec(controller, name, cls, tuple(nodes), closed, estimator)
