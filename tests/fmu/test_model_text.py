"""No model text becomes code (issue 8 item 1): every name is checked where it is declared,
text reaches C only as escaped string literals and XML only escaped, and the C compiler
never discovers a bad name. Each case either names the offender in a ModelError or builds
an FMU that fmpy loads and whose modelDescription.xml carries the text verbatim."""

import subprocess
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from smarobot.fmu.build import BuildError, build_fmu
from smarobot.fmu.codegen import _c_string, generate
from smarobot.models import Block, Diagram, FlatModel, ModelError, Param, Port, State, Variable, When

INJECTION = ('x */ extern int system(const char*); __attribute__((constructor)) static void p(void)'
             '{system("touch %s");} /*')


def lag(params=None, state="x", state_description="lag state", unit="1", event="half", kind="Lag"):
    """A one-state lag with one event, its declarations given by the test case."""
    params = params or {"T": Param(1.0, "s", "time constant", min=1e-3)}
    time_constant = next(iter(params))

    def deriv(self, t, x, u, p):
        return {state: (u.u - getattr(x, state)) / getattr(p, time_constant)}

    def output(self, t, x, u, p):
        return {"y": getattr(x, state)}

    def events(self, t, x, u, p):
        return [When(getattr(x, state) - 0.5, +1, {}, name=event)]

    return type(kind, (Block,), {
        "params": params, "inputs": {"u": Port(unit, "drive", min=-10.0, max=10.0)}, "outputs": {"y": unit},
        "states": {state: State(0.0, unit, state_description)}, "deriv": deriv, "output": output,
        "events": events})()


def diagram(name="D", description="a lag", blocks=None, **lag_args) -> Diagram:
    blocks = blocks or {"lag": lag(**lag_args)}
    first = next(iter(blocks))
    return Diagram(name=name, description=description, blocks=blocks, inputs={"u": f"{first}.u"},
                   outputs={"y": f"{first}.y"})


def rejected(d: Diagram) -> str:
    with pytest.raises(ModelError) as e:
        d.compile()
    return str(e.value)


# --- rejected at the declaration, with a message that names the culprit -----------------------
REJECTED = {
    "event name with injection": (
        dict(event=INJECTION % "PWNED"),
        "block 'lag' (Lag): event name: 'x */ extern int system(const char*); __a...' is not a valid name"),
    "diagram name with injection": (
        dict(name='D\n#ifndef X\nstatic int y = system("touch PWNED");\n#endif'),
        "diagram name: 'D\\n#ifndef X\\nstatic int y = system(\"touch...' is not a valid name"),
    "newline in event name": (dict(event="half\nway"), "event name: 'half\\nway' is not a valid name"),
    "newline in unit": (dict(unit="m\n"), "Lag.inputs['u'] unit: control character '\\n' at position 1"),
    "space in unit": (dict(unit="N m"), "unit 'N m' contains a space"),
    "5000-character model name": (dict(name="M" * 5000), "diagram name: name 'MMMMMMMMMMMMMMMMMMMMMMMMMMMMMMMMMMMMMMMM..."
                                                         "' is 5000 characters long; at most 64 allowed"),
    "65-character parameter name": (
        dict(params={"T" * 65: Param(1.0, "s", "", min=1e-3)}), "is 65 characters long; at most 64 allowed"),
    "\\x01 in description": (dict(description="bad\x01text"),
                             "description: control character '\\x01' at position 3 of 'bad\\x01text'"),
    "\\x0c in description": (dict(description="form\x0cfeed"), "control character '\\x0c' at position 4"),
    "\\x00 in description": (dict(description="nul\x00"), "control character '\\x00' at position 3"),
    "\\x00 in a state description": (dict(state_description="a\x00b"),
                                     "Lag.states['x'] description: control character '\\x00' at position 1"),
    "1001-character description": (dict(description="d" * 1001), "is 1001 characters long; at most 1000 allowed"),
    "C keyword as model name": (dict(name="int"), "diagram name: 'int' is a C keyword"),
    "reserved fmi2 prefix": (dict(name="fmi2DoStep"), "diagram name: 'fmi2DoStep' starts with 'fmi2'"),
    "Python keyword as parameter": (dict(params={"lambda": Param(1.0, "s", "", min=1e-3)}),
                                    "Lag.params: 'lambda' is a Python keyword"),
    "non-ASCII name": (dict(state="Wärme"), "Lag.states: 'Wärme' is not a valid name"),
    "non-ASCII unit": (dict(unit="µm"), "Lag.inputs['u']: cannot parse unit 'µm' at 'µm'"),
    "leading underscore": (dict(state="_x"), "Lag.states: '_x' is not a valid name"),
    "dotted block name": (dict(blocks={"a.b": lag()}), "block name: 'a.b' is not a valid name"),
    "percent format in a name": (dict(event="%s%n"), "event name: '%s%n' is not a valid name"),
    "Jinja syntax in a name": (dict(event="{{x}}"), "event name: '{{x}}' is not a valid name"),
}


