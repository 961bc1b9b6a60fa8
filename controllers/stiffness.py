"""Closed-loop stiffness control by SMC-RBF on the self-sensed stiffness (Eqs 35-36), as a sampled block."""

from __future__ import annotations

import sympy as sp

from smarobot.models import Memory, Param, Port, SampledBlock, assign, clip, elements, sat

from . import rbf


class StiffnessSmcRbf(SampledBlock):
    """V_SMA-3 = psi1 W1^T H1 + psi1 q1 s1 + psi1 eps1 sat(s1/delta1),  s1 = c1 e1 + de1/dt   (Eq 36)

    e1 = S_d - S_a (docs/reading.md), in `unit` = 1e-6 N m^2 as the paper's gains are;
    de1/dt = (e1(k) - e1(k-1))/period (0 at the first sample). The RBF has the structure of
    Eq 15 (Table 3's centres within +-5, width 35); its inputs are scaled by `rbf_input_scale`
    so that stiffness errors of order 100e-6 N m^2 fall among those centres (unscaled, every
    h_n is below 0.05 and the network never acts). It learns per sample after the output is
    formed, and not while the output is saturated in the direction of s1 (anti-windup). The
    plant's SMA-3 must be voltage driven (`plant_settings`: stiffness_heat.drive = 1). Output
    clipped to [0, V_max].
    """

    params = {
        "period": Param(0.05, "s", "sample period (the scenario's dt)", min=1e-6),
        "c1": Param(0.21, "1/s", "sliding-surface slope c1, Eq 36 (Table 3)", tunable=True),
        "q1": Param(0.05, "1", "sliding-mode gain q1, Eq 36 (Table 3)", tunable=True),
        "eps1": Param(0.42e-2, "1/s", "sliding-mode gain epsilon1, Eq 36 (Table 3)", tunable=True),
        "delta1": Param(4.0, "1/s", "boundary layer delta1, Eq 36 (Table 3)", min=1e-12, tunable=True),
        "psi1": Param(1.92e-2, "V.s", "compensation gain psi1, Eq 36 (Table 3)", tunable=True),
        "alpha1": Param(0.01, "1", "RBF learning rate alpha1, Eq 36 (Table 3)", tunable=True),
        **rbf.rbf_params("1", "1/s"),
        "V_max": Param(5.0, "V", "highest SMA-3 voltage command", min=0.0),
        "unit": Param(1e-6, "N.m2", "the stiffness unit of the gains (1e-6 N m2, Table 3)", min=1e-30),
        "rbf_input_scale": Param(0.05, "1", "scale of [e1, de1/dt] before the RBF (not in the paper)"),
        "anti_windup": Param(1.0, "1", "1: no RBF learning while saturated in the direction of s1",
                             min=0.0, max=1.0),
    }
    inputs = {"S_d": Port("N.m2", "desired stiffness S_d"),
              "S_a": Port("N.m2", "self-sensed stiffness S_a (Eq 35)")}
    outputs = {"V_sma3": Port("V", "SMA-3 voltage command, Eq 36")}
    memories = {"e_prev": Memory(0.0, "1", "e1 at the last sample, in `unit`"),
                **rbf.rbf_memories(),
                "V": Memory(0.0, "V", "voltage command of the last sample (the output V_sma3)")}

    calibrated = ()
    plant_settings = {"stiffness_heat.drive": 1.0}
    plots = {"input": ("V_sma3", 1.0, "V_SMA-3")}

    def update(self, k, x, u, p):
        e = (u.S_d - u.S_a) / p.unit
        e_prev = sp.Piecewise((e, sp.Eq(k, 0)), (x.e_prev, True))        # no past sample: de1/dt = 0
        de = (e - e_prev) / p.period
        s = p.c1 * e + de
        W = elements(x, "w")
        H = rbf.hidden(p.rbf_input_scale * e, p.rbf_input_scale * de, elements(p, "D_e"), elements(p, "D_de"),
                       p.sigma)
        v = p.psi1 * rbf.output(W, H) + p.psi1 * p.q1 * s + p.psi1 * p.eps1 * sat(s / p.delta1)
        saturated = rbf.at_least(v, p.V_max) * rbf.is_positive(s) + rbf.at_least(0, v) * rbf.is_positive(-s)
        learning = 1 - p.anti_windup * saturated
        W = rbf.learn(W, H, s, p.alpha1, p.period, p.rbf_continuous, p.rbf_limit, learning)
        return {"e_prev": e, **assign("w", W), "V": clip(v, 0, p.V_max)}

    def output(self, t, x, u, p):
        return {"V_sma3": x.V}
