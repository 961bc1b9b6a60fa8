"""The SMA-2 tendon actuator: the forward model the paper does not give (it only gives
its inverse, Eq 14); docs/reading.md, "SMA-2 tendon and the rig", says why it is built so.

   V2 ─► TendonHeat ─► T, dT/dt ─► TendonPhase ─► xi, sigma ─► Tendon ─► moment on the backbone
       T_sma3 ─┘ ▲          R(xi) ◄──┘    ▲  strain, strain rate ◄──┘ ◄── beta, d beta/dt

The stress and the martensite fraction depend on each other instantaneously (Liang-Rogers:
xi depends on theta = T - sigma/C, sigma on xi). That is resolved exactly in the rate
form of Eq 7: xi is a state, sigma is the algebraic constitutive law of xi, strain and T,
and d xi/dt is solved from the linear relation between the rates (never by lagging sigma:
the loop gain eps_L a_A E/(2C) is about 35, an explicit lag would diverge).
"""

from __future__ import annotations

import sympy as sp

from .block import RISING, Block, Memory, Param, Port, State, When
from .functions import maximum, minimum, unit_step
from .sma import branch_gain, clip, cooling_shape, cooling_slope, heating_shape, heating_slope, shape_inverse


class TendonHeat(Block):
    """Lumped temperature of the SMA-2 wire under a voltage (docs/reading.md, "SMA-2 tendon and the rig").

    m c dT/dt = V2/R(xi) - h A (T - T_env),  m = rho pi d^2 L/4,  A = pi d L

    V2 is the mean square voltage across the wire (models/sensors.PwmDriver: V V_supply for the
    rig's switched PWM stage).
    T_env = T_amb + k_sma3 (T_sma3 - T_amb)

    One convection coefficient h for heating and cooling. (Switching h by the sign of dT/dt
    makes the steady temperature at a held voltage depend on the sign of an arbitrarily
    small dT/dt: the resistance change of a load-driven transformation flips it and the wire
    jumps by about 18 K. The inflection voltage of the cooling branch is matched with the
    transformation temperatures instead.) Latent heat is neglected.

    T_env: the tendon runs through the same 3D-printed body as the four SMA-3 wires, which
    shed most of their heat into that structure (their h is several times free convection);
    k_sma3 is the share of the SMA-3 overtemperature its surroundings take on, averaged over
    the wire's length.
    """

    params = {
        "d": Param(0.15e-3, "m", "SMA-2 wire diameter d_2 (Table 1)", min=1e-6, max=1e-2),
        "L": Param(0.6, "m", "SMA-2 wire length L_2 (Table 1)", min=1e-3, max=10.0),
        "rho": Param(6450.0, "kg/m3", "SMA-2 density (Dynalloy Flexinol)", min=1e3, max=2e4),
        "c": Param(837.0, "J/(kg.K)", "SMA-2 specific heat (Dynalloy: 0.2 cal/(g K))", min=10.0, max=1e4),
        "h": Param(62.0, "W/(m2.K)", "convection coefficient of the wire in its guides (calibrated with the bands)", min=0.0, max=1e4),
        "k_sma3": Param(0.01, "1", "share of the SMA-3 overtemperature in the tendon's surroundings",
                        min=0.0, max=1.0),
    }
    inputs = {"V2": Port("V2", "mean square voltage across the wire"), "R": Port("Ohm", "wire resistance"),
              "T_amb": Port("degC", "ambient temperature"),
              "T_sma3": Port("degC", "temperature of the SMA-3 wires in the same body")}
    outputs = {"T": Port("degC", "SMA-2 temperature"), "T_dot": Port("K/s", "dT/dt of SMA-2"),
               "A_c": Port("m2", "cross-section of the wire"), "length": Port("m", "length of the wire")}
    states = {"T": State(25.0, "degC", "SMA-2 temperature", min=-50.0)}

    def rate(self, x, u, p):
        mass = p.rho * sp.pi * p.d**2 * p.L / 4
        area = sp.pi * p.d * p.L
        t_env = u.T_amb + p.k_sma3 * (u.T_sma3 - u.T_amb)
        return (u.V2 / u.R - p.h * area * (x.T - t_env)) / (mass * p.c)

    def deriv(self, t, x, u, p):
        return {"T": self.rate(x, u, p)}

    def output(self, t, x, u, p):
        return {"T": x.T, "T_dot": self.rate(x, u, p), "A_c": sp.pi * p.d**2 / 4, "length": p.L}


