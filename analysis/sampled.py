"""The exact discrete-time linearisation of a sampled block of the block language, from its
declaration: the Jacobians of its update and output expressions (SymPy) at an operating point.

A sampled block with period dt is, at its sample instants t_k = offset + k dt,

    m(k+1) = f(m(k), u(k))            update(): the memories from their pre() values and the inputs
    y(k)   = g(m(k+1), u(k))          output(): from the NEW memories (what the FMU and the master
                                      show just after a sample) and the inputs of the instant

with m(k) the memories before sample k. Linearised at an operating point (m*, u*):

    dm(k+1) = A dm(k) + B du(k)       A = df/dm, B = df/du
    dy(k)   = C dm(k) + D du(k)       C = dg/dm A, D = dg/dm B + dg/du

(the outputs of the new memories put the update's input gain B into D: a controller that
reads x(k) and commands from that same sample has a direct feedthrough). The sample counter is
not a state: the linearisation is that of a generic sample (k >= 1; a declaration's first-sample
branches, Eq(k, 0), are not taken).

Saturations (`maximum`, `minimum`, hence `clip`, `sat`) and Piecewise are linearised at the
operating point: the branch that holds there, with its derivative. The operating point must not
sit on a kink (a saturation's two arguments equal): linearise() says so instead of choosing a
side. A saturation that is inactive there contributes its argument's derivative (gain 1); an
active one contributes 0.

`steady_state` finds the operating point's memories by iterating the block's update with
constant inputs until its memories stop changing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np
import sympy as sp
from sympy.logic.boolalg import BooleanAtom
from sympy.polys.domains import QQ
from sympy.polys.matrices import DomainMatrix

from smarobot.models.block import Block
from smarobot.models.diagram import block_equations
from smarobot.models.errors import SmarobotError
from smarobot.models.functions import maximum, minimum
from smarobot.models.sampled import COUNTER, SampledBlock

GENERIC_SAMPLE = 10**6      # the sample index k of the linearisation: no first-sample branch
KINK_TOL = 1e-9             # relative: a maximum/minimum whose arguments are this close is on its kink


class LinearisationError(SmarobotError, ValueError):
    """A block or an operating point that has no linearisation; the message says why."""


_EQUATIONS: dict = {}
_NODE = "b"


def equations(cls) -> dict:
    """The block's own equations in its own symbols (checked as Diagram.compile checks them),
    made once per class: {"p", "x", "u": name -> symbol, "sample": memory -> update, "out": output -> expr}."""
    raw = _EQUATIONS.get(cls)
    if raw is None:
        if not (isinstance(cls, type) and issubclass(cls, SampledBlock)):
            raise LinearisationError(f"{getattr(cls, '__name__', cls)!r} is not a sampled block (a SampledBlock "
                                     f"of smarobot.models): only a sampled block has a discrete linearisation")
        blk = cls()
        raw = dict(block_equations(blk, _NODE, "LinearisedBlock"))
        if blk.states or raw["events"]:
            raise LinearisationError(f"{cls.__name__}: a sampled block with continuous states or state events "
                                     f"has no discrete-time linearisation of its own")
        raw["k"] = sp.Symbol(f"{_NODE}.{COUNTER}", real=True)
        # memories in declaration order, a memory without an update kept; outputs in order
        update = [raw["sample"].get(n, raw["x"][n]) for n in cls.memories]
        raw["cse_update"] = sp.cse(update, symbols=sp.numbered_symbols("_f"))
        raw["cse_output"] = sp.cse([raw["out"][n] for n in cls.outputs], symbols=sp.numbered_symbols("_g"))
        _EQUATIONS[cls] = raw
    return raw


@dataclass
class Linearisation:
    """x+ = A x + B u, y = C x + D u at the sample period dt, about (memories, inputs)."""
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    states: list                    # memory names
    inputs: list
    outputs: list
    memories: dict = field(default_factory=dict)     # the operating point: memories before a sample
    values: dict = field(default_factory=dict)       #                      and the inputs

    def ss(self) -> ct.StateSpace:
        """As a python-control discrete StateSpace at dt (all memories kept: not minimal)."""
        return ct.ss(self.A, self.B, self.C, self.D, self.dt, inputs=self.inputs, outputs=self.outputs,
                     states=self.states)

    def siso(self, inp: str, out: str, gain: float = 1.0) -> ct.StateSpace:
        """From one input to one output, scaled by `gain` (all memories kept: not minimal)."""
        i, o = self._index(self.inputs, inp, "input"), self._index(self.outputs, out, "output")
        return ct.ss(self.A, self.B[:, [i]] * gain, self.C[[o], :], self.D[[o]][:, [i]] * gain, self.dt)

    def tf(self, inp: str, out: str, gain: float = 1.0) -> ct.TransferFunction:
        """From one input to one output, scaled by `gain`, in lowest terms (transfer_function)."""
        sys = self.siso(inp, out, gain)
        return transfer_function(sys.A, sys.B, sys.C, sys.D, self.dt)

    @staticmethod
    def _index(names, name, what):
        if name not in names:
            raise LinearisationError(f"the block has no {what} {name!r} ({what}s: {', '.join(names)})")
        return names.index(name)


def _block(block) -> Block:
    return block() if isinstance(block, type) else block


def steady_state(block, inputs: dict, hold: dict | None = None, samples: int = 2000, tol: float = 1e-12,
                 start: dict | None = None) -> dict:
    """The memories before a sample once the block, fed constant `inputs`, has stopped changing:
    from its start values, the first sample (k = 0: its first-sample branches initialise the
    histories from the inputs), then `hold` (memories set to given values, e.g. the command an
    integrating controller holds at the operating point), then generic samples until the
    memories are a fixed point (at most `samples`); LinearisationError otherwise. `start`: memories
    to iterate from instead (generic samples only, no first sample and no `hold`), e.g. the steady
    state of the same block with another gain, which a slow filter reaches in hundreds of samples.
    The block's own update expressions are evaluated (in numbers), as in linearize()."""
    blk = _block(block)
    cls = type(blk)
    raw = equations(cls)
    u = _inputs(cls, inputs)
    names = list(cls.memories)
    bad = sorted(set(hold or {}) - set(names))
    if bad:
        raise LinearisationError(f"{cls.__name__} has no memory {bad[0]!r} (memories: {', '.join(names)})")
    base = {raw["p"][n]: sp.Float(blk.param_value(n)) for n in cls.params}
    base.update({raw["u"][n]: sp.Float(v) for n, v in u.items()})
    m = {n: blk.start_value(n) for n in names} if start is None else {n: float(start[n]) for n in names}
    last = m
    for k in range(0 if start is None else 1, samples + 1):
        point = {**base, raw["k"]: sp.Integer(0 if k == 0 else GENERIC_SAMPLE),
                 **{raw["x"][n]: sp.Float(v) for n, v in m.items()}}
        new = dict(zip(names, (float(v) for v in _forward(cls, raw["cse_update"], [], point, 0)[0])))
        if k == 0:
            new.update({n: float(v) for n, v in (hold or {}).items()})
        elif all(abs(new[n] - m[n]) <= tol * max(1.0, abs(m[n])) for n in names):
            return new
        m, last = new, m
    moving = [n for n in names if abs(m[n] - last[n]) > tol * max(1.0, abs(last[n]))]
    raise LinearisationError(f"{cls.__name__}: no steady state after {samples} samples at constant inputs "
                             f"({', '.join(f'{n} = {v:g}' for n, v in u.items())}): {', '.join(moving)} still move")


