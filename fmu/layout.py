"""The FMU's variables laid out once: each FlatModel variable (and the integrator's own
parameters) as a ScalarVariable with its value reference, causality, variability, initial,
display unit and C storage; the C templates and both modelDescription templates read this one
layout. `check_model` applies the name and text rules before anything is generated."""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, field

import sympy as sp

from smarobot.models.block import ModelError, check_flat_name, check_model_name, check_text, check_unit_text
from smarobot.models.flat import FlatModel, Variable
from smarobot.models.units import UnitError, parse_unit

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

KIND = {"parameter": "VK_PARAMETER", "input": "VK_INPUT", "state": "VK_STATE",
         "derivative": "VK_DERIVATIVE", "memory": "VK_MEMORY", "output": "VK_OUTPUT", "local": "VK_LOCAL"}
ATTRS = {  # causality, variability, initial
    "parameter": ("parameter", "fixed", "exact"),
    "input": ("input", "continuous", None),
    "state": ("local", "continuous", "exact"),
    "derivative": ("local", "continuous", "calculated"),
    "memory": ("local", "discrete", "exact"),
    "output": ("output", "continuous", "calculated"),
    "local": ("local", "continuous", "calculated"),
}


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
        return ATTRS[self.kind][0]

    @property
    def variability(self):
        return "tunable" if self.tunable else ATTRS[self.kind][1]

    @property
    def initial(self):
        return ATTRS[self.kind][2]

    @property
    def c_kind(self):
        return KIND[self.kind]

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
            unit = derivative_unit(v.unit)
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


def derivative_unit(unit: str) -> str:
    if unit == "1":
        return "1/s"
    return f"({unit})/s" if any(ch in unit for ch in "./") else f"{unit}/s"
