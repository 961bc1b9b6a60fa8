"""From one FlatModel to config.h, model.c and modelDescription.xml.

`FmuLayout` assigns every variable its value reference, causality, variability and
ScalarVariable index once; the C templates and the XML template are rendered from the
same layout, so value references, XML and C cannot drift. Equations are printed with
SymPy's C99 printer after common-subexpression elimination; the Jacobian for
fmi2GetDirectionalDerivative is differentiated symbolically from the same expressions.

No model text becomes code: `check_model` applies the name and text rules of
models/block.py to the flat model before anything is rendered (whatever built it), the
C identifiers derived from names are checked for collisions, text reaches C only as
escaped string literals (`c_string`, never in comments), and the XML is autoescaped
and parsed once after rendering.
"""

from __future__ import annotations

import hashlib
import re
import uuid
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import jinja2
import sympy as sp

from smarobot.models.block import ModelError
from smarobot.models.equations import NotAnExpression, as_expression, problem
from smarobot.models.flat import FlatModel

from .cprint import CPrinter, c_double, c_hoisted, c_statements, c_string, xml_number
from .layout import SOLVER_PARAMS, FmuLayout, check_model  # noqa: F401 (SOLVER_PARAMS, check_model: re-exported)
from .runtime import sources

FMI_VERSIONS = (2, 3)

TEMPLATES = Path(__file__).parent / "templates"

def smarobot_version() -> str:
    try:   # package metadata: kept to version characters, since it is written into C comments
        return re.sub(r"[^0-9A-Za-z.+_-]", "", version("smarobot")) or "unknown"
    except PackageNotFoundError:
        return "unknown"


# --- rendering -------------------------------------------------------------------------
def _environment() -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), undefined=jinja2.StrictUndefined,
                             autoescape=jinja2.select_autoescape(enabled_extensions=("xml.j2",)),
                             keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True)
    env.filters["c_double"] = c_double
    env.filters["c_string"] = c_string
    env.filters["xml_number"] = xml_number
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
    p = CPrinter(names)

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

    # the parameters, inputs and memories: held while the solver integrates (model_constants)
    fixed = {v.symbol for v in layout.variables if v.kind in ("parameter", "input", "memory")}
    derivative_constants, derivatives_code, _, n_derivative_constants = c_hoisted(
        p, [f"dx[{i}]" for i in range(len(layout.states))], [v.expr for v in layout.derivatives], fixed, "k->der")
    indicator_constants, indicators_code, indicator_code, n_indicator_constants = c_hoisted(
        p, [f"z[{i}]" for i in range(len(model.events))], [e.indicator for e in model.events], fixed, "k->ind")
    ctx = {
        "layout": layout, "model": model, "version": smarobot_version(), "identifier": layout.identifier,
        "n_states": len(layout.states), "n_inputs": len(layout.inputs), "n_events": len(model.events),
        "n_rows": len(rows), "n_cols": ncols,
        "vr_state0": len(layout.params) + len(layout.inputs),
        "derivative_constants_code": derivative_constants, "derivatives_code": derivatives_code,
        "indicator_constants_code": indicator_constants,
        "n_derivative_constants": n_derivative_constants, "n_indicator_constants": n_indicator_constants,
        # all indicators at once (model_indicators_with) and each alone (model_indicator_with)
        "indicators_code": indicators_code, "indicator_code": indicator_code,
        "indicator_states": [[int(v.symbol in e.indicator.free_symbols) for v in layout.states]
                             for e in model.events],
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