def _inputs(cls, values: dict) -> dict:
    missing = [n for n in cls.inputs if n not in values]
    if missing:
        raise LinearisationError(f"{cls.__name__}: the operating point gives no value for the input "
                                 f"{missing[0]!r} (inputs: {', '.join(cls.inputs)})")
    return {n: float(values[n]) for n in cls.inputs}


def linearize(block, inputs: dict, memories: dict | None = None, hold: dict | None = None,
              start: dict | None = None) -> Linearisation:
    """The block's linearisation at a generic sample (k >= 1) about `inputs` and `memories` (the
    memories before the sample; default: steady_state(block, inputs, hold, start=start)). The
    block's parameters are those of the instance (a class: its declared values)."""
    blk = _block(block)
    cls = type(blk)
    raw = equations(cls)
    u = _inputs(cls, inputs)
    m = steady_state(blk, u, hold, start=start) if memories is None else dict(memories)
    names = list(cls.memories)
    missing = [n for n in names if n not in m]
    if missing:
        raise LinearisationError(f"{cls.__name__}: the operating point gives no value for the memory {missing[0]!r}")
    xs, us = [raw["x"][n] for n in names], [raw["u"][n] for n in cls.inputs]
    point = {raw["p"][n]: sp.Float(blk.param_value(n)) for n in cls.params}
    point[raw["k"]] = sp.Integer(GENERIC_SAMPLE)
    point.update({raw["x"][n]: sp.Float(m[n]) for n in names})
    point.update({raw["u"][n]: sp.Float(u[n]) for n in cls.inputs})
    one, other = (_jacobians(cls, raw, xs + us, point, side) for side in (0, 1))
    if any(not np.allclose(p, q, rtol=1e-12, atol=1e-15) for p, q in zip(one, other)):
        raise LinearisationError(f"{cls.__name__}: the operating point sits on the kink of a saturation "
                                 f"(maximum/minimum with equal arguments) whose two sides give different "
                                 f"linearisations; choose an operating point with the saturation inactive "
                                 f"(a command inside its range)")
    n = len(xs)
    Jf, Jg = one
    A, B, Gx, Gu = Jf[:, :n], Jf[:, n:], Jg[:, :n], Jg[:, n:]
    return Linearisation(A, B, Gx @ A, Gx @ B + Gu, float(blk.param_value("period")), names, list(cls.inputs),
                         list(cls.outputs), m, u)


