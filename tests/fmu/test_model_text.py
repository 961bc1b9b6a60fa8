"""No model text becomes code (issue 8 item 1): every name is checked where it is declared,
text reaches C only as escaped string literals and XML only escaped, and the C compiler
never discovers a bad name. Each case either names the offender in a ModelError or builds
an FMU that fmpy loads and whose modelDescription.xml carries the text verbatim."""

import subprocess
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
import sympy as sp
from fmpy import read_model_description, simulate_fmu

from smarobot.fmu.build import BuildError, build_fmu
from smarobot.fmu.codegen import generate
from smarobot.fmu.cprint import c_string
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
    assert "experiment: unknown key 'stop' (known: start_time, stop_time, step_size, tolerance)" in rejected(d)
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
    """c_string gives the exact bytes back in C, for any text (here printed by a compiled program)."""
    body = "\n".join(f'    fputs({c_string(s)}, stdout); fputc(0, stdout);' for s in NASTY)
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


# --- equations: exact in C or refused, naming the block and the equation ------------------------------------------
class _Sneaky:
    def _sympy_(self):                      # sympify would call this: never reached
        raise AssertionError("sympified")


def equation_block(out=None, der=None, update=None, event=None):
    """A one-state block (with a sampled twin when `update` is given) whose equations the case gives."""
    from smarobot.models import Memory, SampledBlock

    def deriv(self, t, x, u, p):
        return {"x": (der(x, u, p) if der else u.u - x.x)}

    def output(self, t, x, u, p):
        return {"y": out(x, u, p) if out else x.x}

    def events(self, t, x, u, p):
        return [When(event(x, u, p), +1, {}, name="e")] if event else []

    if update is not None:
        def sampled_output(self, t, x, u, p):
            return {"y": x.m}

        return type("Sampled", (SampledBlock,), {
            "params": {"period": Param(0.1, "s", "period", min=1e-3), "k": Param(2.0, "1", "gain")},
            "inputs": {"u": Port("1", "drive")}, "outputs": {"y": "1"}, "memories": {"m": Memory(0.0, "1")},
            "update": lambda self, k, x, u, p: {"m": update(x, u, p)}, "output": sampled_output})()
    return type("Eq", (Block,), {
        "params": {"k": Param(2.0, "1", "gain")}, "inputs": {"u": Port("1", "drive")}, "outputs": {"y": "1"},
        "states": {"x": State(0.0, "1")}, "deriv": deriv, "output": output, "events": events})()


def _eq_diagram(**kw) -> Diagram:
    return Diagram(name="Eqs", blocks={"blk": equation_block(**kw)}, inputs={"u": "blk.u"}, outputs={"y": "blk.y"})


