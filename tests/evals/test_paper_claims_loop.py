"""The paper's claims about its controllers, tested honestly on the co-simulations of its scenarios.

Every ordering test first asserts that each controller it compares is healthy (stable, settles, no
limit cycle, not pinned at a voltage limit: analysis.claims.assert_healthy) and fails loudly if
not; only then does it assert the ordering we measure. Where our simulation disagrees with the
paper, the test asserts what we find and says so; docs/reading.md ("Where the simulation
disagrees with the paper") gives the reasons.

The baselines are built as their literature builds them (docs/controllers.md): TDE with a
low-pass on the measured position and B_bar at half the linearised loop's stability limit; the PI
in the velocity form, SIMC-tuned on the linearised plant. The literal Eq 32 and Eq 33 are tested as
the defects they are. The orderings are tested on the rig's instruments where the compared
controllers are healthy there (Figs 9, 10, 14), and with the instruments made ideal
(models.soft_robot.IDEAL_INSTRUMENTS) where the proposed controller is not (Figs 7, 8: on the
rig's 8-bit PWM, about 7 mm of x per count on the heating branch, it hunts by a few mm).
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


def test_proposed_limit_cycles_on_the_rigs_pwm_in_fig07(results):
    """On the rig's instruments the proposed controller does not settle within the 2 mm band after
    the square wave's steps: one PWM count moves x by about 7 mm on the heating branch."""
    _, runs = results("fig07_square", RIG)
    assert not health(runs["estimated_force"])["checks"]["settles"]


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


# --- Fig. 7: square wave (ideal instruments) -----------------------------------------------------
def test_fig07_proposed_has_a_smaller_rms_error_than_tde(results):
    """Section 3.3: e_RMS over 50-320 s, proposed < TDE (paper 3.12 < 3.32 mm). Holds here."""
    _, runs = results("fig07_square")
    ef, tde = healthy(runs, "estimated_force", "tde")
    assert ef.metrics["e_RMS 50-320 s"] < tde.metrics["e_RMS 50-320 s"]


def test_fig07_pi_beats_tde_the_paper_claims_the_opposite(results):
    """Table 4 (Fig. 7): e_RMS proposed < TDE < PI (3.12 < 3.32 < 10.23 mm). With all three healthy
    the proposed controller is ahead of PI, but the SIMC-tuned PI is ahead of TDE (whose Table 3
    reaching law, lambda = 0.5 and zeta = 0.2 1/s, is slower than the PI's closed loop): TDE < PI
    does not hold. Also on the rig's instruments, where the proposed controller hunts."""
    _, runs = results("fig07_square")
    ef, tde, pi = healthy(runs, "estimated_force", "tde", "pi")
    m = "e_RMS 50-320 s"
    assert ef.metrics[m] < pi.metrics[m] < tde.metrics[m]
    _, rig = results("fig07_square", RIG)
    tde, pi = healthy(rig, "tde", "pi")
    assert pi.metrics[m] < tde.metrics[m]


def test_fig07_proposed_settles_faster_than_tde(results):
    """Section 3.3: after the step down at 80 s the proposed method settles first (12 s vs 30 s). Holds."""
    _, runs = results("fig07_square")
    ef, tde = healthy(runs, "estimated_force", "tde")
    assert ef.metrics["settling after 80 s"] < tde.metrics["settling after 80 s"]


# --- Fig. 8: sine (ideal instruments) -------------------------------------------------------------
def test_fig08_proposed_has_the_smaller_peak_error(results):
    """Fig. 8: the proposed method's max/min errors are the smallest (2.8/-3.8 against TDE's
    4.8/-3.8 mm). Holds here against the filtered TDE (the filter's lag costs TDE on a sine)."""
    _, runs = results("fig08_sine")
    ef, tde = healthy(runs, "estimated_force", "tde")
    assert peak(ef, "max/min error, 1/120 Hz") < peak(tde, "max/min error, 1/120 Hz")


