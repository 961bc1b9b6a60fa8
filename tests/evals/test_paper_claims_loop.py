"""The paper's claims about its controllers, tested honestly on the co-simulations of its scenarios.

Every ordering test first asserts that each controller it compares is healthy (stable, settles, no
limit cycle, not pinned at a voltage limit: analysis.claims.assert_healthy) and fails loudly if
not; only then does it assert the ordering we measure. Where our simulation disagrees with the
paper, the test asserts what we find and says so; docs/reading.md ("Where the simulation
disagrees with the paper") gives the reasons.

The baselines are built as their literature builds them (docs/controllers.md): TDE with a
low-pass on the measured position and B_bar at half the linearised loop's stability limit; the PI
in the velocity form, SIMC-tuned on the linearised plant. The proposed controller takes its de/dt
from the same low-pass and its Eq 14 branch from x_d. The literal Eq 32 and Eq 33 are tested as
the defects they are. Each claim is tested on the rig's instruments (the scenario files) and, where
the answer differs, with the instruments made ideal (models.soft_robot.IDEAL_INSTRUMENTS): the
rig's 12-bit ADC quantises the errors both controllers leave to about one step (0.4-1 mm).
Near-ties are asserted as ties (neither ahead by more than a stated factor), not as orderings.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from smarobot.analysis.claims import assert_healthy, health
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import load
from smarobot.models.soft_robot import IDEAL_INSTRUMENTS

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.fixture(scope="module")
def results():
    cache = {}

    def get(name, plant=IDEAL_INSTRUMENTS, controller=None):
        key = (name, tuple(sorted(plant.items())), repr(controller))
        if key not in cache:
            sc = load(SCENARIOS / f"{name}.toml")
            sc = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, parameters={**sc.plant.parameters,
                                                                                         **plant}),
                                     controller_parameters={**sc.controller_parameters, **(controller or {})})
            cache[key] = (sc, {r.controller: r for r in run_scenario(sc, progress=False)})
        return cache[key]
    return get


def healthy(runs, *controllers):
    for c in controllers:
        assert_healthy(runs[c])
    return [runs[c] for c in controllers]


def peak(run, metric):
    return max(abs(v) for v in run.metrics[metric])


RIG = {}                                          # the rig's default instruments
LITERAL_TDE = {"tde": {"B": 0.022, "tau_f": 0.0}}  # Eq 32 as printed, Table 3's B_bar, no filter
LITERAL_PI = {"pi": {"velocity": 0.0, "kp": 0.16, "ki": 0.01}}   # Eq 33 as printed, Table 3's gains
TABLE3_PI = {"pi": {"kp": 0.16, "ki": 0.01}}      # the velocity form with Table 3's gains as counts/mm


# --- the baselines -----------------------------------------------------------------------------
def test_literal_tde_is_not_healthy_on_the_rigs_instruments(results):
    """Fig. 9 on the rig's defaults: Eq 32 as printed chatters between the voltage limits and the
    tip falls (an ADC step in the double-differenced acceleration kicks the command by B dx/dt^2,
    clipped at 6 V on one side only); with an ideal sensor the same law is healthy, and so is the
    filtered TDE on the rig's instruments. A defect of the literal baseline, not a win of anyone."""
    _, rig = results("fig09_step_stiffness", RIG, LITERAL_TDE)
    h = health(rig["tde"])
    assert not h["checks"]["not_pinned"] and not h["checks"]["bounded"], h["reasons"]
    _, ideal = results("fig09_step_stiffness", IDEAL_INSTRUMENTS, LITERAL_TDE)
    assert_healthy(ideal["tde"])
    _, strong = results("fig09_step_stiffness", RIG)
    assert_healthy(strong["tde"])


def test_first_reading_of_the_proposed_law_hunts_on_the_rigs_adc(results):
    """Eq 23 with de/dt from the raw x_meas (tau_f = 0) and Eq 24 learning once per sample (the
    first port's reading): one 12-bit ADC step moves the command by psi q dx/dt, about 0.43 V,
    the per-sample RBF integrates it fast, and the loop hunts by several mm after Fig. 7's steps;
    with Eq 24 as the printed rate and the low-pass on x_meas (the defaults) it settles."""
    _, printed = results("fig07_square", RIG, {"estimated_force": {"tau_f": 0.0, "rbf_continuous": 0.0}})
    assert not health(printed["estimated_force"])["checks"]["settles"]
    _, default = results("fig07_square", RIG)
    assert_healthy(default["estimated_force"])


def test_literal_pi_limit_cycles_even_on_ideal_instruments(results):
    """Eq 33 as printed adds k_p e to the previous command every sample: k_p acts as an integral
    gain and k_i as a double integrator, so the loop cannot settle (docs/reading.md item 19)."""
    _, runs = results("fig07_square", IDEAL_INSTRUMENTS, LITERAL_PI)
    h = health(runs["pi"])
    assert not h["healthy"] and not h["checks"]["settles"], h["reasons"]


