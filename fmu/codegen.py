"""From one FlatModel to config.h, model.c and modelDescription.xml.

`FmuLayout` assigns every variable its value reference, causality, variability and
ScalarVariable index once; the C templates and the XML template are rendered from the
same layout, so value references, XML and C cannot drift. Equations are printed with
SymPy's C99 printer after common-subexpression elimination; the Jacobian for
fmi2GetDirectionalDerivative is differentiated symbolically from the same expressions.

No model text becomes code: `check_model` applies the name and text rules of
models/block.py to the flat model before anything is rendered (whatever built it), the
C identifiers derived from names are checked for collisions, text reaches C only as
escaped string literals (`_c_string`, never in comments), and the XML is autoescaped
and parsed once after rendering.
"""

from __future__ import annotations

import hashlib
import math
import numbers
import re
import uuid
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import jinja2
import sympy as sp
from sympy.printing.c import C99CodePrinter

from smarobot.models.block import (ModelError, check_flat_name, check_model_name, check_text, check_unit_text)
from smarobot.models.equations import EXACT_INTEGER, NotAnExpression, as_expression, problem
from smarobot.models.flat import FlatModel, Variable
from smarobot.models.units import UnitError, parse_unit

from .runtime import sources

FMI_VERSIONS = (2, 3)

TEMPLATES = Path(__file__).parent / "templates"

# Parameters of the embedded CoSimulation integrator, added to every FMU.
# Their ranges are what the integrator can honour: at the loosest allowed tolerances a long
# random SoftRobot run stays physical (tests/fmu/test_runtime_limits.py); at rtol 0.1 and
# atol 1 it did not (T2 -21 degC, x -72 mm). atol above 1e-6 lets integration error in the
# SMA-2 reversal state (w, resolved to its 1 mK reversal width) fire spurious reversals: 3453
# events in that run at atol 1e-4 against 364 at 1e-6.
SOLVER_PARAMS = [
    Variable("solver.rtol", "parameter", "1", "relative tolerance of the CoSimulation integrator "
             "(Dormand-Prince 5(4)); fmi2SetupExperiment's tolerance takes precedence", 1e-6, 1e-14, 1e-2),
    Variable("solver.atol", "parameter", "1", "absolute tolerance of the CoSimulation integrator",
             1e-9, 1e-15, 1e-6),
    Variable("solver.max_step", "parameter", "s", "largest internal step of the CoSimulation integrator "
             "(0: no limit)", 0.0, 0.0, None),
]

# What a user reads differs from the unit a variable is computed in: (type name, FMI quantity, display
# unit); the display factor follows from models/units.py. Temperatures are already in degC (a K is a
# temperature difference here, which has no display offset).
DISPLAY_UNITS = {
    "rad": ("Angle", "Angle", "deg"),
    "rad/s": ("AngularVelocity", "AngularVelocity", "deg/s"),
    "m": ("Length", "Length", "mm"),
    "N.m2": ("BendingStiffness", "BendingStiffness", "N.mm2"),   # the paper's 1e-6 N m^2 (Eqs 37-38)
    "Pa": ("Modulus", "Pressure", "GPa"),                        # Young's moduli, as in Table 1
}

_KIND = {"parameter": "VK_PARAMETER", "input": "VK_INPUT", "state": "VK_STATE",
         "derivative": "VK_DERIVATIVE", "memory": "VK_MEMORY", "output": "VK_OUTPUT", "local": "VK_LOCAL"}
_ATTRS = {  # causality, variability, initial
    "parameter": ("parameter", "fixed", "exact"),
    "input": ("input", "continuous", None),
    "state": ("local", "continuous", "exact"),
    "derivative": ("local", "continuous", "calculated"),
    "memory": ("local", "discrete", "exact"),
    "output": ("output", "continuous", "calculated"),
    "local": ("local", "continuous", "calculated"),
}


def smarobot_version() -> str:
    try:   # package metadata: kept to version characters, since it is written into C comments
        return re.sub(r"[^0-9A-Za-z.+_-]", "", version("smarobot")) or "unknown"
    except PackageNotFoundError:
        return "unknown"