_f = sp.Function("f")
_NOT_PRINTABLE = "which cannot be compiled to C"
# (id, equation_block keyword arguments, the equation named, fragment)
EQUATIONS = [
    ("unknown-function", dict(out=lambda x, u, p: _f(x.x)), "output()['y']", "the function f, which SymPy does not"),
    ("unknown-function-in-deriv", dict(der=lambda x, u, p: _f(x.x, u.u)), "deriv()['x']", "the function f"),
    ("unknown-function-in-update", dict(update=lambda x, u, p: _f(u.u)), "update()['m']", "the function f"),
    ("unknown-function-in-indicator", dict(event=lambda x, u, p: _f(x.x)), "event 'e' indicator", "the function f"),
    ("zoo", dict(out=lambda x, u, p: x.x + sp.zoo), "output()['y']", "zoo, which is not a finite number"),
    ("zoo-from-division", dict(out=lambda x, u, p: x.x + sp.Integer(1) / 0), "output()['y']", "not a finite number"),
    ("nan", dict(out=lambda x, u, p: x.x * sp.nan), "output()['y']", "not a finite number"),
    ("oo", dict(der=lambda x, u, p: sp.oo - x.x), "deriv()['x']", "not a finite number"),
    ("float-nan", dict(out=lambda x, u, p: float("nan")), "output()['y']", "not a finite number"),
    ("float-inf-times-x", dict(out=lambda x, u, p: float("inf") * x.x), "output()['y']", "not a finite number"),
    ("float-1e400", dict(out=lambda x, u, p: sp.Float("1e400") * x.x), "output()['y']", "beyond the range of a double"),
    ("float-1e-400", dict(out=lambda x, u, p: sp.Float("1e-400") + x.x), "output()['y']", "below the range"),
    ("integer-10**400", dict(out=lambda x, u, p: sp.Integer(10) ** 400 * x.x), "output()['y']",
     "beyond the range of a double"),
    ("integer-not-exact", dict(out=lambda x, u, p: (10 ** 20 + 1) * p.k), "output()['y']",
     "exceeds 2^53 and a double does not hold exactly"),
    ("integer-2**63+1", dict(der=lambda x, u, p: (2 ** 63 + 1) * x.x), "deriv()['x']", "exceeds 2^53"),
    ("integer-in-update", dict(update=lambda x, u, p: (3 ** 40) * u.u), "update()['m']", "exceeds 2^53"),
    ("rational-huge", dict(out=lambda x, u, p: sp.Rational(10 ** 400, 3) * x.x), "output()['y']", "fraction"),
    ("rational-tiny", dict(out=lambda x, u, p: sp.Rational(1, 10 ** 400) * x.x), "output()['y']", "fraction"),
    ("matrix", dict(out=lambda x, u, p: sp.Matrix([x.x, u.u])), "output()['y']", "MutableDenseMatrix"),
    ("immutable-matrix", dict(out=lambda x, u, p: sp.ImmutableMatrix([x.x])), "output()['y']", "is a matrix"),
    ("integral", dict(out=lambda x, u, p: sp.Integral(x.x, (TIME_SYMBOL, 0, 1))), "output()['y']", "Integral"),
    ("derivative", dict(out=lambda x, u, p: sp.Derivative(x.x * TIME_SYMBOL, TIME_SYMBOL)), "output()['y']",
     "Derivative"),
    ("piecewise-without-default", dict(out=lambda x, u, p: sp.Piecewise((x.x, x.x > 0))), "output()['y']",
     "a Piecewise without a default branch"),
    ("piecewise-without-default-in-update", dict(update=lambda x, u, p: sp.Piecewise((u.u, u.u > 0))),
     "update()['m']", "without a default branch"),
    ("mod", dict(out=lambda x, u, p: sp.Mod(x.x, 3)), "output()['y']", "uses Mod"),
    ("imaginary", dict(out=lambda x, u, p: x.x + sp.I), "output()['y']", "imaginary unit"),
    ("sqrt-of-minus-one", dict(out=lambda x, u, p: x.x * sp.sqrt(-1)), "output()['y']", "imaginary unit"),
    ("euler-gamma", dict(out=lambda x, u, p: sp.EulerGamma * x.x), "output()['y']", "EulerGamma"),
    ("dirac-delta", dict(out=lambda x, u, p: sp.DiracDelta(x.x)), "output()['y']", "DiracDelta"),
    ("sum", dict(out=lambda x, u, p: sp.Sum(x.x, (sp.Symbol("i"), 1, 3))), "output()['y']", "Sum"),
    ("lambert-w", dict(out=lambda x, u, p: sp.LambertW(x.x)), "output()['y']", "LambertW"),
    ("string", dict(out=lambda x, u, p: "blk.x + 1"), "output()['y']", "is a string"),
    ("string-that-would-run", dict(out=lambda x, u, p: "__import__('os').system('touch PWNED')"), "output()['y']",
     "strings are not parsed"),
    ("string-in-deriv", dict(der=lambda x, u, p: "1"), "deriv()['x']", "is a string"),
    ("string-in-update", dict(update=lambda x, u, p: "2*k"), "update()['m']", "is a string"),
    ("string-indicator", dict(event=lambda x, u, p: "x - 1"), "event 'e' indicator", "is a string"),
    ("bytes", dict(out=lambda x, u, p: b"1"), "output()['y']", "is a string"),
    ("none", dict(out=lambda x, u, p: None), "output()['y']", "is a NoneType"),
    ("list", dict(out=lambda x, u, p: [x.x]), "output()['y']", "is a list"),
    ("tuple", dict(out=lambda x, u, p: (x.x, 1)), "output()['y']", "is a tuple"),
    ("complex", dict(out=lambda x, u, p: 1j), "output()['y']", "is a complex"),
    ("bool", dict(out=lambda x, u, p: True), "output()['y']", "is a bool"),
    ("object-with-_sympy_", dict(out=lambda x, u, p: _Sneaky()), "output()['y']", "is a _Sneaky"),
    ("sympy-tuple", dict(out=lambda x, u, p: sp.Tuple(x.x, 1)), "output()['y']", "Tuple"),
    ("condition", dict(out=lambda x, u, p: x.x > 1), "output()['y']", "is a condition"),
]

from smarobot.models.block import TIME as TIME_SYMBOL  # noqa: E402


def test_the_equation_corpus_is_large():
    assert len({c[0] for c in EQUATIONS}) == len(EQUATIONS) >= 45


@pytest.mark.parametrize("case, kw, equation, fragment", EQUATIONS, ids=[c[0] for c in EQUATIONS])
def test_an_equation_c_cannot_print_exactly_is_refused_naming_block_and_equation(case, kw, equation, fragment,
                                                                                 tmp_path, payload_target):
    with pytest.raises(ModelError) as e:
        build_fmu(_eq_diagram(**kw), tmp_path / "x.fmu")
    msg = str(e.value)
    assert "\n" not in msg and "block 'blk'" in msg and equation in msg and fragment in msg, msg
    assert not payload_target.exists() and not (tmp_path / "x.fmu").exists()