def test_pi_with_table3_gains_as_counts_per_mm_never_heats_the_wire(results):
    """Read as PWM counts per mm, Table 3's k_p = 0.16, k_i = 0.01 give the velocity-form PI an
    integral action of 0.6 counts/s at a 60 mm error: the wire needs about 170 counts to start
    transforming, so in 70 s the tip barely moves. The SIMC tuning (the default) is healthy."""
    _, slow = results("fig07_square", RIG, TABLE3_PI)
    r = slow["pi"].result
    assert np.max(r["x"][r.time < 80]) < 5.0                     # the first 60 mm step is never reached
    assert not health(slow["pi"])["checks"]["bounded"]
    _, tuned = results("fig07_square", RIG)
    assert_healthy(tuned["pi"])


# --- Fig. 7: square wave -----------------------------------------------------------------------
@pytest.mark.parametrize("instruments", ["rig", "ideal"])
def test_fig07_proposed_beats_pi_which_beats_tde_the_paper_has_tde_before_pi(results, instruments):
    """Table 4 (Fig. 7): e_RMS proposed < TDE < PI (3.12 < 3.32 < 10.23 mm). The proposed
    controller is ahead of both, but the SIMC-tuned PI is ahead of TDE, whose Table 3 reaching law
    (lambda = 0.5, zeta = 0.2 1/s: a 5 s time constant) is slower than the PI's closed loop
    (0.8 s): proposed < TDE holds, TDE < PI does not."""
    _, runs = results("fig07_square", RIG if instruments == "rig" else IDEAL_INSTRUMENTS)
    ef, tde, pi = healthy(runs, "estimated_force", "tde", "pi")
    m = "e_RMS 50-320 s"
    assert ef.metrics[m] < pi.metrics[m] < tde.metrics[m]


def test_fig07_tde_settles_first_the_paper_claims_the_opposite(results):
    """Section 3.3: after the step down at 80 s the proposed method settles first (12 s vs 30 s).
    With ideal instruments TDE enters the 1 mm band first: the proposed controller's last
    millimetre is removed by its RBF integrator, which Eq 24's rate makes slow. On the rig's ADC
    both readings leave the 1 mm band now and then until the window ends, so the metric is the
    sensor's, not the loop's. The claim does not hold."""
    _, runs = results("fig07_square")
    ef, tde = healthy(runs, "estimated_force", "tde")
    assert tde.metrics["settling after 80 s"] < ef.metrics["settling after 80 s"]
    _, rig = results("fig07_square", RIG)
    assert min(r.metrics["settling after 80 s"] for r in healthy(rig, "estimated_force", "tde")) > 60.0


# --- Fig. 8: sine ----------------------------------------------------------------------------------
@pytest.mark.parametrize("instruments", ["rig", "ideal"])
def test_fig08_proposed_has_the_smallest_peak_error(results, instruments):
    """Fig. 8: the proposed method's max/min errors are the smallest (2.8/-3.8 against TDE's
    4.8/-3.8 mm). Holds against the filtered TDE and the PI, with both instruments."""
    _, runs = results("fig08_sine", RIG if instruments == "rig" else IDEAL_INSTRUMENTS)
    tde, pi = healthy(runs, "tde", "pi")
    ef = runs["estimated_force"]
    m = "max/min error, 1/120 Hz"
    assert peak(ef, m) < peak(tde, m) < peak(pi, m)


# --- Fig. 9: step and open-loop stiffness pulses ---------------------------------------------------
@pytest.mark.parametrize("instruments", ["rig", "ideal"])
def test_fig09_proposed_settles_faster_after_the_step(results, instruments):
    """Fig. 9: settling after the step, proposed 40 s against TDE 70 s. Holds with both instruments
    (the force feed-forward puts the tip near x_d at once)."""
    m = "settling after the step"
    _, runs = results("fig09_step_stiffness", RIG if instruments == "rig" else IDEAL_INSTRUMENTS)
    ef, tde = healthy(runs, "estimated_force", "tde")
    assert ef.metrics[m] < tde.metrics[m]