STACK_DEPTH = 4          # reversal points remembered by TendonPhase (structure, not a parameter)
THETA_NONE = 1000.0      # theta of an empty stack slot: a return point no theta reaches
STOP_WIDTH = 0.25        # the stop releases over this fraction of reversal_width (smooth, rate-independent)


class TendonPhase(Block):
    """Rate-independent phase kinetics with return-point memory, and the constitutive law of
    SMA-2 (Eqs 4-7 for the tendon; docs/reading.md, "SMA-2 tendon and the rig").

    theta = T - sigma/C                                       (the b sigma terms of Eqs 4-5)
    e = E(xi)(eps - eps_L xi) + Theta (T - T_amb),  E(xi) = xi E_M + (1 - xi) E_A   (elastic stress)
    sigma = (e + sqrt(e^2 + sigma_toe^2))/2                   (e when taut, 0 when slack)

    Branches. Eqs 4-5 give the shapes H(theta) = (k_A + 1)/2 (heating, 1 below A_s, 0 above
    A_f) and K(theta) = (k_M + 1)/2 (cooling, 0 above M_s, 1 below M_f). A branch runs from the
    last reversal point to the return point it aims at and is the affine image of its shape
    through both: heating xi = xi_t + g (H(theta) - H(theta_t)), cooling likewise with K; g is
    a memory set at every event (models/sma.branch_gain). The major loop's return points are
    the pure phases (xi = 0 beyond A_f, xi = 1 below M_f), so a branch from a reversal on the
    major loop is the Liang-Rogers/Gilardi anchored branch.

    Kinetics (a "stop" on theta). xi changes only while theta moves in the direction of its
    branch, at the slope F = d xi/d theta of the branch:

        q = dT/dt - s (Theta dT/dt + E deps/dt)/C            (d theta/dt with xi frozen; s = d sigma/d e)
        d xi/dt = F max(q, 0)/(1 + s A_xi F/C)   heating,   F min(q, 0)/(...)   cooling
        A_xi = (E_M - E_A)(eps - eps_L xi) - E eps_L <= 0, F <= 0: the denominator is >= 1

    The stress depends on xi and theta on the stress; the denominator resolves that loop
    exactly (d theta/dt = q/(1 + s A_xi F/C) while xi moves, and has the sign of q). xi
    depends on the path of theta only, not on its rate: no rate band.

    Reversals. The state w is the retreat of theta against the branch since the last
    reversal (dw/dt = max(-q, 0) heating, max(q, 0) cooling). When w reaches reversal_width
    the branch switches (event), however slowly theta moved: the extreme theta +- w and xi
    are pushed as a return point, and the new branch aims at the previous reversal point.
    While theta retreats xi is frozen, so a dip and a restore inside the loop leave xi
    where it was. When theta passes the return point the branch aims at, the minor loop has
    closed (Madelung's wiping-out): xi is set to the return point's (a branch that spans a
    transformation reaches it exactly; what is left is integration error), the two points are
    popped and the branch continues towards the next return point from there.

    Engagement. The lumped wire's martensite band overlaps its austenite band (its temperature
    is not uniform, docs/model.md "SMA-2: calibrated to Eq 14"), but each part of the wire keeps its
    own hysteresis: after a reversal no part transforms back until theta has retreated towards the
    other major branch. The new branch engages at theta_o, the fraction `minor_gap` of the way
    from the reversal to the major branch of its kind at the reversal's xi (1: where it meets that
    branch, so minor loops inside the major loop are flat; 0: at once), and never more than half-way
    to its return point, so that it reaches that point; it is the affine image of its shape
    through (theta_o, xi) and the return point. Until theta passes theta_o, xi is frozen (an event
    there restarts the integration). The branch resumed after a return point engages where the
    branch from its own reversal point does (at once if theta is already past it).

    Band ends. Where theta passes an end of an active band (A_s, A_f, M_s, M_f) d xi/dt has a
    kink; an event there restarts the integration, and at the far end xi is set to the end of
    its branch (band_ends).

    Taut and slack: the tendon pulls and cannot push. A wire installed just taut is not
    straight to the micrometre in its guides: near zero load its force rises over a toe before
    the elastic law holds. The toe is the hyperbola above, sigma_toe wide; its slope
    s = d sigma/d e goes smoothly from 1 (taut) to 0 (slack). (A max(0, e) with a taut/slack
    event instead put the robot's rest exactly on the kink, eps = eps_L xi: a piecewise-linear
    oscillator with its equilibrium at the kink, whose decaying bounce fired an event at every
    crossing down to 1e-11 mm, the more the tighter the tolerance, and whose taut event left
    zero tangentially at the onset of the transformation.)

    Memory: a stack of STACK_DEPTH reversal points, slot 1 the last reversal, slot 2 the
    current branch's return point, slots 3 and 4 those of the enclosing minor loop; deeper
    nesting forgets the outermost point (the branch then aims at the major loop). Empty
    slots hold the pure phases at theta = +-THETA_NONE.

    hold_branch = 1 is an analysis switch, not rig physics: xi then follows its branch both
    ways (d xi/dt = F q/(...)) and never reverses, the plant whose linearisation on a branch
    holds globally.
    """

    params = {
        "A_s": Param(52.0, "degC", "SMA-2 austenite start of the lumped wire (calibrated: Eq 14 n1, n2)", min=-50.0, max=200.0),
        "A_f": Param(95.0, "degC", "SMA-2 austenite finish of the lumped wire (calibrated: Eq 14 n1, n2)", min=-50.0, max=200.0),
        "M_s": Param(92.0, "degC", "SMA-2 martensite start of the lumped wire (calibrated: Eq 14 m1, m2)",
                     min=-50.0, max=200.0),
        "M_f": Param(42.0, "degC", "SMA-2 martensite finish of the lumped wire (calibrated: Eq 14 m1, m2)",
                     min=-50.0, max=200.0),
        "C": Param(10.3e6, "Pa/K", "stress influence coefficient C_A = C_M", min=1e5, max=1e8),
        "E_M": Param(28e9, "Pa", "SMA-2 Young's modulus in martensite", min=1e9, max=2e11),
        "E_A": Param(75e9, "Pa", "SMA-2 Young's modulus in austenite", min=1e9, max=2e11),
        "eps_L": Param(0.05, "1", "maximum recoverable strain", min=0.0, max=0.2),
        "Theta": Param(0.0, "Pa/K", "thermal expansion factor of Eq 7", min=0.0, max=1e7),
        "R_M": Param(30.7, "Ohm", "SMA-2 resistance in martensite (Flexinol 0.006 in: 1.3 Ohm/in x 0.6 m)",
                     min=1e-3, max=1e4),
        "R_A": Param(27.2, "Ohm", "SMA-2 resistance in austenite", min=1e-3, max=1e4),
        "reversal_width": Param(1e-3, "K", "retreat of theta that reverses the branch", min=1e-9, max=1.0),
        "sigma_toe": Param(1e5, "Pa", "stress width of the toe over which the nearly slack wire takes up load",
                           min=1.0, max=1e8),
        "hold_branch": Param(0.0, "1", "analysis switch: 1 holds the branch (reversible, no reversals)",
                             min=0.0, max=1.0),
        "minor_gap": Param(1.0, "1", "where a reversed branch engages: the fraction of the way to the other "
                                     "major branch (1: minor loops flat inside the major loop; 0: at once)",
                           min=0.0, max=1.0),
    }
    inputs = {"T": Port("degC", "SMA-2 temperature"), "T_dot": Port("K/s", "dT/dt of SMA-2"),
              "eps": Port("1", "tendon strain"), "eps_dot": Port("1/s", "tendon strain rate"),
              "T_amb": Port("degC", "ambient (stress-free reference) temperature")}
    outputs = {"xi": Port("1", "martensite fraction of SMA-2"), "sigma": Port("Pa", "tendon stress"),
               "R": Port("Ohm", "SMA-2 resistance"), "theta": Port("degC", "stress-shifted temperature"),
               "theta_rate": Port("K/s", "d theta/dt with xi frozen (q)")}
    states = {"xi": State(1.0, "1", "martensite fraction of SMA-2", min=0.0, max=1.0),
              "w": State(0.0, "K", "retreat of theta against the branch since the last reversal", min=0.0)}
    memories = {"branch": Memory(1.0, "1", "1 on a heating branch, 0 on a cooling branch"),
                "gain": Memory(1.0, "1", "gain g of the current branch through its origin and return point"),
                "theta_o": Memory(-THETA_NONE, "degC", "theta at which the current branch engages (+-1000: engaged)")}
    # the stack of reversal points; empty slots as at rest on the heating branch (odd: xi = 1, even: xi = 0)
    for _j in range(1, STACK_DEPTH + 1):
        memories[f"theta_r{_j}"] = Memory(THETA_NONE * (1 if _j % 2 == 0 else -1), "degC",
                                          f"theta of reversal point {_j} (1: the last)")
        memories[f"xi_r{_j}"] = Memory(0.0 if _j % 2 == 0 else 1.0, "1", f"xi of reversal point {_j}")
    del _j

    @staticmethod
    def modulus(xi, p):
        return xi * p.E_M + (1 - xi) * p.E_A

    def elastic(self, xi, u, p):
        """The stress of the wire as an elastic body at martensite fraction xi (Eq 7), of either sign."""
        return self.modulus(xi, p) * (u.eps - p.eps_L * xi) + p.Theta * (u.T - u.T_amb)

    def stress(self, xi, u, p):
        """sigma = (e + sqrt(e^2 + sigma_toe^2))/2 of the elastic stress e: e when taut, 0 when slack."""
        e = self.elastic(xi, u, p)
        return (e + sp.sqrt(e**2 + p.sigma_toe**2)) / 2

    def tautness(self, xi, u, p):
        """s = d sigma/d e in (0, 1): 1 taut, 0 slack, continuous across the toe."""
        e = self.elastic(xi, u, p)
        return (1 + e / sp.sqrt(e**2 + p.sigma_toe**2)) / 2

    def theta(self, xi, u, p):
        return u.T - self.stress(xi, u, p) / p.C

    def theta_rate(self, x, u, p):
        """q: d theta/dt if xi were frozen."""
        return u.T_dot - self.tautness(x.xi, u, p) * (p.Theta * u.T_dot + self.modulus(x.xi, p) * u.eps_dot) / p.C

    @staticmethod
    def shape(theta, heating, p):
        return heating * heating_shape(theta, p.A_s, p.A_f) + (1 - heating) * cooling_shape(theta, p.M_s, p.M_f)

    def gain(self, heating, theta_o, xi_o, theta_t, xi_t, p):
        """g of the branch of kind `heating` from (theta_o, xi_o) to the return point (theta_t, xi_t)."""
        return branch_gain(xi_o, self.shape(theta_o, heating, p), xi_t, self.shape(theta_t, heating, p))

    @staticmethod
    def slot(x, j):
        return getattr(x, f"theta_r{j}"), getattr(x, f"xi_r{j}")

    def deriv(self, t, x, u, p):
        th, q, b, hold = self.theta(x.xi, u, p), self.theta_rate(x, u, p), x.branch, p.hold_branch
        F = x.gain * (b * heating_slope(th, p.A_s, p.A_f) + (1 - b) * cooling_slope(th, p.M_s, p.M_f))
        # the stop: full slope at the running extreme (w = 0), none once theta is STOP_WIDTH * width behind it
        behind = clip(x.w / (STOP_WIDTH * p.reversal_width), 0, 1)
        # engaged once theta has passed the branch's engagement point theta_o in its direction
        engaged = unit_step((2 * b - 1) * (th - x.theta_o))
        F = F * (hold + (1 - hold) * (1 - behind) * engaged)
        forward = b * maximum(q, 0) + (1 - b) * maximum(-q, 0)          # |d theta/dt| with the branch, xi frozen
        backward = b * maximum(-q, 0) + (1 - b) * maximum(q, 0)         # ... against it
        along = hold * q + (1 - hold) * (2 * b - 1) * forward
        a_xi = (p.E_M - p.E_A) * (u.eps - p.eps_L * x.xi) - self.modulus(x.xi, p) * p.eps_L
        den = 1 + self.tautness(x.xi, u, p) * a_xi * F / p.C
        rate = F * along / den
        # w = |theta_extreme - theta|: grows on a retreat, shrinks as the extreme is approached again
        w_rate = (1 - hold) * (backward - behind * forward / den)
        # xi stays in [0, 1] also between integrator error and the branch's end
        return {"xi": sp.Piecewise((0, sp.And(x.xi >= 1, rate > 0)), (0, sp.And(x.xi <= 0, rate < 0)), (rate, True)),
                "w": w_rate}

    def output(self, t, x, u, p):
        return {"xi": x.xi, "sigma": self.stress(x.xi, u, p), "R": x.xi * p.R_M + (1 - x.xi) * p.R_A,
                "theta": self.theta(x.xi, u, p), "theta_rate": self.theta_rate(x, u, p)}

    def events(self, t, x, u, p):
        th, b, n = self.theta(x.xi, u, p), x.branch, STACK_DEPTH
        nb = 1 - b
        # reversal: push the extreme (theta_x, xi); the new branch aims at the previous reversal point
        theta_x = th + (2 * b - 1) * x.w
        theta_o = self.engagement(nb, theta_x, x.xi, x.theta_r1, p)
        push = {"branch": nb, "w": 0, "theta_r1": theta_x, "xi_r1": x.xi, "theta_o": theta_o,
                "gain": self.gain(nb, theta_o, x.xi, x.theta_r1, x.xi_r1, p)}
        for j in range(2, n + 1):
            push[f"theta_r{j}"], push[f"xi_r{j}"] = self.slot(x, j - 1)
        # return point passed: the minor loop closes on it. A branch that spans a transformation
        # (g > 0) ends exactly there, so xi is set to it (what remains is the integration error);
        # the two points are popped and the branch aims at the next return point from here.
        target_theta, target_xi = self.slot(x, 2)
        closed = sp.Piecewise((target_xi, x.gain > 0), (x.xi, True))
        # The branch resumed is the one from reversal point 3 towards point 4, engaged at once if theta is
        # past its engagement point, else engaging there. If theta is past point 4 as well (a return
        # point no event can cross any more: a flat minor loop nested in another with the same xi), that
        # loop is wiped out too and the branch aims at its own pure phase from the current point.
        def empty(j):          # even slots hold the branch's own pure phase, odd ones the other's
            own = b if j % 2 == 0 else nb          # 1: the empty point is a maximum (xi = 0 at +THETA_NONE)
            return THETA_NONE * (2 * own - 1), 1 - own

        def resumed(theta_r, xi_r, theta_t, xi_t):
            theta_or = self.engagement(b, theta_r, xi_r, theta_t, p)
            passed = unit_step((2 * b - 1) * (th - theta_or))
            origin = passed * th + (1 - passed) * theta_or
            return (self.gain(b, origin, closed, theta_t, xi_t, p),
                    passed * (1 - 2 * b) * THETA_NONE + (1 - passed) * theta_or)

        deep = unit_step((2 * b - 1) * (th - x.theta_r4))
        gain_s, theta_o_s = resumed(*self.slot(x, 3), *self.slot(x, 4))
        gain_d, theta_o_d = resumed(th, closed, *empty(n))
        pop = {"xi": closed, "gain": deep * gain_d + (1 - deep) * gain_s,
               "theta_o": deep * theta_o_d + (1 - deep) * theta_o_s}
        for j in range(1, n + 1):
            shallow = self.slot(x, j + 2) if j + 2 <= n else empty(j)
            pop[f"theta_r{j}"] = deep * empty(j)[0] + (1 - deep) * shallow[0]
            pop[f"xi_r{j}"] = deep * empty(j)[1] + (1 - deep) * shallow[1]
        engage = When((2 * b - 1) * (th - x.theta_o), RISING, {"theta_o": (1 - 2 * b) * THETA_NONE}, name="engage")
        return [When(x.w - p.reversal_width, RISING, push, name="reversal"), engage,
                When((2 * b - 1) * (th - target_theta), RISING, pop, name="return_point"),
                *self.band_ends(th, x, u, p)]

    @staticmethod
    def engagement(heating, theta_x, xi, theta_t, p):
        """theta_o of a branch of kind `heating` reversed at (theta_x, xi) that aims at theta_t (an
        empty slot's +-THETA_NONE engages at the major branch or half-way, either beyond any theta)."""
        major = heating * shape_inverse(xi, p.A_s, p.A_f) + (1 - heating) * shape_inverse(xi, p.M_f, p.M_s)
        sign = 2 * heating - 1
        gap = minimum(p.minor_gap * maximum(sign * (major - theta_x), 0), maximum(sign * (theta_t - theta_x), 0) / 2)
        return theta_x + sign * gap

    def band_ends(self, th, x, u, p):
        """Events where theta passes an end of an active band in the branch's direction.

        d xi/dt has a kink at each end of a band (the shape's slope is continuous there, its
        derivative is not): an event restarts the integration there, so no step straddles it.
        At the far end the branch is complete. One that spans a transformation (g > 0) ends at
        xi_t + g (S_end - S(theta_t)), the pure phase on the major loop, and xi is set to it:
        integrated, xi would miss it by the integration error, and a miss towards the band
        stays for good (the slope is zero beyond it) while one beyond it is clipped, so the
        error would depend on its sign. The far-end indicator is theta at the completed xi, so
        that setting xi cannot move theta back across the end and fire the event again
        (theta at the completed xi is beyond theta at the current one: it crosses later, by
        the integration error). The ends are those of both branches, independent of the branch
        memory, so a reversal cannot switch an indicator.
        """
        b, theta_t, xi_t = x.branch, x.theta_r2, x.xi_r2
        heated = clip(xi_t - x.gain * heating_shape(theta_t, p.A_s, p.A_f), 0, 1)          # H(A_f) = 0
        cooled = clip(xi_t + x.gain * (1 - cooling_shape(theta_t, p.M_s, p.M_f)), 0, 1)    # K(M_f) = 1
        heated = sp.Piecewise((heated, sp.And(x.gain > 0, b > sp.Rational(1, 2))), (x.xi, True))
        cooled = sp.Piecewise((cooled, sp.And(x.gain > 0, b < sp.Rational(1, 2))), (x.xi, True))
        return [When(th - p.A_s, RISING, {}, name="austenite_start"),
                When(self.theta(heated, u, p) - p.A_f, RISING, {"xi": heated}, name="austenite_finish"),
                When(p.M_s - th, RISING, {}, name="martensite_start"),
                When(p.M_f - self.theta(cooled, u, p), RISING, {"xi": cooled}, name="martensite_finish")]