def _jacobians(cls, raw, wrt, point, side) -> tuple:
    """(df/d(m, u) at the point, dg/d(m, u) at the new memories f(m, u) and the same inputs)."""
    values, Jf = _forward(cls, raw["cse_update"], wrt, point, side)
    at_new = {**point, **dict(zip(wrt[:len(values)], values))}
    return Jf, _forward(cls, raw["cse_output"], wrt, at_new, side)[1]


def _forward(cls, cse, wrt, point, side) -> tuple:
    """Values and Jacobian (by `wrt`) of common-subexpression-eliminated expressions at `point`, by
    forward differentiation along the subexpressions: each small node is differentiated
    symbolically and evaluated in numbers (one whole controller update differentiated as a tree
    costs seconds). A maximum/minimum on its kink (equal arguments) is differentiated as its
    argument `side` (0 or 1)."""
    subs, reduced = cse
    zero = np.zeros(len(wrt))
    value = dict(point)
    grad = {s: np.eye(len(wrt))[i] for i, s in enumerate(wrt)}

    def node(e):
        for fn in e.atoms(maximum, minimum):
            a, b = (float(arg.xreplace(value)) for arg in fn.args)
            if abs(a - b) <= KINK_TOL * max(1.0, abs(a), abs(b)):
                e = e.xreplace({fn: fn.args[side]})
        v = e.xreplace(value)
        if isinstance(v, BooleanAtom):                  # a condition the subexpressions share
            return v, zero
        try:
            v = sp.Float(float(v))
        except TypeError:
            raise LinearisationError(f"{cls.__name__}: cannot evaluate {e} at the operating point (got {v})") from None
        g = zero
        for s in e.free_symbols:
            if s in grad and grad[s].any():
                g = g + float(sp.diff(e, s).xreplace(value)) * grad[s]
        return v, g

    for t, e in subs:
        value[t], grad[t] = node(e)
    out = [node(e) for e in reduced]
    return [v for v, _ in out], (np.array([g for _, g in out]) if out else np.zeros((0, len(wrt))))


# --- transfer functions ------------------------------------------------------------------------------
def _structural(A, B, C) -> list:
    """The states that the input reaches and that reach the output, read off the exact zeros of
    A, B and C (the Jacobians' zeros are structural: a memory an update does not use)."""
    n = A.shape[0]

    def closure(seed, edges):
        seen, todo = set(seed), list(seed)
        while todo:
            i = todo.pop()
            for j in edges(i):
                if j not in seen:
                    seen.add(j)
                    todo.append(j)
        return seen

    reached = closure([i for i in range(n) if B[i].any()], lambda i: np.flatnonzero(A[:, i]))
    seen = closure([i for i in range(n) if C[:, i].any()], lambda i: np.flatnonzero(A[i, :]))
    return sorted(reached & seen)


def transfer_function(A, B, C, D, dt: float) -> ct.TransferFunction:
    """The SISO system x+ = A x + B u, y = C x + D u as a transfer function in lowest terms, in
    exact rational arithmetic: the states the input does not reach or the output does not see are
    dropped (structurally), then num/den = (D det(zI - A) + det(zI - A + BC) - det(zI - A)) /
    det(zI - A) with the Jacobian entries as exact rationals, and the common factors cancelled by
    a polynomial gcd. Floating-point minimal realisations would leave the repeated poles at z = 1
    of incremental controllers (Jordan blocks) and their cancellations perturbed by sqrt(eps)."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in (A, B, C, D))
    keep = _structural(A, B, C)
    A, B, C = A[np.ix_(keep, keep)], B[keep], C[:, keep]

    z = sp.Symbol("z")
    q = lambda M: DomainMatrix([[QQ.convert(sp.Rational(float(v))) for v in row] for row in M],  # noqa: E731
                               M.shape, QQ)
    d = sp.Rational(float(D[0, 0]))
    charpoly = lambda M: sp.Poly([QQ.to_sympy(c) for c in M.charpoly()], z, domain="QQ")  # noqa: E731
    Aq = q(A)
    den = charpoly(Aq) if keep else sp.Poly(1, z, domain="QQ")
    coupled = charpoly(Aq - q(B) * q(C)) if keep else den     # det(zI - A + BC)
    num = d * den + coupled - den
    g = sp.gcd(num, den)
    num, den = sp.div(num, g)[0], sp.div(den, g)[0]
    lead = den.LC()
    to_float = lambda P: [float(c / lead) for c in P.all_coeffs()]  # noqa: E731
    return ct.tf(to_float(num) if not num.is_zero else [0.0], to_float(den), dt)


__all__ = ["Linearisation", "LinearisationError", "equations", "linearize", "steady_state", "transfer_function"]
