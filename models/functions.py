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


CUSTOM_FUNCTIONS = {"gauss_noise": gauss_noise}


def python_namespace() -> dict:
    """Name -> Python implementation, for sympy.lambdify."""
    return {name: f.python for name, f in CUSTOM_FUNCTIONS.items()}