@dataclass
class FmuVariable:
    name: str
    kind: str
    vr: int
    unit: str
    description: str = ""
    start: float | None = None
    min: float | None = None
    max: float | None = None
    expr: sp.Expr | None = None
    derivative_of: int | None = None      # ScalarVariable index of the state (derivatives only)
    symbol: sp.Symbol | None = None
    tunable: bool = False                 # parameters: settable during the simulation

    @property
    def derivative_of_vr(self) -> int | None:   # FMI 3 names the state by value reference
        return None if self.derivative_of is None else self.derivative_of - 1

    @property
    def index(self) -> int:               # 1-based ScalarVariable index
        return self.vr + 1

    @property
    def causality(self):
        return _ATTRS[self.kind][0]

    @property
    def variability(self):
        return "tunable" if self.tunable else _ATTRS[self.kind][1]

    @property
    def initial(self):
        return _ATTRS[self.kind][2]

    @property
    def c_kind(self):
        return _KIND[self.kind]

    @property
    def c_name(self) -> str:
        return "vr_" + re.sub(r"\W", "_", self.name.replace("der(", "der_").rstrip(")"))


def model_identifier(name: str) -> str:
    """The FMU's modelIdentifier: the model name itself (check_model_name makes it a C identifier)."""
    return check_model_name(name, "model name")


def check_model(model: FlatModel) -> None:
    """Apply the name and text rules to everything of a flat model that reaches C or XML;
    ModelError names the first offender. Diagram.compile() checks the same at the
    declarations; this guards a FlatModel built by other means."""
    check_model_name(model.name, "model name")
    where = f"model {model.name!r}"
    check_text(model.description, f"{where}: description")
    for v in model.variables():
        check_flat_name(v.name, f"{where}: {v.kind} name")
        check_unit_text(v.unit, f"{where}: {v.kind} {v.name!r} unit")
        try:
            parse_unit(v.unit)
        except UnitError as e:
            raise ModelError(f"{where}: {v.kind} {v.name!r}: {e}") from None
        check_text(v.description, f"{where}: {v.kind} {v.name!r} description")
        for label in ("start", "min", "max"):
            x = getattr(v, label)
            if x is not None and not (isinstance(x, numbers.Real) and math.isfinite(x)):
                raise ModelError(f"{where}: {v.kind} {v.name!r}: {label} must be a finite number, got {x!r}")
    for e in model.events:
        check_flat_name(e.name, f"{where}: event name")
    for c in model.clocks:
        check_flat_name(c.name, f"{where}: sampled block name")
    for key, value in model.experiment.items():
        if key not in ("start_time", "stop_time", "step_size", "tolerance"):
            raise ModelError(f"{where}: experiment: unknown key {key!r}")
        if not (isinstance(value, numbers.Real) and math.isfinite(value)):
            raise ModelError(f"{where}: experiment[{key!r}]: expected a finite number, got {value!r}")