# --- Fig. 9: step and open-loop stiffness pulses (the rig's instruments) --------------------------
def test_fig09_tde_settles_faster_after_the_step_the_paper_claims_the_opposite(results):
    """Fig. 9: settling after the step, proposed 40 s against TDE 70 s in the paper. On the rig's
    instruments, both healthy, TDE settles first into the 1 mm band: the claim does not hold."""
    _, runs = results("fig09_step_stiffness", RIG)
    ef, tde = healthy(runs, "estimated_force", "tde")
    assert tde.metrics["settling after the step"] < ef.metrics["settling after the step"]


@pytest.mark.parametrize("window", ["1.2 A pulse", "0.8 A pulse", "0.6 A pulse"])
def test_fig09_tde_rejects_the_stiffness_pulses_better_the_paper_claims_the_opposite(results, window):
    """Table 4: the paper has TDE's errors after each pulse several times the proposed method's
    (14.0/-4.3 against 2.0/-1.8 mm at 1.2 A). A healthy TDE rejects the pulses better here: the
    claim does not hold; the stiffness estimate does not help the proposed method (the
    frozen_stiffness ablation gives the same errors, docs/controllers.md)."""
    _, runs = results("fig09_step_stiffness", RIG)
    ef, tde = healthy(runs, "estimated_force", "tde")
    assert peak(tde, f"max/min error, {window}") < peak(ef, f"max/min error, {window}")


def test_fig09_estimated_force_tracks_the_measured_bending_force(results):
    """Fig. 9(b): the estimated F_d follows the measured one through the stiffness pulses."""
    _, runs = results("fig09_step_stiffness", RIG)
    r = healthy(runs, "estimated_force")[0].result
    t = r.time
    steady, pulse = (t > 60) & (t < 100), (t > 105) & (t < 125)
    for signal in ("F_d_est", "F_d"):          # the estimate rises with the stiffness as the measured force does
        assert np.mean(r[signal][pulse]) > 1.15 * np.mean(r[signal][steady])
    assert np.corrcoef(r["F_d_est"][t > 60], r["F_d"][t > 60])[0, 1] > 0.7


# --- Fig. 10: sine and stiffness pulses (the rig's instruments) -----------------------------------
def test_fig10_tde_errors_are_smaller_in_every_window_the_paper_claims_the_opposite(results):
    """Table 4 (Fig. 10): the paper has the proposed method ahead in every window; here TDE is."""
    sc, runs = results("fig10_sine_stiffness", RIG)
    ef, tde = healthy(runs, "estimated_force", "tde")
    for m in sc.metrics:
        assert peak(tde, m.name) < peak(ef, m.name), m.name


# --- Figs 13-16: closed-loop stiffness (ideal instruments) ----------------------------------------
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


def test_fig14_tde_tracks_the_position_better_on_the_rig_the_paper_claims_the_opposite(results):
    """Fig. 14: the paper has the proposed method more accurate under closed-loop stiffness control.
    On the rig's instruments, both healthy, TDE's e_RMS is the smaller (the proposed controller's
    PWM hunting): the claim does not hold there."""
    _, runs = results("fig13_14_closed_loop_step", RIG)
    ef, tde = healthy(runs, "estimated_force", "tde")
    assert tde.metrics["e_RMS 80-350 s"] < ef.metrics["e_RMS 80-350 s"]


def test_fig14_proposed_tracks_the_position_better_on_ideal_instruments(results):
    """Fig. 14 with ideal instruments: the proposed controller, whose Eq 14 branch follows x_d, is the
    more accurate: the claim holds without the PWM's quantisation."""
    _, runs = results("fig13_14_closed_loop_step")
    ef, tde = healthy(runs, "estimated_force", "tde")
    assert ef.metrics["e_RMS 80-350 s"] < tde.metrics["e_RMS 80-350 s"]