@pytest.mark.parametrize("case", REJECTED)
def test_bad_declaration_is_rejected_with_its_name(case):
    kw, message = REJECTED[case]
    msg = rejected(diagram(**kw))
    assert message in msg, msg
    assert "\n" not in msg        # one line, whatever the offending text holds


def test_names_that_collide_in_c_are_named():
    """`a_b.C` and `a.b_C` both become vr_a_b_C: the exporter says so, the compiler never sees it."""
    blocks = {"a_b": lag(params={"C": Param(1.0, "s", "", min=1e-3)}),
              "a": lag(params={"b_C": Param(1.0, "s", "", min=1e-3)})}
    d = Diagram(name="D", blocks=blocks, inputs={"u": ["a_b.u", "a.u"]}, outputs={"y": "a.y"})
    with pytest.raises(ModelError, match=r"variables 'a_b\.C' and 'a\.b_C' both become the C identifier "
                                         r"vr_a_b_C; rename one of them"):
        generate(d.compile())


def test_a_derivative_that_collides_with_a_variable_is_named():
    blocks = {"der": lag(params={"lag_x": Param(1.0, "s", "", min=1e-3)}), "lag": lag()}
    d = Diagram(name="D", blocks=blocks, inputs={"u": ["der.u", "lag.u"]}, outputs={"y": "lag.y"})
    with pytest.raises(ModelError, match=r"variables 'der\.lag_x' and 'der\(lag\.x\)' both become the C identifier "
                                         r"vr_der_lag_x"):
        generate(d.compile())


def test_a_block_named_solver_cannot_shadow_the_integrator_parameters():
    d = diagram(blocks={"solver": lag(params={"rtol": Param(1.0, "s", "", min=1e-3)})})
    with pytest.raises(ModelError, match=r"variable 'solver\.rtol' is declared twice \(the exporter adds"):
        generate(d.compile())


def test_time_is_not_a_top_level_name():
    d = Diagram(name="D", blocks={"lag": lag()}, inputs={"time": "lag.u"})
    assert "top-level input 'time': the name is reserved" in rejected(d)


def test_two_events_of_one_block_need_two_names():
    class Twice(Block):
        states = {"x": State(0.0)}

        def deriv(self, t, x, u, p):
            return {"x": 1}

        def events(self, t, x, u, p):
            return [When(x.x - 1, name="e"), When(x.x - 2, name="e")]

    assert "two events are named 'e'" in rejected(Diagram(name="D", blocks={"b": Twice()}))


def test_a_hand_built_flat_model_is_checked_by_the_exporter(tmp_path):
    m = FlatModel(name="ok", description="fine", states=[Variable("b.x", "state", "1", "", 0.0, expr=1)])
    m.states[0].description = "*/ system(0); /*\x0b"
    with pytest.raises(ModelError, match=r"state 'b\.x' description: control character '\\x0b'"):
        build_fmu(m, tmp_path / "x.fmu")
    m = FlatModel(name="../../etc/x", states=[Variable("b.x", "state", "1", "", 0.0, expr=1)])
    with pytest.raises(ModelError, match=r"model name: '\.\./\.\./etc/x' is not a valid name"):
        build_fmu(m, tmp_path / "y.fmu")
    assert list(tmp_path.iterdir()) == []


def test_bad_experiment_is_rejected():
    d = diagram()
    d.experiment = {"stop": 10.0}
    assert "experiment: unknown key 'stop' (known: start_time, stop_time, step_size)" in rejected(d)
    d.experiment = {"stop_time": float("inf")}
    assert "experiment['stop_time']: expected a finite number, got inf" in rejected(d)