@dataclass
class FmuLayout:
    """Every FMU variable in value-reference order."""

    model: FlatModel
    variables: list = field(default_factory=list)

    def __post_init__(self):
        m = self.model
        add = self._add   # no "time" variable: FMI Library rejects an independent variable without start
        for v in m.params:
            add(v.name, "parameter", v.unit, v.description, v.start, v.min, v.max, symbol=v.symbol,
                tunable=bool(getattr(v, "tunable", False)))
        for v in SOLVER_PARAMS:
            add(v.name, "parameter", v.unit, v.description, v.start, v.min, v.max, symbol=v.symbol)
        for v in m.inputs:
            add(v.name, "input", v.unit, v.description, v.start, v.min, v.max, symbol=v.symbol)
        self.states = [add(v.name, "state", v.unit, v.description, v.start, v.min, v.max, symbol=v.symbol)
                       for v in m.states]
        self.derivatives = []
        for s, v in zip(self.states, m.states):
            unit = _derivative_unit(v.unit)
            self.derivatives.append(add(f"der({v.name})", "derivative", unit, f"time derivative of {v.name}",
                                        expr=v.expr, derivative_of=s.index))
        for v in m.memories:
            add(v.name, "memory", v.unit, v.description, v.start, symbol=v.symbol)
        self.outputs = [add(v.name, "output", v.unit, v.description, expr=v.expr) for v in m.outputs]
        self.locals = [add(v.name, "local", v.unit, v.description, expr=v.expr) for v in m.locals]
        self._check_c_names()
        self.by_name = {v.name: v for v in self.variables}
        self.inputs = [v for v in self.variables if v.kind == "input"]
        self.params = [v for v in self.variables if v.kind == "parameter"]

    def _check_c_names(self):
        """Two variables whose names map to one C identifier (e.g. `a_b.C` and `a.b_C`, both
        `vr_a_b_C`) would not compile: say which two, before any C is written."""
        by_name, by_c_name = {}, {}
        for v in self.variables:
            if v.name in by_name:
                extra = (" (the exporter adds solver.rtol, solver.atol and solver.max_step)"
                         if v.name in {p.name for p in SOLVER_PARAMS} else "")
                raise ModelError(f"model {self.model.name!r}: variable {v.name!r} is declared twice{extra}")
            by_name[v.name] = v
            other = by_c_name.setdefault(v.c_name, v.name)
            if other != v.name:
                raise ModelError(f"model {self.model.name!r}: variables {other!r} and {v.name!r} both become the C "
                                 f"identifier {v.c_name}; rename one of them")

    def _add(self, name, kind, unit, description, start=None, vmin=None, vmax=None, expr=None,
             derivative_of=None, symbol=None, tunable=False):
        v = FmuVariable(name, kind, len(self.variables), unit, description, start, vmin, vmax, expr,
                        derivative_of, symbol, tunable)
        self.variables.append(v)
        return v

    @property
    def identifier(self) -> str:
        return model_identifier(self.model.name)

    def vr(self, name: str) -> int:
        return self.by_name[name].vr

    def units(self) -> dict:
        units = {}
        for v in self.variables:
            if v.unit not in units:
                units[v.unit] = parse_unit(v.unit).base_unit_attributes()
        return dict(sorted(units.items()))

    def display_units(self) -> dict:
        """unit -> {type, quantity, name, factor} for the units used that a user reads in another unit
        (DISPLAY_UNITS): the TypeDefinitions, and the DisplayUnit of each such Unit."""
        shown = {}
        for v in self.variables:
            if v.unit in DISPLAY_UNITS and v.unit not in shown:
                type_name, quantity, display = DISPLAY_UNITS[v.unit]
                unit, shown_as = parse_unit(v.unit), parse_unit(display)
                if unit.exponents != shown_as.exponents or unit.offset or shown_as.offset:
                    raise ModelError(f"DISPLAY_UNITS: {display!r} is not a scale of {v.unit!r}")   # a bug here
                factor = unit.factor / shown_as.factor
                shown[v.unit] = {"type": type_name, "quantity": quantity, "name": display, "factor": factor}
        return dict(sorted(shown.items()))

    def event_indicators(self) -> list:
        """FMI 3 lists the event indicators as Float64 variables: (value reference, name, event), numbered
        after every variable of r[] (fmi3_api.c computes them on demand)."""
        out = []
        for k, ev in enumerate(self.model.events):
            name = f"{ev.name}.indicator"
            if name in self.by_name:
                raise ModelError(f"model {self.model.name!r}: variable {name!r} clashes with the FMI 3 event "
                                 f"indicator of event {ev.name!r}; rename one of them")
            out.append((len(self.variables) + k, name, ev))
        return out


def _derivative_unit(unit: str) -> str:
    if unit == "1":
        return "1/s"
    return f"({unit})/s" if any(ch in unit for ch in "./") else f"{unit}/s"


# --- C printing -----------------------------------------------------------------------
class _CPrinter(C99CodePrinter):
    """C99 with symbols mapped to array slots and compact ternaries for Piecewise."""

    def __init__(self, names: dict):
        super().__init__()
        self._names = names

    def _print_Symbol(self, expr):
        return self._names.get(expr) or super()._print_Symbol(expr)

    def _print_Function(self, expr):
        c_name = getattr(expr.func, "c_name", None)   # models/functions.py
        if c_name:
            return f"{c_name}({', '.join(self._print(a) for a in expr.args)})"
        return super()._print_Function(expr)

    # Numbers as doubles, exactly: an integer literal beyond 2^63 would wrap in C (10**20 * k gave 7.77e18),
    # and C divides integers in integer arithmetic. models/equations.py refuses those a double cannot hold.
    def _print_Integer(self, expr):
        n = int(expr)
        if abs(n) <= EXACT_INTEGER:
            return f"{n}.0"
        x = float(n)                          # OverflowError beyond 1.8e308: refused before printing
        if int(x) != n:
            raise ModelError(f"the integer {n} is not exact as a double (it would be {x!r})")
        return repr(x)

    def _print_Rational(self, expr):
        return self._double(float(expr), expr)

    def _print_Float(self, expr):
        return self._double(float(expr), expr)

    @staticmethod
    def _double(x: float, expr) -> str:
        if not math.isfinite(x):
            raise ModelError(f"the constant {expr} is outside the range of a double")
        text = repr(x)
        return text if ("." in text or "e" in text or "n" in text) else text + ".0"

    def _print_BooleanTrue(self, expr):      # a folded condition may hold literal booleans;
        return "1"                            # C99's true/false need <stdbool.h>

    def _print_BooleanFalse(self, expr):
        return "0"

    def _print_Piecewise(self, expr):
        if expr.args[-1].cond != sp.true:
            raise ValueError(f"Piecewise without a default branch cannot be compiled: {expr}")
        text = self._print(expr.args[-1].expr)
        for e, c in reversed(expr.args[:-1]):
            text = f"(({self._print(c)}) ? ({self._print(e)}) : ({text}))"
        return text


