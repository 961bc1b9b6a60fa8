"""Reference signals: the desired position x_d (with its derivatives) and the desired stiffness S_d."""

from __future__ import annotations

import dataclasses
import math

from .base import Controller, ControllerError
from .expressions import ExpressionError, compile_expr


@dataclasses.dataclass
class PositionReference(Controller):
    """x_d(t) in mm, with dx_d/dt and d2x_d/dt2 (zero where x_d is piecewise constant).

    kind "step":   x_d = initial before `at`, `value` after.
    kind "square": `segments` = [[start, stop, level], ...]; 0 outside them.
    kind "sine":   `segments` = [[start, stop, offset, amplitude, frequency_hz], ...] with a
                   continuous phase across segments (the end of the last one included);
                   `initial` outside them.
    kind "expr":   `expr`, a formula in t (e.g. "45 + 15*sin(0.01*pi*(t - 10))"), applied from
                   `start` on; `initial` before.
    """

    inputs = ()
    outputs = ("x_ref", "x_ref_dot", "x_ref_ddot")
    kind: str = "step"
    at: float = 10.0
    value: float = 50.0
    initial: float = 0.0
    start: float = 0.0
    segments: tuple = ()
    expr: str = ""

    def __post_init__(self):
        kinds = ("step", "square", "sine", "expr")
        if self.kind not in kinds:
            raise ControllerError(f"reference kind {self.kind!r} is not one of {', '.join(kinds)}")
        if self.kind == "expr":
            try:
                self._f = compile_expr(self.expr, derivatives=2)
            except ExpressionError as e:
                raise ControllerError(f"reference expr: {e}") from None
        if self.kind == "sine":
            phase, self._sines = 0.0, []
            for seg in self.segments:
                t0, t1, offset, amp, f = seg
                self._sines.append((t0, t1, offset, amp, 2 * math.pi * f, phase - 2 * math.pi * f * t0))
                phase += 2 * math.pi * f * (t1 - t0)
        super().__post_init__()

    def __call__(self, t: float) -> tuple:
        if self.kind == "step":
            return (self.value if t >= self.at else self.initial), 0.0, 0.0
        if self.kind == "square":
            for t0, t1, level in self.segments:
                if t0 <= t < t1:
                    return level, 0.0, 0.0
            if self.segments and t == self.segments[-1][1]:      # the end of the last segment is in it
                return self.segments[-1][2], 0.0, 0.0
            return 0.0, 0.0, 0.0
        if self.kind == "sine":
            for k, (t0, t1, offset, amp, w, phi) in enumerate(self._sines):
                if t0 <= t < t1 or (k == len(self._sines) - 1 and t == t1):
                    a = w * t + phi
                    return offset + amp * math.sin(a), amp * w * math.cos(a), -amp * w * w * math.sin(a)
            return self.initial, 0.0, 0.0
        if t < self.start:
            return self.initial, 0.0, 0.0
        return tuple(f(t) for f in self._f)

    def step(self, t, u):
        x, dx, ddx = self(t)
        return {"x_ref": x, "x_ref_dot": dx, "x_ref_ddot": ddx}


@dataclasses.dataclass
class StiffnessReference(Controller):
    """S_d(t) in N m^2 from `segments` = [[start, stop, expr], ...] with expr in units of 1e-6 N m^2
    (the paper's Eqs 37-38, e.g. [80, 172, "750 + 10*sin(0.1*t)"]; the end of the last segment
    included, as in Eq 37); `initial` outside them."""

    inputs = ()
    outputs = ("S_d",)
    segments: tuple = ()
    initial: float = 662.7

    def __post_init__(self):
        try:
            self._f = [(t0, t1, compile_expr(e)[0]) for t0, t1, e in self.segments]
        except ExpressionError as e:
            raise ControllerError(f"stiffness reference: {e}") from None
        super().__post_init__()

    def __call__(self, t: float) -> float:
        for k, (t0, t1, f) in enumerate(self._f):
            if t0 <= t < t1 or (k == len(self._f) - 1 and t == t1):
                return f(t) * 1e-6
        return self.initial * 1e-6

    def step(self, t, u):
        return {"S_d": self(t)}


@dataclasses.dataclass
class OnOffStiffness(Controller):
    """The open-loop on-off stiffness schedule: i_SMA-3 = current inside each pulse, 0 outside.
    `pulses` = [[start, stop, current_A], ...] (Fig. 3, Figs 9-10)."""

    inputs = ()
    outputs = ("i_sma3",)
    pulses: tuple = ()

    def __call__(self, t: float) -> float:
        for t0, t1, i in self.pulses:
            if t0 <= t < t1:
                return i
        return 0.0

    def step(self, t, u):
        return {"i_sma3": self(t)}
