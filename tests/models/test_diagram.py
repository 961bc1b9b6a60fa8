"""Compiling diagrams: the flat model, and every compile error naming its culprit."""

import re

import pytest
import sympy as sp

from smarobot.models import Block, Diagram, Memory, ModelError, Param, Port, State, When
from smarobot.models.examples import FirstOrderLag, Thermostat


class Gain(Block):
    params = {"k": Param(2.0, "1", "gain")}
    inputs = {"u": "V"}
    outputs = {"y": "V"}

    def output(self, t, x, u, p):
        return {"y": p.k * u.u}


class Lag(Block):
    params = {"T": Param(1.0, "s", "time constant", min=1e-6)}
    inputs = {"u": "V"}
    outputs = {"y": "V"}
    states = {"y": State(0.0, "V")}

    def deriv(self, t, x, u, p):
        return {"y": (u.u - x.y) / p.T}

    def output(self, t, x, u, p):
        return {"y": x.y}


class Amps(Block):
    inputs = {"i": "A"}
    outputs = {"y": "A"}

    def output(self, t, x, u, p):
        return {"y": u.i}


def compile_error(**kw) -> str:
    with pytest.raises(ModelError) as e:
        Diagram(name="D", **kw).compile()
    return str(e.value)


def test_flat_model_of_two_connected_blocks():
    m = FirstOrderLag().compile()
    assert [v.name for v in m.params] == ["gain.k", "lag.T"]
    assert [v.name for v in m.inputs] == ["u"]
    assert [v.name for v in m.states] == ["lag.y"]
    assert [v.name for v in m.outputs] == ["y"]
    assert [v.name for v in m.locals] == ["gain.y"]      # exported block outputs are not repeated
    k, T, u, y = (sp.Symbol(n, real=True) for n in ("gain.k", "lag.T", "u", "lag.y"))
    assert sp.simplify(m.states[0].expr - (k * u - y) / T) == 0
    assert m.variable("gain.k").start == 2.0 and m.variable("lag.T").unit == "s"


def test_events_and_memories_are_flattened_with_dotted_names():
    m = Thermostat().compile()
    assert [e.name for e in m.events] == ["room.switch_on", "room.switch_off"]
    assert [e.direction for e in m.events] == [1, 1]
    assert m.events[1].updates == {"room.heating": 0}
    assert [(v.name, v.start) for v in m.memories] == [("room.heating", 1.0)]


def test_parameter_override_is_checked_against_bounds():
    assert Lag(T=3.0).param_value("T") == 3.0
    with pytest.raises(ModelError, match=r"Lag parameter 'T': value -1 is below its declared minimum 1e-06"):
        Lag(T=-1)
    with pytest.raises(ModelError, match="Lag: unknown parameter 'tau' \\(parameters: T\\)"):
        Lag(tau=1)


def test_unconnected_input():
    msg = compile_error(blocks={"g": Gain(), "lag": Lag()}, connections=[("g.y", "lag.u")])
    assert msg.startswith("diagram 'D': input g.u is not connected")


def test_several_unconnected_inputs_are_all_listed():
    msg = compile_error(blocks={"g": Gain(), "lag": Lag()})
    assert "inputs g.u, lag.u are not connected" in msg


def test_unknown_port_lists_the_ports_there_are():
    msg = compile_error(blocks={"g": Gain(), "lag": Lag()}, connections=[("g.out", "lag.u")],
                        inputs={"u": "g.u"})
    assert "connection ('g.out', 'lag.u'): block 'g' (Gain) has no output 'out' (outputs: y)" in msg


def test_unknown_block():
    msg = compile_error(blocks={"g": Gain()}, connections=[("g.y", "nope.u")], inputs={"u": "g.u"})
    assert "no block 'nope' (blocks: g)" in msg


def test_connection_the_wrong_way_round():
    msg = compile_error(blocks={"g": Gain(), "lag": Lag()}, connections=[("lag.u", "g.y")])
    assert "has no output 'u' (it is an input; connections go from an output to an input)" in msg


def test_duplicate_connection():
    msg = compile_error(blocks={"a": Gain(), "b": Gain(), "lag": Lag()},
                        connections=[("a.y", "lag.u"), ("b.y", "lag.u")], inputs={"u": ["a.u", "b.u"]})
    assert "input 'lag.u' is driven twice: by a.y and by b.y" in msg