def _node_types(expr) -> set:
    """The classes of expr's nodes, each shared subtree visited once: expr.has() walks the tree, which
    for a sampled update with substituted inputs is far larger than the expression's DAG."""
    seen, kinds, todo = set(), set(), [expr]
    while todo:
        e = todo.pop()
        if id(e) not in seen:
            seen.add(id(e))
            kinds.add(type(e))
            todo.extend(e.args)
    return {k for t in kinds for k in t.__mro__}


def _prepare(expr: sp.Expr) -> sp.Expr:
    """Rewrite what C cannot print: Heaviside (from differentiating Min/Max), DiracDelta."""
    expr = sp.sympify(expr)
    kinds = _node_types(expr)
    if sp.Derivative in kinds:   # of floor/ceiling (quantisers): zero almost everywhere
        expr = expr.replace(lambda e: isinstance(e, sp.Derivative) and e.expr.func in (sp.floor, sp.ceiling),
                            lambda e: sp.S.Zero)
        expr = expr.replace(lambda e: isinstance(e, sp.Subs), lambda e: e.doit())
        if expr.has(sp.Derivative):
            raise ValueError(f"cannot differentiate for the Jacobian: {expr.atoms(sp.Derivative)}")
    if sp.DiracDelta in kinds:
        expr = expr.replace(sp.DiracDelta, lambda *a: sp.S.Zero)
    if sp.Heaviside in kinds:
        expr = expr.replace(sp.Heaviside, lambda a, *rest: sp.Piecewise((1, a > 0), (0, True)))
    return expr


def c_statements(printer: _CPrinter, targets: list, exprs: list, indent: str = "    ") -> str:
    """`target = expr;` lines, sharing common subexpressions as local constants. What cannot be printed
    (models/equations.py refuses it in a declaration; a derivative taken for the Jacobian may still hold
    it) is a one-line ModelError naming the targets."""
    try:
        return _c_statements(printer, targets, exprs, indent)
    except ModelError as e:
        raise ModelError(f"{_targets(targets)}: {e}") from None
    except Exception as e:                 # noqa: BLE001 - SymPy's printer errors (PrintMethodNotImplementedError)
        raise ModelError(f"{_targets(targets)}: cannot be printed as C ({' '.join(str(e).split())[:200]})") from None


def _targets(targets) -> str:
    shown = ", ".join(targets[:3]) + (f", ... ({len(targets)})" if len(targets) > 3 else "")
    return f"the C of {shown}"


def _c_statements(printer: _CPrinter, targets: list, exprs: list, indent: str = "    ") -> str:
    if not exprs:
        return ""
    subs, reduced = sp.cse([_prepare(e) for e in exprs], symbols=sp.numbered_symbols("s"), order="none")
    lines = [f"{indent}const double {s} = {printer.doprint(e)};" for s, e in subs]
    lines += [f"{indent}{t} = {printer.doprint(e)};" for t, e in zip(targets, reduced)]
    return "\n".join(lines)


def _c_double(x, missing: str = "0.0") -> str:
    if x is None:
        return missing
    x = float(x)
    if x == float("inf"):
        return "INFINITY"
    if x == float("-inf"):
        return "-INFINITY"
    return repr(x) if ("." in repr(x) or "e" in repr(x)) else repr(x) + ".0"


def _c_string(s: str) -> str:
    """A C string literal of any text: printable ASCII as is (backslash, double quote and
    question mark escaped, the last against trigraphs), every other byte of its UTF-8 as a
    3-digit octal escape."""
    out = []
    for b in s.encode("utf-8"):
        ch = chr(b)
        if ch in '\\"?':
            out.append("\\" + ch)
        elif 0x20 <= b < 0x7F:
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def _xml_number(x) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise ModelError(f"cannot write {x} into modelDescription.xml (a finite number is expected)")
    return repr(x)