@pytest.mark.parametrize("case, kw", [(c[0], c[1]) for c in EQUATIONS if "update" not in c[1]][:12],
                         ids=[c[0] for c in EQUATIONS if "update" not in c[1]][:12])
def test_the_same_equations_are_refused_as_python_blocks(case, kw):
    """The native runner (cosim/blocks.py) compiles the same declarations: the same refusal."""
    from smarobot.cosim.blocks import BlockError, native
    from smarobot.models import Memory, SampledBlock  # noqa: F401
    blk = equation_block(**kw)
    with pytest.raises((ModelError, BlockError)) as e:
        native(type(blk), dt=0.1)
    assert "block 'b'" in str(e.value) and "\n" not in str(e.value)


def test_a_hand_built_flat_model_with_a_bad_equation_names_the_variable(tmp_path):
    m = FlatModel(name="hand", states=[Variable("b.x", "state", "1", "", 0.0, expr=sp.Integer(10 ** 20 + 1))])
    with pytest.raises(ModelError, match=r"model 'hand': derivative 'der\(b\.x\)' uses the integer 100000000000000000001, "
                                         r"which exceeds 2\^53"):
        build_fmu(m, tmp_path / "x.fmu")
    m = FlatModel(name="hand", states=[Variable("b.x", "state", "1", "", 0.0, expr="1 + 1")])
    with pytest.raises(ModelError, match=r"derivative 'der\(b\.x\)' is a string"):
        build_fmu(m, tmp_path / "x.fmu")


@pytest.mark.parametrize("factor, k", [(2 ** 64, 3.0), (10 ** 20, 1.5), (2 ** 53 + 2, -1.0), (-(2 ** 62), 0.25),
                                       (sp.Rational(1, 3), 3.0), (sp.Float("1e300"), 1e-300)])
def test_integers_and_fractions_are_exact_in_c(factor, k, tmp_path):
    """2**64 * x used to print as a C integer literal and wrap (to 0); every integer is now a double."""
    def out(x, u, p):
        return factor * p.k
    path = build_fmu(_eq_diagram(out=out), tmp_path / "x.fmu")
    res = simulate_fmu(str(path), stop_time=0.1, output_interval=0.1, start_values={"blk.k": k})
    assert res["y"][0] == float(factor) * k, (res["y"][0], float(factor) * k)


@pytest.mark.parametrize("unit, fragment", [
    ("m999999999999", "exponent 999999999999 of 'm'"), ("s-1000", "exponent -1000 of 's'"),
    ("kg99.kg99", "exponent 198 of kg"), ("(m2)100", "cannot parse unit"), ("mm400", "exponent 400 of 'mm'"),
    ("Gm40", "outside the range of a double"),
])
def test_units_outside_the_grammar_are_refused(unit, fragment):
    msg = rejected(diagram(unit=unit))
    assert fragment in msg and "\n" not in msg and "Lag" in msg, msg


DIAGRAM_FILE = '''
import sys
from smarobot.models import Block, Diagram, State


class L(Block):
    states = {{"x": State(0.0)}}

    def __init__(self, *a, **k):
{block_init}
        super().__init__(*a, **k)

    def deriv(self, t, x, u, p):
{deriv}
        return {{"x": -x.x}}


class D(Diagram):
    def __init__(self):
{diagram_init}
        super().__init__(blocks={{"l": L()}})
'''


@pytest.mark.parametrize("target, parts, fragment", [
    ("D", {"diagram_init": "        raise ValueError('diag')"}, "d.py:D: __init__ (making it) raised ValueError: diag"),
    ("D", {"diagram_init": "        sys.exit(0)"}, "d.py:D: __init__ (making it) raised SystemExit (sys.exit(0)"),
    ("D", {"block_init": "        raise RuntimeError('blk')"}, "__init__ (making it) raised RuntimeError: blk"),
    ("L", {"block_init": "        sys.exit(3)"}, "d.py:L: __init__ (making it) raised SystemExit (sys.exit(3)"),
    ("D", {"deriv": "        sys.exit(0)"}, "block 'l' (L): equations raised SystemExit"),
    ("D", {"deriv": "        return {'x': 'x - 1'}"}, "deriv()['x'] is a string"),
])
def test_a_diagram_file_that_fails_is_one_line_with_status_1(target, parts, fragment, tmp_path, capsys):
    from smarobot.tools.cli import main

    code = {"block_init": "", "deriv": "", "diagram_init": ""} | parts
    (tmp_path / "d.py").write_text(DIAGRAM_FILE.format(**code))
    status = main(["export", f"{tmp_path / 'd.py'}:{target}", "-o", str(tmp_path / "x.fmu")])
    err = capsys.readouterr().err
    assert status == 1 and len(err.splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "x.fmu").exists()
