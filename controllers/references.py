"""Reference signals as algebraic blocks of time: the desired position x_d (with its derivatives),
the desired stiffness S_d and the open-loop on-off stiffness schedule.

A scenario's reference is made by `position_reference(kind, ...)`, `stiffness_reference(...)` and
`on_off_stiffness(...)`. A reference with segments is a block class with one parameter per
segment value (vector parameters start_0, stop_0, level_0, ...), made once per number of
segments; an `expr` reference is a class per formula, the formula parsed by
controllers/expressions.py (only t, numbers, + - * / ** and the allowed functions: never eval).
Outputs are functions of t only, so a sampled controller reading them at a sample instant sees the
value of that instant.
"""

from __future__ import annotations

from functools import lru_cache

import sympy as sp

from smarobot.models import Block, ModelError, Param, Port, elements, vector

from .base import ControllerError
from .expressions import T, ExpressionError, with_derivatives

POSITION_OUTPUTS = {"x_ref": Port("mm", "desired position x_d"),
                    "x_ref_dot": Port("mm/s", "dx_d/dt"),
                    "x_ref_ddot": Port("mm/s2", "d2x_d/dt2")}
REFERENCE_KINDS = ("step", "square", "sine", "expr")
S_UNIT = 1e-6           # N m^2: the unit of the paper's S_d formulas (Eqs 37-38)


def _segments(n: int, columns, tunable=()) -> dict:
    """Vector parameters, one per column (name, unit, description) of n segment rows; the columns named in
    `tunable` are set-points an importer may change during a run (the segment times are not)."""
    out = {}
    for name, unit, desc in columns:
        out.update(vector(name, n, Param(0.0, unit, desc, tunable=name in tunable)))
    return out


def _inside(t, t0, t1, last: bool):
    """t0 <= t < t1, the end included for the last segment."""
    inside = (t >= t0) & (t < t1)
    return inside | sp.Eq(t, t1) if last else inside


class StepReference(Block):
    """x_d = initial before `at`, `value` from `at` on; dx_d/dt = d2x_d/dt2 = 0."""

    params = {"at": Param(10.0, "s", "time of the step"),
              "value": Param(50.0, "mm", "x_d after the step (the paper gives none: docs/reading.md)",
                             tunable=True),
              "initial": Param(0.0, "mm", "x_d before the step", tunable=True)}
    outputs = POSITION_OUTPUTS

    def output(self, t, x, u, p):
        return {"x_ref": sp.Piecewise((p.initial, t < p.at), (p.value, True)), "x_ref_dot": 0, "x_ref_ddot": 0}


@lru_cache(maxsize=None)
def square_reference_class(n: int) -> type:
    """A square wave of n segments: x_d = level_i on [start_i, stop_i) (the end of the last included),
    0 outside them."""

    class SquareReference(Block):
        __doc__ = square_reference_class.__doc__.replace("n segments", f"{n} segments")
        params = _segments(n, (("start", "s", "segment start"), ("stop", "s", "segment end"),
                               ("level", "mm", "x_d on the segment")), tunable=("level",))
        outputs = POSITION_OUTPUTS

        def output(self, t, x, u, p):
            t0, t1, level = elements(p, "start"), elements(p, "stop"), elements(p, "level")
            pieces = [(level[i], _inside(t, t0[i], t1[i], i == n - 1)) for i in range(n)]
            return {"x_ref": sp.Piecewise(*pieces, (0, True)), "x_ref_dot": 0, "x_ref_ddot": 0}

    return SquareReference