# --- rendering -------------------------------------------------------------------------
def _environment() -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), undefined=jinja2.StrictUndefined,
                             autoescape=jinja2.select_autoescape(enabled_extensions=("xml.j2",)),
                             keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True)
    env.filters["c_double"] = _c_double
    env.filters["c_string"] = _c_string
    env.filters["xml_number"] = _xml_number
    return env


def _dependencies(expr, knowns: dict) -> str:
    """Space-separated ScalarVariable indices of the knowns an expression depends on."""
    used = sp.sympify(expr).free_symbols
    return " ".join(str(i) for i in sorted(idx for sym, idx in knowns.items() if sym in used))


@dataclass
class Generated:
    files: dict          # file name -> text: config.h, model.c, modelDescription.xml, CMakeLists.txt
    guid: str
    layout: FmuLayout


def check_equations(model: FlatModel, layout: "FmuLayout") -> None:
    """Every expression the C is printed from is one models/equations.py accepts: ModelError names the
    model, the variable (its flat name holds the block) and why, before any C is written."""
    where = f"model {model.name!r}"
    items = [(f"{v.kind} {v.name!r}", v.expr) for v in layout.derivatives + layout.outputs + layout.locals]
    for ev in model.events:
        items.append((f"event {ev.name!r} indicator", ev.indicator))
        items += [(f"event {ev.name!r} update of {k!r}", e) for k, e in ev.updates.items()]
    for c in model.clocks:
        items += [(f"sampled block {c.name!r} update of {k!r}", e) for k, e in c.updates.items()]
        items += [(f"sampled block {c.name!r} period", c.period), (f"sampled block {c.name!r} offset", c.offset)]
    tunable = {v.symbol: v.name for v in layout.params if v.tunable}
    for c in model.clocks:   # the sample instants are fixed at initialisation (instance.c samples_start)
        for what, expr in (("period", c.period), ("offset", c.offset)):
            used = sorted(tunable[s] for s in sp.sympify(expr).free_symbols if s in tunable)
            if used:
                raise ModelError(f"{where}: sampled block {c.name!r} {what} depends on the tunable parameter "
                                 f"{used[0]!r}; the sample instants are fixed at initialisation, so it must "
                                 f"not be tunable")
    for what, expr in items:
        try:
            expr = as_expression(expr)
        except NotAnExpression as e:
            raise ModelError(f"{where}: {what} {e}") from None
        why = problem(expr)
        if why:
            raise ModelError(f"{where}: {what} {why}")


def _by_vr(deps: str) -> str:
    """FMI 2 dependencies (ScalarVariable indices) as FMI 3's (value references): index = vr + 1."""
    return " ".join(str(int(i) - 1) for i in deps.split())


