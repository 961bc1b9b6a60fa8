"""The RBF network of Eqs 16-19 and 24, shared by the position and the stiffness controller."""

from __future__ import annotations

import math

# Table 3: nine centres D_1..D_9 on the diagonal of the (e, de/dt) plane, width 35.
CENTRES = ((-5.0, -5.0), (-2.5, -2.5), (-1.0, -1.0), (-0.5, -0.5), (0.0, 0.0),
           (0.5, 0.5), (1.0, 1.0), (2.5, 2.5), (5.0, 5.0))


class RbfNetwork:
    """u_RBF = W^T H (Eq 16), h_n = exp(-||X - D_n||^2 / (2 sigma^2)) (Eq 17), X = [e, de/dt] (Eq 18).

    The printed Eq 17 has the unsquared norm; the squared norm is the Gaussian RBF meant
    (READING.md item 18). Learning, Eq 24: W <- W + alpha s H per sample ("per_sample",
    what makes the loop act within seconds) or W <- W + alpha s H dt ("continuous").
    `limit` bounds |u_RBF| (Eq 15 assumes |psi u_RBF| <= aleph_1) by scaling W back.
    """

    def __init__(self, centres=CENTRES, width=35.0, rate=0.01, update="per_sample", limit=math.inf):
        if update not in ("per_sample", "continuous"):
            raise ValueError(f"rbf_update must be 'per_sample' or 'continuous', got {update!r}")
        self.centres, self.rate, self.update, self.limit = tuple(centres), rate, update, limit
        self.inv_2s2 = 1.0 / (2.0 * width * width)
        self.reset()

    def reset(self):
        self.W = [0.0] * len(self.centres)

    def hidden(self, e: float, de: float) -> list:
        k = self.inv_2s2
        return [math.exp(-((e - c0) ** 2 + (de - c1) ** 2) * k) for c0, c1 in self.centres]

    def output(self, H) -> float:
        return sum(w * h for w, h in zip(self.W, H))

    def learn(self, s: float, H, dt: float):
        gain = self.rate * s * (dt if self.update == "continuous" else 1.0)
        self.W = [w + gain * h for w, h in zip(self.W, H)]
        u = self.output(H)
        if abs(u) > self.limit:
            scale = self.limit / abs(u)
            self.W = [w * scale for w in self.W]
