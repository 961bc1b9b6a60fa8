"""The SMA-2 tendon's hysteresis as physics, on the compiled SoftRobot FMU (and, where cheap, the
Python reference simulator of the same diagram).

A shape-memory wire on a bench: a reversal of its effective temperature theta, however slow,
freezes the martensite fraction until the other major branch is reached (tendon_phase.minor_gap = 1;
the lumped wire's bands overlap, docs/model.md "SMA-2: calibrated to Eq 14"), so a dip and a restore inside
the loop leave the tip where it was; minor loops close on their return points and nest; monotone
heating never raises xi2; fast switching that barely moves the temperature barely moves the tip.
The tests use an ideal driver (driver.pwm_levels = 0) where they dip by less than one PWM step.
Tolerances: 0.05 mm for a dip and restore (issue 10), 0.01 mm for the closure of a minor loop;
measured values are in each docstring.
"""

import numpy as np
import pytest

from smarobot.fmu.build import build_fmu
from smarobot.cosim.plant import FmuPlant
from smarobot.models.reference import ReferenceSimulator
from smarobot.models.soft_robot import SoftRobot

DT = 0.05
IDEAL_DRIVER = {"driver.pwm_levels": 0.0}
RECORD = ["x", "xi2", "T2", "tendon_phase.theta", "tendon_phase.branch"]
COOLING_AT = 65.0    # theta of the major cooling branch at the heating branch's xi at 4.3 V: above it a reversal is flat


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    path = build_fmu(SoftRobot(), tmp_path_factory.mktemp("hysteresis") / "SoftRobot.fmu")
    with FmuPlant(path) as p:
        yield p


class Bench:
    """Drive V_sma2 (i_sma3 = 0 unless given) and record RECORD after every step."""

    def __init__(self, plant, start=None):
        self.plant, self.v, self.rows = plant, 0.0, []
        plant.reset({**IDEAL_DRIVER, **(start or {})})

    def hold(self, seconds, V=None, i_sma3=0.0):
        self.v = self.v if V is None else V
        for _ in range(int(round(seconds / DT))):
            self._step(self.v, i_sma3)
        return self

    def ramp(self, V, seconds):
        v0, n = self.v, max(1, int(round(seconds / DT)))
        for k in range(1, n + 1):
            self._step(v0 + (V - v0) * k / n, 0.0)
        self.v = V
        return self

    def _step(self, v, i):
        self.plant.set({"V_sma2": v, "i_sma3": i})
        self.plant.step(DT)
        self.rows.append(self.plant.get(RECORD))

    def mark(self):
        return len(self.rows)

    def trace(self, since=0):
        r = np.array(self.rows[since:])
        return {name: r[:, j] for j, name in enumerate(RECORD)}

    @property
    def x(self):
        return self.rows[-1][0]


def on_the_heating_branch(plant, V=4.3, start=None):
    """Heated slowly from cold to V and held: the tip at a reversal point of the heating branch."""
    return Bench(plant, start).ramp(V, 200.0).hold(100.0)


@pytest.mark.parametrize("dip_seconds", [0.05, 10.0, 300.0])
def test_a_dip_and_restore_inside_the_loop_leaves_x_unchanged(plant, dip_seconds):
    """0.01 V less (theta -0.12 K, still far from the major cooling branch: the reversed branch is flat)
    and back, as a step, over 10 s and over 300 s (3e-5 V/s: dT2/dt ~ 1e-3 K/s, far below any rate band).
    x returns to 42.24 mm; during the dip xi2 never rises. (The
    rate-band rule retraced the heating branch: x fell 2.7 mm and came back only on the way up.)"""
    b = on_the_heating_branch(plant)
    x0, k = b.x, b.mark()
    b.ramp(4.29, dip_seconds).hold(30.0).ramp(4.3, dip_seconds).hold(100.0)
    tr = b.trace(k)
    assert tr["tendon_phase.theta"].min() > COOLING_AT
    assert np.all(np.diff(tr["xi2"]) <= 1e-9)            # frozen on the way down, no transformation back
    assert abs(b.x - x0) < 0.05
    assert abs(tr["x"].min() - x0) < 0.05                 # only the elastic compliance moves x meanwhile


def test_held_voltage_equilibrium_does_not_remember_small_dips(plant):
    """At a held 4.25 V after 30 s dips of 0, 0.03 and 0.1 V: the same x (measured within 0.001 mm;
    the rate-band rule gave 18.25, 25.3 and 33.1 mm)."""
    x = []
    for dip in (0.0, 0.03, 0.1):
        b = on_the_heating_branch(plant, 4.25)
        b.hold(30.0, 4.25 - dip).hold(100.0, 4.25)
        x.append(b.x)
    assert np.ptp(x) < 0.05 and x[0] > 5.0