@lru_cache(maxsize=None)
def sine_reference_class(n: int) -> type:
    """Sines on n segments: x_d = offset_i + amplitude_i sin(2 pi frequency_i t + phi_i) on
    [start_i, stop_i) (the end of the last included), the phase continuous across segments (0 at
    the start of the first); `initial` outside them. Analytic derivatives."""

    class SineReference(Block):
        __doc__ = sine_reference_class.__doc__.replace("n segments", f"{n} segments")
        params = {**_segments(n, (("start", "s", "segment start"), ("stop", "s", "segment end"),
                                  ("offset", "mm", "mean of x_d on the segment"),
                                  ("amplitude", "mm", "amplitude of x_d on the segment"),
                                  ("frequency", "Hz", "frequency of x_d on the segment")),
                               tunable=("offset", "amplitude")),
                  "initial": Param(0.0, "mm", "x_d outside the segments", tunable=True)}
        outputs = POSITION_OUTPUTS

        def output(self, t, x, u, p):
            t0, t1 = elements(p, "start"), elements(p, "stop")
            mean, amp, f = elements(p, "offset"), elements(p, "amplitude"), elements(p, "frequency")
            phase, pieces = sp.S.Zero, ([], [], [])
            for i in range(n):
                w = 2 * sp.pi * f[i]
                a = w * t + (phase - w * t0[i])
                inside = _inside(t, t0[i], t1[i], i == n - 1)
                for j, value in enumerate((mean[i] + amp[i] * sp.sin(a), amp[i] * w * sp.cos(a),
                                           -amp[i] * w * w * sp.sin(a))):
                    pieces[j].append((value, inside))
                phase = phase + w * (t1[i] - t0[i])
            return {name: sp.Piecewise(*pieces[j], (p.initial if j == 0 else 0, True))
                    for j, name in enumerate(POSITION_OUTPUTS)}

    return SineReference


@lru_cache(maxsize=None)
def expr_reference_class(formula: str) -> type:
    """x_d = the formula in t from `start_time` on, `initial` before; derivatives by SymPy."""
    try:
        exprs = with_derivatives(formula, 2)
    except ExpressionError as e:
        raise ControllerError(f"reference expr: {e}") from None

    class ExprReference(Block):
        __doc__ = f"x_d = {formula} from `start_time` on, `initial` before; derivatives by SymPy."
        params = {"start_time": Param(0.0, "s", "time from which the formula applies (the scenario's start)"),
                  "initial": Param(0.0, "mm", "x_d before start", tunable=True)}
        outputs = POSITION_OUTPUTS

        def output(self, t, x, u, p):
            values = [e.xreplace({T: t}) for e in exprs]
            return {name: sp.Piecewise((p.initial if j == 0 else 0, t < p.start_time), (values[j], True))
                    for j, name in enumerate(POSITION_OUTPUTS)}

    ExprReference.formula = formula
    return ExprReference


def position_reference(kind: str = "step", *, at=None, value=None, initial=None, start=None, segments=(),
                       expr: str = "") -> Block:
    """The x_d block of a scenario's [reference] table (cosim/scenario.py):

    kind "step":   x_d = initial before `at`, `value` after.
    kind "square": `segments` = [[start, stop, level], ...]; 0 outside them.
    kind "sine":   `segments` = [[start, stop, offset, amplitude, frequency_hz], ...] with a
                   continuous phase across segments (the end of the last one included);
                   `initial` outside them.
    kind "expr":   `expr`, a formula in t (e.g. "45 + 15*sin(0.01*pi*(t - 10))"), applied from
                   `start` on; `initial` before.
    """
    given = {k: v for k, v in (("at", at), ("value", value), ("initial", initial), ("start", start))
             if v is not None}
    if kind not in REFERENCE_KINDS:
        raise ControllerError(f"reference kind {kind!r} is not one of {', '.join(REFERENCE_KINDS)}")
    rows = [tuple(r) for r in segments]
    if kind == "step":
        return _make(StepReference, given)
    if kind == "expr":
        if "start" in given:
            given["start_time"] = given.pop("start")
        return _make(expr_reference_class(expr), given)
    width, cls, columns = ((3, square_reference_class, ("start", "stop", "level")) if kind == "square" else
                           (5, sine_reference_class, ("start", "stop", "offset", "amplitude", "frequency")))
    if not rows or any(len(r) != width for r in rows):
        raise ControllerError(f"reference kind {kind!r}: segments must be a non-empty list of "
                              f"[{', '.join(columns)}] rows, got {segments!r}")
    values = {f"{c}_{i}": r[j] for i, r in enumerate(rows) for j, c in enumerate(columns)}
    return _make(cls(len(rows)), {**given, **values})


