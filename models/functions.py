"""Functions beyond SymPy's that models may use; each has a C twin in fmu/runtime/smarobot_functions.h.

A function here is a SymPy Function with `c_name` (what the C printer emits) and
`python` (what the reference simulator evaluates); both must give the same numbers.
"""

from __future__ import annotations

import math

import sympy as sp

_M64 = (1 << 64) - 1


def _splitmix64(x: int) -> int:
    x = (x + 0x9E3779B97F4A7C15) & _M64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _M64
    return x ^ (x >> 31)


class gauss_noise(sp.Function):  # noqa: N801  (a SymPy function name, printed as is)
    """A standard-normal pseudo-random number, a pure function of (seed, k).

    gauss_noise(seed, floor(t * rate)) is seeded white noise held over 1/rate: the same
    sequence in the FMU and in the reference simulator, for any step size. splitmix64
    hashing and the Box-Muller transform. Its derivative is zero.
    """

    nargs = 2
    c_name = "smarobot_gauss_noise"

    def fdiff(self, argindex=1):
        return sp.S.Zero

    @staticmethod
    def python(seed, k) -> float:
        base = ((int(seed) & 0xFFFFFFFF) << 32 ^ (int(k) & _M64)) & _M64
        u1 = ((_splitmix64(base) >> 11) + 1) * 2.0**-53
        u2 = (_splitmix64(base ^ 0xD1B54A32D192ED03) >> 11) * 2.0**-53
        return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


class unit_step(sp.Function):  # noqa: N801
    """1 for x >= 0, else 0; the derivative of maximum/minimum. Its own derivative is zero."""

    nargs = 1
    c_name = "smarobot_step"

    @classmethod
    def eval(cls, x):
        if x.is_number:
            return sp.S.One if x >= 0 else sp.S.Zero

    def fdiff(self, argindex=1):
        return sp.S.Zero

    @staticmethod
    def python(x) -> float:
        return 1.0 if x >= 0 else 0.0


class maximum(sp.Function):  # noqa: N801
    """max(a, b), without SymPy's ordering analysis (which costs seconds on the plant's
    nested expressions: Max(a, b) tries to decide a >= b symbolically at every rebuild)."""

    nargs = 2
    c_name = "fmax"
    python = staticmethod(max)

    @classmethod
    def eval(cls, a, b):
        if a.is_number and b.is_number:
            return sp.Max(a, b)

    def fdiff(self, argindex=1):
        a, b = self.args
        return unit_step(a - b) if argindex == 1 else 1 - unit_step(a - b)


class minimum(sp.Function):  # noqa: N801
    """min(a, b), as maximum."""

    nargs = 2
    c_name = "fmin"
    python = staticmethod(min)

    @classmethod
    def eval(cls, a, b):
        if a.is_number and b.is_number:
            return sp.Min(a, b)

    def fdiff(self, argindex=1):
        a, b = self.args
        return unit_step(b - a) if argindex == 1 else 1 - unit_step(b - a)


class on_branch(sp.Function):  # noqa: N801
    """`heating` where the branch memory is 1 (> 1/2), `cooling` where it is 0: the value of
    branch heating + (1 - branch) cooling at both, with only the branch taken evaluated (each is
    a cosine, evaluated in every stage of every step). A function, not a Piecewise: SymPy folds a
    Piecewise that lands in another's condition (the SMA-3 heat's branch rates read R3(xi)) into
    both branches, which evaluates both again. Its C twin is a macro, so C evaluates one argument."""

    nargs = 3
    c_name = "smarobot_on_branch"

    @classmethod
    def eval(cls, branch, heating, cooling):
        if branch.is_number:
            return heating if branch > sp.Rational(1, 2) else cooling

    def fdiff(self, argindex=1):
        branch = self.args[0]
        if argindex == 1:                 # a step in branch: zero but at 1/2 (a memory: constant between events)
            return sp.S.Zero
        return on_branch(branch, 1, 0) if argindex == 2 else on_branch(branch, 0, 1)

    @staticmethod
    def python(branch, heating, cooling) -> float:
        return heating if branch > 0.5 else cooling


CUSTOM_FUNCTIONS = {"gauss_noise": gauss_noise, "unit_step": unit_step, "maximum": maximum, "minimum": minimum,
                    "on_branch": on_branch}


def python_namespace() -> dict:
    """Name -> Python implementation, for sympy.lambdify."""
    return {name: f.python for name, f in CUSTOM_FUNCTIONS.items()}