@pytest.mark.parametrize("instruments", ["rig", "ideal"])
def test_fig09_pulse_errors_are_alike_the_paper_has_tde_several_times_worse(results, instruments):
    """Table 4: the paper has TDE's errors after each pulse several times the proposed method's
    (14.0/-4.3 against 2.0/-1.8 mm at 1.2 A). With a healthy TDE both reject the pulses to within
    about one ADC step on the rig (0.9/-0.7 to 0.9/-1.2 mm each) and to 0.3 mm with ideal
    instruments: the claim does not hold; no window has TDE's peak error even twice the proposed
    method's plus 0.2 mm."""
    _, runs = results("fig09_step_stiffness", RIG if instruments == "rig" else IDEAL_INSTRUMENTS)
    ef, tde = healthy(runs, "estimated_force", "tde")
    for window in ("1.2 A pulse", "0.8 A pulse", "0.6 A pulse"):
        m = f"max/min error, {window}"
        assert peak(tde, m) < 2 * peak(ef, m) + 0.2, m
        assert peak(ef, m) < 1.5, m                                          # the proposed rejects them too


def test_fig09_estimated_force_tracks_the_measured_bending_force(results):
    """Fig. 9(b): the estimated F_d follows the measured one through the stiffness pulses."""
    _, runs = results("fig09_step_stiffness", RIG)
    r = runs["estimated_force"].result
    t = r.time
    steady, pulse = (t > 60) & (t < 100), (t > 105) & (t < 125)
    for signal in ("F_d_est", "F_d"):          # the estimate rises with the stiffness as the measured force does
        assert np.mean(r[signal][pulse]) > 1.15 * np.mean(r[signal][steady])
    assert np.corrcoef(r["F_d_est"][t > 60], r["F_d"][t > 60])[0, 1] > 0.7


# --- Fig. 10: sine and stiffness pulses -------------------------------------------------------------
def test_fig10_tde_is_ahead_on_the_rig_the_proposed_with_ideal_instruments(results):
    """Table 4 (Fig. 10): the paper has the proposed method ahead in every window. On the rig's
    instruments TDE's largest error is the smaller in two windows of three: the claim does not
    hold. With ideal instruments the proposed method's is the smaller in every window: it holds."""
    sc, rig = results("fig10_sine_stiffness", RIG)
    ef, tde = healthy(rig, "estimated_force", "tde")
    assert sum(peak(tde, m.name) < peak(ef, m.name) for m in sc.metrics) >= 2
    _, ideal = results("fig10_sine_stiffness")
    ef, tde = healthy(ideal, "estimated_force", "tde")
    assert all(peak(ef, m.name) < peak(tde, m.name) for m in sc.metrics)


# --- Figs 13-16: closed-loop stiffness ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["fig13_14_closed_loop_step", "fig15_16_closed_loop_sine"])
def test_closed_loop_stiffness_tracks_where_reachable(results, name):
    """Figs 13 and 15: S_b follows S_d wherever S_d is reachable; below S_b,min it saturates there."""
    sc, runs = results(name)
    for c, run in runs.items():
        assert_healthy(run)
        r = run.result
        assert run.metrics["stiffness RMS error where S_d is reachable"] < 20.0, c   # 1e-6 N m^2; S_d spans ~200
        sd, sb, t = r["S_d"] * 1e6, r["S_b"] * 1e6, r.time
        held = (t > 40) & (t < 80)                                # S_d = 667: a slight heating
        assert np.max(np.abs(sb[held] - sd[held])) < 5.0, c
        s_min = float(np.min(sb))
        assert np.all(sb[sd < s_min] >= s_min - 1e-6)             # Eq 37 dips below S_b,min: saturates there


def closed_loop_rms(results, name) -> dict:
    """{instruments: (proposed, TDE) e_RMS 80-350 s} of a closed-loop stiffness scenario, both healthy."""
    out = {}
    for label, plant in (("rig", RIG), ("ideal", IDEAL_INSTRUMENTS)):
        _, runs = results(name, plant)
        out[label] = tuple(r.metrics["e_RMS 80-350 s"] for r in healthy(runs, "estimated_force", "tde"))
    return out


def test_fig14_holds_on_the_rig_and_is_a_tie_with_ideal_instruments(results):
    """Fig. 14: the paper has the proposed method more accurate under closed-loop stiffness control.
    On the rig's instruments its e_RMS is the smaller: the claim holds. With ideal instruments both
    are within 25 % of each other (about 0.1 mm): no claim either way."""
    e = closed_loop_rms(results, "fig13_14_closed_loop_step")
    assert e["rig"][0] < e["rig"][1]
    assert 0.8 < e["ideal"][0] / e["ideal"][1] < 1.25


def test_fig16_tde_is_ahead_on_the_rig_the_proposed_with_ideal_instruments(results):
    """Fig. 16: the paper has the proposed method oscillating less under closed-loop stiffness
    control on a sine. On the rig's instruments TDE's e_RMS is the smaller: the claim does not hold.
    With ideal instruments the proposed method's is: it holds."""
    e = closed_loop_rms(results, "fig15_16_closed_loop_sine")
    assert e["rig"][1] < e["rig"][0]
    assert e["ideal"][0] < e["ideal"][1]