# --- accepted: built, loaded, and carried verbatim ----------------------------------------------
ACCEPTED = {
    "injection via description": dict(description=INJECTION),
    "injection via a state description": dict(state_description=INJECTION),
    "comment close in a docstring": dict(description="files in rooms/*/zones and */ and /* and //"),
    "percent formats": dict(description="%s%n%999999999d %% %"),
    "Jinja syntax": dict(description="{{ 7 * 7 }} {% for x in y %}{# c #}{% endfor %} {{"),
    "XML syntax": dict(description='<a href="x">&amp; \' " ]]> <!-- --> <![CDATA[ x ]]>'),
    "non-ASCII": dict(description="Wärmeübergang – 温度 ✓ 🦾 Ω"),
    "trigraphs and backslashes": dict(description="??/ ??= \\ \\n \\x00 \\\" ?"),
    "C keywords as names": dict(params={"int": Param(1.0, "s", "static", min=1e-3)}, state="double",
                                event="return_"),
    "longest names": dict(name="M" * 64, params={"T" * 64: Param(1.0, "s", "", min=1e-3)}),
}


@pytest.fixture
def payload_target(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path / "PWNED"


@pytest.mark.parametrize("case", ACCEPTED)
def test_text_is_carried_verbatim_and_never_runs(case, tmp_path, payload_target):
    kw = {k: v.replace("%s", str(payload_target)) if isinstance(v, str) and "system(" in v else v
          for k, v in ACCEPTED[case].items()}
    d = diagram(**kw)
    path = build_fmu(d, tmp_path / "out" / "model.fmu")
    raw = zipfile.ZipFile(path).read("modelDescription.xml")
    root = ET.fromstring(raw)                               # well-formed
    md = read_model_description(str(path))
    assert root.get("description") == md.description == d.description
    assert md.modelName == d.name
    names = {v.name: v for v in md.modelVariables}
    state = kw.get("state", "x")
    assert names[f"lag.{state}"].description == kw.get("state_description", "lag state")
    res = simulate_fmu(str(path), stop_time=2.0, output_interval=0.5, start_values={"u": 1.0})   # loads, runs
    np.testing.assert_allclose(res["y"], 1 - np.exp(-res["time"]), atol=1e-5)
    res = simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=2.0, output_interval=0.5,
                       start_values={"u": 1.0})
    np.testing.assert_allclose(res["y"], 1 - np.exp(-res["time"]), atol=1e-4)
    assert not payload_target.exists()
    sources = zipfile.ZipFile(path).read("sources/model.c").decode("ascii")   # C sources are pure ASCII
    assert "system(" not in sources and "*/ extern" not in sources


NASTY = ["plain", 'quote " backslash \\ end', "??/ trigraph ??=", "*/ comment /*", "%s %n %%",
         "tab\tnewline\nnul-free \x01\x7f", "Wärme 温度 🦾", "\\x41 \\101 \\u0041", "{{ x }}"]


def test_c_string_literals_round_trip_through_the_compiler(tmp_path):
    """_c_string gives the exact bytes back in C, for any text (here printed by a compiled program)."""
    body = "\n".join(f'    fputs({_c_string(s)}, stdout); fputc(0, stdout);' for s in NASTY)
    src = tmp_path / "t.c"
    src.write_text(f"#include <stdio.h>\nint main(void) {{\n{body}\n    return 0;\n}}\n", encoding="ascii")
    exe = tmp_path / "t"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", "-Wtrigraphs", "-o", str(exe), str(src)], check=True)
    out = subprocess.run([str(exe)], capture_output=True, check=True).stdout
    assert out.split(b"\0")[:-1] == [s.encode("utf-8") for s in NASTY]


def test_compiler_errors_keep_their_line_breaks(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "cc -DSMAROBOT_MODEL_H -DALLOC_SIZE=")
    with pytest.raises(BuildError) as e:
        build_fmu(diagram(), tmp_path / "x.fmu")
    lines = str(e.value).splitlines()
    assert lines[0].startswith("C compiler failed (cc):")
    errors = [line for line in lines[1:] if ": error: " in line]
    assert len(errors) > 1 and all(line.startswith("/") for line in errors)   # one compiler line each