def generate(model: FlatModel, fmi_version: int = 2) -> Generated:
    """Render config.h, model.c, modelDescription.xml and sources/CMakeLists.txt for a flat model
    (FMI 3: also sources/buildDescription.xml). The C of the model is the same for both versions;
    the instantiationToken of FMI 3 is the FMI 2 guid."""
    if fmi_version not in FMI_VERSIONS:
        raise ModelError(f"fmi_version: expected 2 or 3, got {fmi_version!r}")
    check_model(model)
    layout = FmuLayout(model)
    check_equations(model, layout)
    names = {model.time: "time"}
    for v in layout.variables:
        if v.kind == "state":
            names[v.symbol] = f"x[{v.vr - layout.states[0].vr}]"
        elif v.kind in ("parameter", "input", "memory"):
            names[v.symbol] = f"r[{v.c_name}]"
    p = _CPrinter(names)

    computed = layout.outputs + layout.locals
    rows, cols, jac = model.jacobian()
    ncols = len(cols)
    jac_entries = [(i * ncols + j, jac[i, j]) for i in range(jac.rows) for j in range(jac.cols) if jac[i, j] != 0]

    def simultaneous(prefix, k, assignments):
        """Updates evaluated into temporaries first (pre() values), assigned afterwards."""
        assigns = []
        for j, (name, expr) in enumerate(assignments.items()):
            target = layout.by_name[name]
            assigns.append({"tmp": f"{prefix}{k}_{j}", "target": names[target.symbol], "expr": expr,
                            "is_state": target.kind == "state"})
        body = c_statements(p, [a["tmp"] for a in assigns], [a["expr"] for a in assigns], indent="        ")
        return {"index": k, "assigns": assigns, "body": body}

    updates = [simultaneous("e", k, ev.updates) for k, ev in enumerate(model.events)]
    samples = [simultaneous("c", k, clock.updates) for k, clock in enumerate(model.clocks)]

    state_syms = {v.symbol: v.index for v in layout.states}
    input_syms = {v.symbol: v.index for v in layout.inputs}
    param_syms = {v.symbol: v.index for v in layout.params if v.symbol is not None}
    knowns = {**state_syms, **input_syms}
    initial_knowns = {**knowns, **param_syms}
    structure = {
        "outputs": [(v.index, _dependencies(v.expr, knowns)) for v in layout.outputs],
        "derivatives": [(v.index, _dependencies(v.expr, knowns)) for v in layout.derivatives],
        "initial": sorted([(v.index, _dependencies(v.expr, initial_knowns))
                           for v in layout.outputs + layout.derivatives]),
    }

    ctx = {
        "layout": layout, "model": model, "version": smarobot_version(), "identifier": layout.identifier,
        "n_states": len(layout.states), "n_inputs": len(layout.inputs), "n_events": len(model.events),
        "n_rows": len(rows), "n_cols": ncols,
        "vr_state0": len(layout.params) + len(layout.inputs),
        "derivatives_code": c_statements(p, [f"dx[{i}]" for i in range(len(layout.states))],
                                         [v.expr for v in layout.derivatives]),
        "indicators_code": c_statements(p, [f"z[{i}]" for i in range(len(model.events))],
                                        [e.indicator for e in model.events]),
        "computed_code": c_statements(p, [f"r[{v.c_name}]" for v in computed], [v.expr for v in computed]),
        "jacobian_code": c_statements(p, [f"J[{k}]" for k, _ in jac_entries], [e for _, e in jac_entries]),
        "updates": updates,
        "samples": samples, "n_clocks": len(model.clocks),
        "clock_counter_vrs": [layout.by_name[c.counter].c_name for c in model.clocks],
        "clock_timing_code": c_statements(p, [f"{w}[{j}]" for j in range(len(model.clocks))
                                              for w in ("period", "offset")],
                                          [e for c in model.clocks for e in (c.period, c.offset)]),
        "jac_row_vrs": [v.c_name for v in layout.derivatives + layout.outputs],
        "jac_col_vrs": [v.c_name for v in layout.states + layout.inputs],
        "structure": structure,
        "units": layout.units(),
        "display": layout.display_units(),
        "experiment": model.experiment,
        "tolerance": model.experiment.get("tolerance", SOLVER_PARAMS[0].start),
        "source_files": sources(2),
        "fmi": "fmi2", "binaries": "linux64",
    }
    ctx["vr_der0"] = ctx["vr_state0"] + len(layout.states)
    env = _environment()
    model_c = env.get_template("model.c.j2").render(ctx)
    ctx["guid"] = "{PENDING}"
    xml_draft = env.get_template("modelDescription.xml.j2").render(ctx)
    digest = hashlib.sha256((model_c + xml_draft).encode()).hexdigest()
    ctx["guid"] = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "smarobot:" + digest)) + "}"
    files = {"config.h": env.get_template("config.h.j2").render(ctx), "model.c": model_c}
    if fmi_version == 2:
        files["modelDescription.xml"] = env.get_template("modelDescription.xml.j2").render(ctx)
    else:
        ctx["source_files"], ctx["fmi"], ctx["binaries"] = sources(3), "fmi3", "x86_64-linux"
        ctx["indicators"] = layout.event_indicators()
        ctx["vr_time"] = len(layout.variables) + len(ctx["indicators"])   # VR_TIME in fmi3_api.c
        ctx["structure3"] = {key: [(index - 1, _by_vr(deps)) for index, deps in rows]
                             for key, rows in structure.items()}
        files["modelDescription.xml"] = env.get_template("modelDescription3.xml.j2").render(ctx)
        files["buildDescription.xml"] = env.get_template("buildDescription.xml.j2").render(ctx)
    files["CMakeLists.txt"] = env.get_template("CMakeLists.txt.j2").render(ctx)
    for name in ("modelDescription.xml", "buildDescription.xml"):
        try:
            if name in files:
                ET.fromstring(files[name].encode("utf-8"))
        except ET.ParseError as e:   # cannot happen for a checked model: a bug in the exporter
            raise ModelError(f"model {model.name!r}: the generated {name} is not well-formed: {e}") from None
    return Generated(files, ctx["guid"], layout)
