"""Closed-loop stiffness control by SMC-RBF on the self-sensed stiffness (Eqs 35-36)."""

from __future__ import annotations

import dataclasses
import math

from .base import Controller, sat, saturate
from .rbf import CENTRES, RbfNetwork


@dataclasses.dataclass
class StiffnessSmcRbf(Controller):
    """V_SMA-3 = psi1 W1^T H1 + psi1 q1 s1 + psi1 eps1 sat(s1/delta1),  s1 = c1 e1 + de1/dt   (Eq 36)

    e1 = S_d - S_a (READING.md item 16), in 1e-6 N m^2 as the paper's gains are. The RBF has
    the structure of Eq 15 (Table 3's centres within +-5, width 35); its inputs are scaled by
    `rbf_input_scale` so that stiffness errors of order 100e-6 N m^2 fall among those centres
    (unscaled, every h_n is below 0.05 and the network never acts). It learns per sample,
    and not while the output is saturated in the direction of s1 (anti-windup). The plant's
    SMA-3 must be voltage driven (stiffness_heat.drive = 1). Output clipped to [0, V_max].
    """

    inputs = ("S_d", "S_a")
    outputs = ("V_sma3",)
    c1: float = 0.21           # Table 3
    q1: float = 0.05
    eps1: float = 0.42e-2
    delta1: float = 4.0
    psi1: float = 1.92e-2
    alpha1: float = 0.01
    sigma: float = 35.0
    centres: tuple = CENTRES
    rbf_update: str = "per_sample"
    rbf_limit: float = math.inf
    V_max: float = 5.0
    unit: float = 1e-6         # the stiffness unit of the gains [N m^2]
    rbf_input_scale: float = 0.05
    anti_windup: bool = True

    def reset(self):
        self.rbf = RbfNetwork(self.centres, self.sigma, self.alpha1, self.rbf_update, self.rbf_limit)
        self.e_prev = None

    def step(self, t, u):
        e = (u["S_d"] - u["S_a"]) / self.unit
        de = (e - self.e_prev) / self.dt if self.e_prev is not None else 0.0
        self.e_prev = e
        s = self.c1 * e + de
        H = self.rbf.hidden(self.rbf_input_scale * e, self.rbf_input_scale * de)
        u_rbf = self.rbf.output(H)
        v = self.psi1 * u_rbf + self.psi1 * self.q1 * s + self.psi1 * self.eps1 * sat(s / self.delta1)
        if not (self.anti_windup and ((v >= self.V_max and s > 0) or (v <= 0.0 and s < 0))):
            self.rbf.learn(s, H, self.dt)
        return {"V_sma3": saturate(v, 0.0, self.V_max)}