def test_input_driven_by_connection_and_top_level_input():
    msg = compile_error(blocks={"a": Gain(), "lag": Lag()}, connections=[("a.y", "lag.u")],
                        inputs={"u": ["a.u", "lag.u"]})
    assert "input 'lag.u' is driven twice: by a.y and by top-level input 'u'" in msg


def test_unit_mismatch():
    msg = compile_error(blocks={"g": Gain(), "amps": Amps()}, connections=[("g.y", "amps.i")],
                        inputs={"u": "g.u"})
    assert "unit mismatch: g.y is in 'V' but amps.i expects 'A'" in msg


def test_algebraic_loop_lists_the_blocks():
    msg = compile_error(blocks={"a": Gain(), "b": Gain(), "lag": Lag()},
                        connections=[("a.y", "b.u"), ("b.y", "a.u"), ("a.y", "lag.u")])
    assert re.search(r"algebraic loop through blocks (a, b|b, a)", msg), msg


def test_a_state_breaks_the_loop():
    d = Diagram(name="D", blocks={"g": Gain(), "lag": Lag()}, connections=[("g.y", "lag.u"), ("lag.y", "g.u")],
                outputs={"y": "lag.y"})
    m = d.compile()
    y, k, T = (sp.Symbol(n, real=True) for n in ("lag.y", "g.k", "lag.T"))
    assert sp.simplify(m.states[0].expr - (k * y - y) / T) == 0


def test_top_level_names_must_be_identifiers():
    msg = compile_error(blocks={"g": Gain()}, inputs={"g.u": "g.u"})
    # the one name rule of models/block.py (issue 8): the message states the rule
    assert "top-level input: 'g.u' is not a valid name (a letter, then letters, digits or '_'" in msg


def test_equation_using_another_blocks_symbol():
    class Bad(Block):
        outputs = {"y": "1"}

        def output(self, t, x, u, p):
            return {"y": sp.Symbol("other.x", real=True)}

    assert "uses symbols that are not the block's own: other.x" in compile_error(blocks={"b": Bad()})


def test_missing_and_extra_equations():
    class NoDeriv(Block):
        states = {"x": State(0.0)}

    class Extra(Block):
        outputs = {"y": "1"}

        def output(self, t, x, u, p):
            return {"y": 1, "z": 2}

    assert "deriv() gives no equation for x" in compile_error(blocks={"b": NoDeriv()})
    assert "output() returns unknown names z" in compile_error(blocks={"b": Extra()})


def test_unknown_symbol_inside_equations_names_the_block():
    class Typo(Block):
        states = {"x": State(0.0)}

        def deriv(self, t, x, u, p):
            return {"x": -x.xx}

    msg = compile_error(blocks={"b": Typo()})
    assert "block 'b' (Typo) has no state 'xx' (states: x)" in msg


def test_event_may_only_update_own_states_and_memories():
    class BadEvent(Block):
        states = {"x": State(1.0)}
        memories = {"m": Memory(0.0)}

        def deriv(self, t, x, u, p):
            return {"x": -x.x}

        def events(self, t, x, u, p):
            return [When(x.x - 0.5, -1, {"n": 1}, name="half")]

    assert "event 'half' updates ['n'], which are not states or memories of the block (m, x)" in \
        compile_error(blocks={"b": BadEvent()})


def test_bad_unit_in_a_declaration():
    class BadUnit(Block):
        outputs = {"y": Port("furlong/s")}

        def output(self, t, x, u, p):
            return {"y": 0}

    assert compile_error(blocks={"b": BadUnit()}) == ("diagram 'D': block 'b' (BadUnit): BadUnit.outputs['y']: "
                                                      "cannot parse unit 'furlong/s': unknown unit symbol 'furlong'")


def test_condition_instead_of_expression():
    class Cond(Block):
        states = {"x": State(0.0)}
        outputs = {"y": "1"}

        def deriv(self, t, x, u, p):
            return {"x": 1}

        def output(self, t, x, u, p):
            return {"y": x.x > 1}

    assert "output()['y'] is a condition (b.x > 1); give a real-valued expression" in compile_error(blocks={"b": Cond()})


def test_every_catalog_parameter_has_a_declared_range():
    """Issue 8: an FMU's parameters are bounded, so no value its ranges allow can break the runtime."""
    from smarobot.models.catalog import CATALOG, resolve

    for name in CATALOG:
        unbounded = [v.name for v in resolve(name).compile().params if v.min is None or v.max is None]
        assert not unbounded, (name, unbounded)