def _make(cls, values) -> Block:
    try:
        return cls(**values)
    except ModelError as e:
        raise ControllerError(f"reference: {e}") from None


@lru_cache(maxsize=None)
def stiffness_reference_class(formulas: tuple) -> type:
    """S_d(t) from segments [start_i, stop_i) each with a formula in t in units of 1e-6 N m^2."""
    try:
        exprs = [with_derivatives(f)[0] for f in formulas]
    except ExpressionError as e:
        raise ControllerError(f"stiffness reference: {e}") from None
    n = len(formulas)

    class StiffnessReference(Block):
        __doc__ = ("S_d(t) in N m^2: a formula in t on each segment [start_i, stop_i) (in units of `unit`, "
                   "1e-6 N m^2 as Eqs 37-38; the end of the last segment included), `initial` outside them.")
        params = {**(_segments(n, (("start", "s", "segment start"), ("stop", "s", "segment end"))) if n else {}),
                  "initial": Param(662.7, "1", "S_d outside the segments, in `unit` (S_b with all SMA-3 "
                                   "martensite)", tunable=True),
                  "unit": Param(S_UNIT, "N.m2", "the unit of the formulas and of initial (Eqs 37-38)")}
        outputs = {"S_d": Port("N.m2", "desired bending stiffness S_d, Eqs 37-38")}

        def output(self, t, x, u, p):
            if not n:
                return {"S_d": p.initial * p.unit}
            t0, t1 = elements(p, "start"), elements(p, "stop")
            pieces = [(exprs[i].xreplace({T: t}), _inside(t, t0[i], t1[i], i == n - 1)) for i in range(n)]
            return {"S_d": sp.Piecewise(*pieces, (p.initial, True)) * p.unit}

    StiffnessReference.formulas = formulas
    return StiffnessReference


def stiffness_reference(segments=(), initial=None) -> Block:
    """The S_d block of a closed-loop [stiffness] table: segments [[start, stop, formula], ...]."""
    rows = [tuple(r) for r in segments]
    if any(len(r) != 3 for r in rows):
        raise ControllerError(f"stiffness reference: segments must be [start, stop, formula] rows, got {segments!r}")
    values = {f"{c}_{i}": r[j] for i, r in enumerate(rows) for j, c in enumerate(("start", "stop"))}
    if initial is not None:
        values["initial"] = initial
    return _make(stiffness_reference_class(tuple(r[2] for r in rows)), values)


@lru_cache(maxsize=None)
def on_off_class(n: int) -> type:
    """i_SMA-3 = current_i inside pulse i, 0 outside."""

    class OnOffStiffness(Block):
        __doc__ = ("The open-loop on-off stiffness schedule: i_SMA-3 = current_i on [start_i, stop_i), "
                   "0 outside (Fig. 3, Figs 9-10).")
        params = _segments(n, (("start", "s", "pulse start"), ("stop", "s", "pulse end"),
                               ("current", "A", "SMA-3 current in the pulse"))) if n else {}
        outputs = {"i_sma3": Port("A", "SMA-3 heating current")}

        def output(self, t, x, u, p):
            if not n:
                return {"i_sma3": 0}
            t0, t1, i = elements(p, "start"), elements(p, "stop"), elements(p, "current")
            return {"i_sma3": sp.Piecewise(*[(i[k], _inside(t, t0[k], t1[k], False)) for k in range(n)], (0, True))}

    return OnOffStiffness


def on_off_stiffness(pulses=()) -> Block:
    """The schedule of an open-loop [stiffness] table: pulses [[start, stop, current_A], ...]."""
    rows = [tuple(r) for r in pulses]
    if any(len(r) != 3 for r in rows):
        raise ControllerError(f"stiffness schedule: pulses must be [start, stop, current] rows, got {pulses!r}")
    values = {f"{c}_{i}": r[j] for i, r in enumerate(rows) for j, c in enumerate(("start", "stop", "current"))}
    return _make(on_off_class(len(rows)), values)