class Tendon(Block):
    """The U-shaped SMA-2 tendon at lever d (docs/reading.md).

    n_legs legs of l_leg = L_2/n_legs in parallel; constant-curvature bending shortens each by d beta:
        eps = eps_pre - d beta / l_leg,   F = n_legs A_c sigma,   moment M = F d
    With eps_pre = eps_L the wire is installed just taut and fully detwinned: at rest it sits in
    its toe (TendonPhase), whose 0.3 mN bend the robot to x = 0.019 mm.
    The wire's cross-section and length come from TendonHeat: one declaration of the wire.
    """

    params = {
        "d": Param(8e-3, "m", "lever of the pulling force (Table 1)", min=1e-4, max=0.1),
        "n_legs": Param(2.0, "1", "legs of the U in parallel", min=1.0, max=10.0),
        "eps_pre": Param(0.05, "1", "pre-strain of the straight robot (= eps_L: installed just taut)",
                         min=0.0, max=0.2),
    }
    inputs = {"beta": Port("rad", "bending angle"), "omega": Port("rad/s", "bending rate"),
              "sigma": Port("Pa", "tendon stress"), "A_c": Port("m2", "cross-section of the wire"),
              "length": Port("m", "length of the wire")}
    outputs = {"eps": Port("1", "tendon strain"), "eps_dot": Port("1/s", "tendon strain rate"),
               "F": Port("N", "tendon force F_d"), "M": Port("N.m", "moment on the backbone")}

    def output(self, t, x, u, p):
        force = p.n_legs * u.A_c * u.sigma
        l_leg = u.length / p.n_legs
        return {"eps": p.eps_pre - p.d * u.beta / l_leg, "eps_dot": -p.d * u.omega / l_leg,
                "F": force, "M": force * p.d}