def test_one_pwm_count_down_and_up_with_the_rigs_driver(plant):
    """The same with the default 8-bit driver: one count (23.5 mV) down for 30 s and back."""
    b = on_the_heating_branch(plant, start={"driver.pwm_levels": 255.0})
    x0 = b.x
    b.hold(30.0, 4.3 - 6.0 / 255).hold(100.0, 4.3)
    assert abs(b.x - x0) < 0.05


@pytest.mark.parametrize("dV, reverses", [(1e-5, False), (1e-4, True)])
def test_the_reversal_width_is_the_only_threshold(plant, dV, reverses):
    """A retreat of theta by 0.22 mK (dV = 1e-5 V) stays on the heating branch; by 2.2 mK it
    reverses, below a 1e-3 K/s cooling rate: the threshold is tendon_phase.reversal_width = 1 mK
    of theta, not a rate."""
    b = on_the_heating_branch(plant)
    k = b.mark()
    b.hold(60.0, 4.3 - dV)
    tr = b.trace(k)
    assert (tr["tendon_phase.branch"][-1] == 0.0) == reverses
    assert np.max(np.abs(np.diff(tr["T2"]))) / DT < 1e-3


def test_nested_minor_loops_close_on_their_return_points(plant):
    """Heat to P1 (4.9 V), cool to P2 (3.2 V), heat to P3 (4.6 V), cool to P4 (3.5 V), heat
    through P3 and P1 again, and on to 5.2 V. The inner loop closes at P3 and the outer at P1,
    and beyond P1 the tip is where a path straight from cold to 5.2 V puts it (wiping-out)."""
    b = Bench(plant)
    at = {}
    for name, V in (("P1", 4.9), ("P2", 3.2), ("P3", 4.6), ("P4", 3.5), ("P3 again", 4.6),
                    ("P1 again", 4.9), ("beyond", 5.2)):
        b.ramp(V, 100.0 * abs(V - b.v)).hold(100.0)
        at[name] = b.x
    straight = Bench(plant).ramp(4.9, 49.0).hold(100.0).ramp(5.2, 30.0).hold(100.0).x
    assert at["P1"] - at["P3"] > 5.0 and at["P4"] - at["P2"] > 5.0          # two real loops
    assert at["P3"] - at["P4"] > 2.0                                          # the inner one transforms too
    assert abs(at["P3 again"] - at["P3"]) < 0.01
    assert abs(at["P1 again"] - at["P1"]) < 0.01
    assert abs(at["beyond"] - straight) < 0.01


@pytest.mark.parametrize("path", ["ramp 600 s", "ramp 60 s", "steps"])
def test_monotone_heating_never_raises_xi2_and_cooling_never_lowers_it(plant, path):
    """V non-decreasing 0 -> 6 V, then non-increasing 6 -> 0 V (i_sma3 = 0): xi2 moves one way per
    half, through the whole transformation (1 -> 0 -> 1). At 6 V the calibrated wire stops 0.3 % short
    of pure austenite (theta 96 degC against A_f = 98 degC; Table 3's Eq 14 itself reaches the
    largest force only at 6.5 V)."""
    b = Bench(plant)
    if path == "steps":
        for V in np.arange(0.5, 6.01, 0.5):
            b.hold(20.0, V)
        k = b.mark()
        for V in np.arange(5.5, -0.01, -0.5):
            b.hold(20.0, V)
    else:
        seconds = float(path.split()[1])
        b.ramp(6.0, seconds).hold(20.0)
        k = b.mark()
        b.ramp(0.0, seconds).hold(60.0)
    up, down = b.trace()["xi2"][:k], b.trace(k)["xi2"]
    assert np.max(np.diff(up)) <= 1e-9 and up.min() < 0.01
    assert np.min(np.diff(down)) >= -1e-9 and down[-1] > 0.99


def test_fast_switching_that_barely_moves_the_temperature_barely_moves_the_tip(plant):
    """From the heating branch at 4.3 V, V alternates 2.5/5.85 V every 50 ms for 60 s (the same mean
    power within 3 %, the switched driver's power being linear in V): T2 ripples by 0.3 K and x stays
    within 0.05 mm (the rate-band rule swung x between 10.2 and 26.9 mm). No step raises xi2 by more
    than 1e-6 while T2 rises."""
    b = on_the_heating_branch(plant)
    x0, k = b.x, b.mark()
    for j in range(int(60.0 / DT)):
        b._step(5.85 if j % 2 else 2.5, 0.0)
    tr = b.trace(k)
    assert 0.2 < np.ptp(tr["T2"][-200:]) < 1.0
    assert np.max(np.abs(tr["x"] - x0)) < 0.05
    rising = np.diff(tr["T2"]) > 0
    assert np.all(np.diff(tr["xi2"])[rising] <= 1e-6)


