"""The paper's proposed position controller: feed-forward from the estimated bending force,
plus RBF and sliding-mode compensation (Eqs 12-24)."""

from __future__ import annotations

import dataclasses
import math

from .base import Controller, sat, saturate
from .rbf import CENTRES, RbfNetwork


@dataclasses.dataclass
class EstimatedForceController(Controller):
    """V_SMA-2 = f2(x, i_SMA-3, F_d) + psi (u_RBF + u_SMC)                         (Eqs 20, 23)

    beta_d  = p3 x_d^3 + p2 x_d^2 + p1 x_d + p0        [deg, x_d in mm]           (Eq 13)
    F_d     = beta_d S_b / (L d), S_b the estimated stiffness                      (Eq 10)
    f2      = n1 + n2 (F_d - n3)^3 heating, m1 + m2 (F_d - m3)^3 cooling          (Eq 14)
    u_SMC   = q s + eps sat(s / delta),  s = c e + de/dt                           (Eqs 21-22)
    u_RBF   = W^T H(e, de/dt), W <- W + alpha s H                                  (Eqs 16-19, 24)

    Signs: e = x_d - x (READING.md item 16; the printed e = x - x_d with positive gains
    would be positive feedback). de/dt = dx_d/dt - (x(k) - x(k-1))/dt, so a reference step
    injects no derivative impulse. The feed-forward branch is heating while the estimated
    force rises, cooling while it falls (by more than `branch_band` per sample), held
    otherwise. The output is clipped to [V_min, V_max], the driver's range; the RBF does not
    learn while the output is saturated in the direction of s (anti-windup).
    """

    inputs = ("x_ref", "x_ref_dot", "x_meas", "S_b_est")
    outputs = ("V_sma2", "F_d_est", "V_ff")
    # Table 3
    p3: float = 0.1e-3
    p2: float = -0.70e-2
    p1: float = 1.277
    p0: float = -0.533
    n1: float = 4.4
    n2: float = 5.0
    n3: float = 0.806      # not in the paper: the plant's own Eq 14 fit (docs/model.md)
    m1: float = 3.7
    m2: float = 5.0
    m3: float = 0.768      # not in the paper: the plant's own Eq 14 fit
    psi: float = 1.458e-2
    delta: float = 4.0
    q: float = 3.7
    eps: float = 0.01
    c: float = 5.0
    alpha: float = 0.01
    sigma: float = 35.0
    centres: tuple = CENTRES
    rbf_update: str = "per_sample"
    rbf_limit: float = math.inf
    # geometry of Eq 10 (Table 1) and the driver
    L: float = 0.1
    d: float = 8e-3
    V_min: float = 0.0
    V_max: float = 6.0
    branch_band: float = 1e-4
    anti_windup: bool = True

    def reset(self):
        self.rbf = RbfNetwork(self.centres, self.sigma, self.alpha, self.rbf_update, self.rbf_limit)
        self.x_prev = None
        self.F_prev = None
        self.heating = True

    def bending_angle(self, x_d: float) -> float:
        """Eq 13, in rad."""
        return math.radians(((self.p3 * x_d + self.p2) * x_d + self.p1) * x_d + self.p0)

    def feed_forward(self, force: float, heating: bool) -> float:
        """Eq 14."""
        if heating:
            return self.n1 + self.n2 * (force - self.n3) ** 3
        return self.m1 + self.m2 * (force - self.m3) ** 3

    def step(self, t, u):
        x_d, x = u["x_ref"], u["x_meas"]
        force = self.bending_angle(x_d) * u["S_b_est"] / (self.L * self.d)
        if self.F_prev is not None:
            if force > self.F_prev + self.branch_band:
                self.heating = True
            elif force < self.F_prev - self.branch_band:
                self.heating = False
        self.F_prev = force
        v_ff = self.feed_forward(force, self.heating)
        e = x_d - x
        de = u["x_ref_dot"] - ((x - self.x_prev) / self.dt if self.x_prev is not None else 0.0)
        self.x_prev = x
        s = self.c * e + de
        H = self.rbf.hidden(e, de)
        u_rbf = self.rbf.output(H)
        u_smc = self.q * s + self.eps * sat(s / self.delta)
        v = v_ff + self.psi * (u_rbf + u_smc)
        if not (self.anti_windup and ((v >= self.V_max and s > 0) or (v <= self.V_min and s < 0))):
            self.rbf.learn(s, H, self.dt)
        return {"V_sma2": saturate(v, self.V_min, self.V_max), "F_d_est": force, "V_ff": v_ff}
