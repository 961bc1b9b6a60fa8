"""Sampled blocks: discrete states updated at periodic sample instants (Modelica's
`when sample(offset, period)`), mixed freely with continuous blocks in one diagram.

    class SampledPI(SampledBlock):
        '''u(k) = u(k-1) + Kp (e(k) - e(k-1)) + Ki period e(k)'''
        params   = {"period": Param(0.05, "s", "sample period"),
                    "Kp": Param(0.5, "V/mm", "proportional gain"), "Ki": Param(0.1, "V/(mm.s)", "integral gain")}
        inputs   = {"e": Port("mm", "control error")}
        outputs  = {"u": "V"}
        memories = {"u": Memory(0.0, "V", "output held since the last sample"),
                    "e1": Memory(0.0, "mm", "error at the last sample")}

        def update(self, k, x, u, p):
            return {"u": x.u + p.Kp * (u.e - x.e1) + p.Ki * p.period * u.e, "e1": u.e}

        def output(self, t, x, u, p):
            return {"u": x.u}

The block samples at t_k = offset + k period, k = 0, 1, 2, ... ; `period` (required) and
`offset` (optional, 0 when not declared) are ordinary parameters of the block, so they are
tunable before initialisation like any other (`SampledPI(period=0.01)`, or `ctrl.period` in the
FMU). Instants are computed from the integer k, never accumulated.

`update(k, x, u, p)` returns the new values of memories (or re-initialised states) at a sample
instant. Every right-hand side sees the values from just before the instant (Modelica's pre()):
the memories of this block and of every other block, the continuous states, and the inputs,
which are the continuous part's values at the instant. All blocks that sample at one instant
update simultaneously. `k` is the index of the sample being taken (0 at the first); the flat
model keeps it in the memory `block.n_samples` (the number of samples taken so far), so an FMU
state snapshot holds it.

Outputs are given by `output()` as for any block; written in memories they are piecewise
constant. An output that uses an input directly is a feedthrough like any other, and the
diagram's algebraic-loop check sees it. A sampled block may also have continuous states,
`deriv()` and `events()`.

Vectors: `vector("w", 9, Memory(0.0, "V", "RBF weight"))` declares w_0 .. w_8 (a start or
value may be a list of 9 numbers); `elements(x, "w")` reads them back as a list in equations
and `assign("w", values)` writes them in an update.
"""

from __future__ import annotations

from dataclasses import replace

from .block import Block, Memory, ModelError, Param, State
from .functions import maximum, minimum
from .units import parse_unit

PERIOD, OFFSET = "period", "offset"
COUNTER = "n_samples"          # the memory that counts samples, added to every sampled block


class SampledBlock(Block):
    """Base class of sampled blocks; see the module docstring."""

    def update(self, k, x, u, p) -> dict:
        """New values of memories at a sample instant, from pre() values; k is the sample index."""
        return {}

    @classmethod
    def check_declaration(cls):
        super().check_declaration()
        kind = cls.__name__
        decl = cls.params.get(PERIOD)
        if decl is None:
            raise ModelError(f"{kind}: a sampled block needs a parameter {PERIOD!r}, its sample period, "
                             f"e.g. params = {{{PERIOD!r}: Param(0.05, \"s\", \"sample period\"), ...}}")
        for name in (PERIOD, OFFSET):
            d = cls.params.get(name)
            if d is not None and not parse_unit(d.unit).same_as(parse_unit("s")):
                raise ModelError(f"{kind}.params[{name!r}]: a sample {name} is a time; its unit must be 's', "
                                 f"not {d.unit!r}")
        if not decl.value > 0:
            raise ModelError(f"{kind}.params[{PERIOD!r}]: the sample period must be positive, got {decl.value}")
        for group in ("params", "states", "memories"):
            if COUNTER in getattr(cls, group):
                raise ModelError(f"{kind}.{group}: {COUNTER!r} is reserved for the sample counter of a "
                                 f"sampled block; choose another name")


# --- vectors of scalars ---------------------------------------------------------------
def vector(name: str, n: int, decl) -> dict:
    """`n` scalar declarations name_0 .. name_{n-1} from one Param, State or Memory.

    The decl's value (Param) or start (State, Memory) is either one number for all
    elements or a sequence of n numbers; descriptions get the element index.
    """
    if not (isinstance(n, int) and n > 0):
        raise ModelError(f"vector {name!r}: the length must be a positive integer, got {n!r}")
    if not isinstance(decl, (Param, State, Memory)):
        raise ModelError(f"vector {name!r}: expected a Param, State or Memory, got {type(decl).__name__}")
    field = "value" if isinstance(decl, Param) else "start"
    given = getattr(decl, field)
    if isinstance(given, (list, tuple)):
        if len(given) != n:
            raise ModelError(f"vector {name!r}: {len(given)} {field}s given for {n} elements")
        values = [float(v) for v in given]
    else:
        values = [float(given)] * n
    out = {}
    for i, v in enumerate(values):
        desc = f"{decl.description} [{i}]" if decl.description else f"{name}[{i}]"
        out[f"{name}_{i}"] = replace(decl, **{field: v, "description": desc})
    return out


def elements(ns, name: str) -> list:
    """The symbols name_0, name_1, ... of a namespace (x, p), in order, as declared by vector()."""
    symbols = ns._symbols
    out = []
    while f"{name}_{len(out)}" in symbols:
        out.append(symbols[f"{name}_{len(out)}"])
    if not out:
        getattr(ns, f"{name}_0")        # the namespace's own error lists what exists
    return out


def assign(name: str, values) -> dict:
    """{name_0: values[0], ...}: an update of a vector declared by vector()."""
    return {f"{name}_{i}": v for i, v in enumerate(values)}


# --- functions controllers need (compositions of models/functions.py) -----------------
def clip(value, lo, hi):
    """lo if value < lo, hi if value > hi, else value."""
    return minimum(maximum(value, lo), hi)


def sat(value):
    """The boundary-layer sign function: value clipped to [-1, 1]."""
    return clip(value, -1, 1)


__all__ = ["SampledBlock", "vector", "elements", "assign", "clip", "sat"]