def random_inputs(seed, stop):
    """Piecewise-constant V_sma2 in [0, 6] V held 0.05-5 s (a fast controller) or 5-30 s, i_sma3 in
    [0, 1.5] A held 10-60 s."""
    rng = np.random.default_rng(seed)
    v, i, t = [], [], 0.0
    while t < stop:
        hold = rng.uniform(0.05, 5.0) if rng.random() < 0.7 else rng.uniform(5.0, 30.0)
        v.append((t, rng.uniform(0.0, 6.0)))
        t += hold
    t = 0.0
    while t < stop:
        i.append((t, rng.uniform(0.0, 1.5) if rng.random() < 0.5 else 0.0))
        t += rng.uniform(10.0, 60.0)
    return v, i


def test_long_random_run_stays_inside_every_declared_range(plant):
    """1000 s of random drive: every variable with a declared min or max in modelDescription.xml
    (states, inputs, parameters), the reversal stack (xi in [0, 1], theta of a point inside the
    temperatures a wire can reach or an empty slot), and xi2 moves only with its branch."""
    md = plant.md
    ranged = [v for v in md.modelVariables if v.min is not None or v.max is not None]
    stack = [f"tendon_phase.{k}{j}" for j in range(1, 5) for k in ("theta_r", "xi_r")]
    names = [v.name for v in ranged] + stack + ["tendon_phase.gain", "der(tendon_phase.xi)", "tendon_phase.branch"]
    v_sched, i_sched = random_inputs(7, 1000.0)
    plant.reset()
    rows, jv, ji = [], 0, 0
    for k in range(int(1000.0 / DT)):
        t = k * DT
        while jv < len(v_sched) and v_sched[jv][0] <= t + 1e-9:
            plant.set({"V_sma2": v_sched[jv][1]})
            jv += 1
        while ji < len(i_sched) and i_sched[ji][0] <= t + 1e-9:
            plant.set({"i_sma3": i_sched[ji][1]})
            ji += 1
        plant.step(DT)
        rows.append(plant.get(names))
    r = dict(zip(names, np.array(rows).T))
    for v in ranged:
        lo = -np.inf if v.min is None else float(v.min)
        hi = np.inf if v.max is None else float(v.max)
        slack = 1e-5 * max(1.0, hi - lo) if np.isfinite(hi - lo) else 1e-5
        assert np.all(r[v.name] >= lo - slack) and np.all(r[v.name] <= hi + slack), \
            (v.name, r[v.name].min(), r[v.name].max(), lo, hi)
    for name in stack:
        if "xi_r" in name:
            assert np.all((r[name] >= -1e-5) & (r[name] <= 1 + 1e-5)), name      # xi2 as integrated
        else:
            empty = np.abs(r[name]) == 1000.0
            assert np.all(empty | ((r[name] > 20.0) & (r[name] < 200.0))), name
    assert np.all(r["tendon_phase.gain"] >= 0)
    against = r["der(tendon_phase.xi)"] * (2 * r["tendon_phase.branch"] - 1)     # heating: d xi <= 0
    assert np.all(against <= 1e-12)
    # the run explored the loop: both pure phases (within 5 %: 6 V stops 0.3 % short of austenite and the
    # random drive holds it only seconds) and minor loops (filled stack slots)
    assert r["tendon_phase.xi"].min() < 0.05 and r["tendon_phase.xi"].max() > 0.99
    assert np.any(np.abs(r["tendon_phase.theta_r3"]) < 1000.0)


def test_reference_simulator_agrees_on_a_dip_and_restore():
    """The same dip and restore on the Python reference simulator (SciPy DOP853, the FMU's event
    semantics): x returns to within 0.05 mm (measured 0.002 mm) and xi2 is frozen during the dip."""
    sim = ReferenceSimulator(SoftRobot().compile(), rtol=1e-6, atol=1e-9)
    profile = {"V_sma2": lambda t: min(4.3, 4.3 * t / 50.0) if t < 150.0 else (4.29 if t < 170.0 else 4.3)}
    res = sim.simulate(250.0, 1.0, inputs={**profile, "driver.pwm_levels": 0.0})
    t = res["time"]
    x_before, x_after = res["x"][np.searchsorted(t, 150.0)], res["x"][-1]
    assert abs(x_after - x_before) < 0.05 and x_before > 30.0
    assert np.all(np.diff(res["xi2"][(t >= 150.0) & (t <= 170.0)]) <= 1e-9)
