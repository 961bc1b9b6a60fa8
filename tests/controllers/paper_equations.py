"""The paper's equations written out independently of the controllers, with Table 1/3 numbers.

Used by the tests as the hand computation the controllers' step() must match.
"""

import math

# Table 3
P3, P2, P1, P0 = 0.1e-3, -0.70e-2, 1.277, -0.533
N1, N2 = 4.4, 5.0
M1, M2 = 3.7, 5.0
N3, M3 = 0.806, 0.768          # the project's fit of the missing n3, m3 (controller defaults)
PSI, DELTA, Q, EPS, C, ALPHA, SIGMA = 1.458e-2, 4.0, 3.7, 0.01, 5.0, 0.01, 35.0
B, LAM, ZETA = 2.2e-2, 0.5, 0.2
C1, Q1, EPS1, DELTA1, PSI1, ALPHA1 = 0.21, 0.05, 0.42e-2, 4.0, 1.92e-2, 0.01
KP, KI, KD = 0.16, 0.01, 0.0
CENTRES = [(-5.0, -5.0), (-2.5, -2.5), (-1.0, -1.0), (-0.5, -0.5), (0.0, 0.0),
           (0.5, 0.5), (1.0, 1.0), (2.5, 2.5), (5.0, 5.0)]
# Table 1: L = 100 mm, d = 8 mm, E1 = 56 GPa, I1 = 6.359e-3 mm^4, I3 = 3.066e-3 mm^4
L, D = 0.1, 8e-3
E1, I1, I3 = 56e9, 6.359e-15, 3.066e-15
DT = 0.05


def beta_rad(x):
    """Eq 13 (degrees, x in mm), converted to rad."""
    deg = P3 * x**3 + P2 * x**2 + P1 * x + P0
    return deg * math.pi / 180.0


def force(x, s_b):
    """Eq 10: F = beta S_b/(L d)."""
    return beta_rad(x) * s_b / (L * D)


def v_heat(f):
    return N1 + N2 * (f - N3) ** 3


def v_cool(f):
    return M1 + M2 * (f - M3) ** 3


def sat(z):
    return max(-1.0, min(1.0, z))


def hidden(e, de, sigma=SIGMA):
    """Eq 17 with the squared Euclidean norm, X = [e, de]."""
    return [math.exp(-((e - a) ** 2 + (de - b) ** 2) / (2.0 * sigma**2)) for a, b in CENTRES]


def dot(w, h):
    return sum(a * b for a, b in zip(w, h))


def learned(w, rate, s, h):
    """Eq 24 per sample: W + alpha s H."""
    return [a + rate * s * b for a, b in zip(w, h)]
