"""The paper's claims about its controllers, tested honestly on the co-simulations of its scenarios.

Every ordering test first asserts that each controller it compares is healthy (stable, settles, no
limit cycle, not pinned at a voltage limit: study.health.assert_healthy) and fails loudly if
not; only then does it assert the ordering we measure. Where our simulation disagrees with the
paper, the test asserts what we find and says so; docs/reading.md ("Where the simulation
disagrees with the paper") gives the reasons.

The baselines are built as their literature builds them (docs/controllers.md): TDE with a
low-pass on the measured position and B_bar at half the linearised loop's stability limit; the PI
in the velocity form, SIMC-tuned on the linearised plant. The proposed controller takes its de/dt
from the same low-pass and its Eq 14 branch from x_d. The literal Eq 32 and Eq 33 are tested as
the defects they are. Each claim is tested on the rig's instruments (the scenario files) and, where
the answer differs, with the instruments made ideal (models.soft_robot.IDEAL_INSTRUMENTS). Every
metric is on the plant's true position x (the reading's are "<name> (x_meas)"); the rig's 12-bit ADC
still limits what a controller can resolve to about one step (0.4-1 mm), so where the claims engine
judges a comparison inside that band a tie (study.claims.evaluate), the test asserts the tie.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from smarobot.study import claims as C
from smarobot.study.health import assert_healthy, health
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import load
from smarobot.models.soft_robot import IDEAL_INSTRUMENTS

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.fixture(scope="module")
def results():
    cache = {}

    def get(name, plant=IDEAL_INSTRUMENTS, controller=None, seed=None):
        key = (name, tuple(sorted(plant.items())), repr(controller), seed)
        if key not in cache:
            sc = load(SCENARIOS / f"{name}.toml")
            sc = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, parameters={**sc.plant.parameters,
                                                                                         **plant}),
                                     controller_parameters={**sc.controller_parameters, **(controller or {})},
                                     seed=sc.seed if seed is None else seed)
            cache[key] = (sc, {r.controller: r for r in run_scenario(sc, progress=False)})
        return cache[key]
    return get


def healthy(runs, *controllers):
    for c in controllers:
        assert_healthy(runs[c])
    return [runs[c] for c in controllers]


def peak(run, metric):
    return max(abs(v) for v in run.metrics[metric])


def claim(cid, sc, runs) -> dict:
    """The claims engine's verdict on a scenario's runs (its metrics, tie bands and health)."""
    return C.evaluate(next(c for c in C.CLAIMS if c.id == cid), {"runs": C.summarise(sc, list(runs.values()))})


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


def test_first_reading_of_the_proposed_law_hunts_more_on_the_rigs_adc(results):
    """Eq 23 with de/dt from the raw x_meas (tau_f = 0) and Eq 24 learning once per sample (the
    first port's reading): one 12-bit ADC step moves the command by psi q dx/dt, about 0.43 V, and
    the per-sample RBF integrates it fast: in the holds after Fig. 7's steps the tip hunts about
    twice as much as with Eq 24 as the printed rate and the low-pass on x_meas (the defaults).
    Largest hunting score, printed reading / defaults, seeds 1-3: 1.16/0.62, 1.21/0.59, 1.41/0.65
    mm. On the calibrated plant neither crosses health's limit-cycle threshold (an earlier reading
    of one noise draw did: the verdict moved with the draw, the ratio does not)."""
    def worst(run):
        return max(w["hunting_score"] for w in health(run)["windows"])
    _, printed = results("fig07_square", RIG, {"estimated_force": {"tau_f": 0.0, "rbf_continuous": 0.0}})
    _, default = results("fig07_square", RIG)
    assert_healthy(default["estimated_force"])
    assert worst(printed["estimated_force"]) > 1.5 * worst(default["estimated_force"])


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
    controller is ahead of both (3.2 mm on the rig), but the SIMC-tuned PI (3.9 mm) is ahead of TDE
    (7.8 mm), whose Table 3 reaching law (lambda = 0.5, zeta = 0.2 1/s: a 5 s time constant) is
    slower than the PI's closed loop (0.8 s): proposed < TDE holds, TDE < PI does not."""
    sc, runs = results("fig07_square", RIG if instruments == "rig" else IDEAL_INSTRUMENTS)
    ef, tde, pi = healthy(runs, "estimated_force", "tde", "pi")
    m = "e_RMS 50-320 s"
    assert ef.metrics[m] < pi.metrics[m] < tde.metrics[m]
    assert [v for _, _, v in claim("fig07.rms", sc, runs)["comparisons"]] == ["holds", "fails"]   # beyond the band


@pytest.mark.parametrize("instruments", ["rig", "ideal"])
def test_fig07_proposed_settles_first(results, instruments):
    """Section 3.3: after the step down at 80 s the proposed method settles first (12 s vs 30 s).
    On the calibrated plant it does: the force feed-forward puts the tip near x_d at once (6.3 s to
    the 1 mm band with ideal instruments; 1.5 s with the command at t_k, before the loop's 2 ms
    delay: the delayed command overshoots the band once), while TDE's slow reaching law takes 21 s
    with ideal instruments and on the rig rarely holds the 1 mm band through the window's last tenth
    ("never", not the window's length). On the rig both times move with the noise draw, because the
    1 mm band is a few ADC steps wide: 1.35, 6.45 and 5.75 s for seeds 1-3 (TDE: 62.5 s, never,
    never; with the command at t_k 49.95, 1.45, 6.05 s against never, 53.6 s, never)."""
    m = "settling after 80 s"
    sc, runs = results("fig07_square", RIG if instruments == "rig" else IDEAL_INSTRUMENTS)
    ef, tde = healthy(runs, "estimated_force", "tde")
    assert ef.metrics[m] < tde.metrics[m] and tde.metrics[m] > 15.0
    if instruments == "ideal":
        assert ef.metrics[m] < 0.5 * tde.metrics[m]
    assert claim("fig07.settling", sc, runs)["outcome"] == "holds"


# --- Fig. 8: sine ----------------------------------------------------------------------------------
def test_fig08_proposed_has_the_smallest_peak_error_with_ideal_instruments(results):
    """Fig. 8: the proposed method's max/min errors are the smallest (2.8/-3.8 against TDE's
    4.8/-3.8 mm). With ideal instruments it holds against the filtered TDE and the PI."""
    _, runs = results("fig08_sine", IDEAL_INSTRUMENTS)
    tde, pi = healthy(runs, "tde", "pi")
    m = "max/min error, 1/120 Hz"
    assert peak(runs["estimated_force"], m) < peak(tde, m) < peak(pi, m)


def test_fig08_on_the_rig_which_peak_is_smaller_moves_with_the_noise_draw(results):
    """On the rig's instruments which of the proposed method's and TDE's largest errors is the
    smaller moves with the noise draw (seeds 1-3: 3.14/2.00, 3.16/2.03, 3.24/3.89 mm; with the
    command at t_k, before the loop's 2 ms delay, 3.01/2.82, 2.68/2.85, 2.63/2.53 mm): the sine's
    peaks are set by the wire's lag, which neither controller removes, and where an ADC step falls
    decides by how much TDE's chattering command overshoots. The paper's "smallest" does not hold on
    the rig for every draw."""
    m = "max/min error, 1/120 Hz"
    signs = set()
    for seed in (1, 2, 3):
        _, runs = results("fig08_sine", RIG, seed=seed)
        ef, tde = healthy(runs, "estimated_force", "tde")
        assert peak(ef, m) < 4.0 and peak(tde, m) < 4.5                 # both track: the paper's 2.8-4.8 mm
        signs.add(peak(ef, m) < peak(tde, m))
    assert signs == {True, False}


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
    (14.0/-4.3 against 2.0/-1.8 mm at 1.2 A). On the plant calibrated to Eq 14 a held-voltage pulse
    moves the tip by 0.2 mm (docs/model.md), and on the true position both controllers keep the
    pulse windows under a millimetre (on the rig the proposed 0.55/-0.10, 0.07/-0.39, -0.03/-0.38 mm,
    TDE 0.61/-0.78, 0.58/-0.55, 0.59/-0.59 mm; with ideal instruments at most 0.26 and 0.21 mm).
    Three of six comparisons hold on the rig and the rest are inside the 0.41 mm ADC step; all six
    are inside the 0.1 mm floor with ideal instruments: a tie either way, never "several times"."""
    sc, runs = results("fig09_step_stiffness", RIG if instruments == "rig" else IDEAL_INSTRUMENTS)
    ef, tde = healthy(runs, "estimated_force", "tde")
    for window in ("1.2 A pulse", "0.8 A pulse", "0.6 A pulse"):
        m = f"max/min error, {window}"
        assert peak(ef, m) < 0.6 and peak(tde, m) < 0.8, m                   # the paper: 1.0-2.0 and 1.5-14 mm
    assert claim("fig09.pulses", sc, runs)["outcome"] == "ties"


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
    instruments it never is: over seeds 1-3 TDE's largest error is the smaller in 5 of the 9 windows
    (seed 1: 1.51/1.22, 1.80/2.23, 1.38/3.02 mm proposed/TDE; seed 2: 2.90/2.63, 1.88/1.11,
    2.80/1.28; seed 3: 1.65/1.81, 2.65/1.13, 1.45/2.19) and the claim ties once and fails twice
    (with the command at t_k, before the loop's 2 ms delay, seed 1 had TDE ahead in all three
    windows). With ideal instruments
    the proposed method's largest |error| is the smaller in two windows of three, but the claim
    compares max and min apart and TDE's max error is the smaller in the first and last windows by
    about 1 mm: it fails there too."""
    ahead, outcomes = 0, []
    for seed in (1, 2, 3):
        sc, rig = results("fig10_sine_stiffness", RIG, seed=seed)
        ef, tde = healthy(rig, "estimated_force", "tde")
        ahead += sum(peak(tde, m.name) < peak(ef, m.name) for m in sc.metrics)
        outcomes.append(claim("fig10.windows", sc, rig)["outcome"])
    assert ahead >= 4 and "holds" not in outcomes and "fails" in outcomes, (ahead, outcomes)
    sc, ideal = results("fig10_sine_stiffness")
    ef, tde = healthy(ideal, "estimated_force", "tde")
    assert sum(peak(ef, m.name) < peak(tde, m.name) for m in sc.metrics) >= 2
    verdicts = [v for _, _, v in claim("fig10.windows", sc, ideal)["comparisons"]]
    assert verdicts[0] == verdicts[4] == "fails"                          # the max errors 100-220, 340-460 s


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


def closed_loop_rms(results, name, cid) -> dict:
    """{instruments: (proposed e_RMS 80-350 s, TDE's, the claim's outcome)} of a closed-loop
    stiffness scenario, both healthy."""
    out = {}
    for label, plant in (("rig", RIG), ("ideal", IDEAL_INSTRUMENTS)):
        sc, runs = results(name, plant)
        out[label] = (*(r.metrics["e_RMS 80-350 s"] for r in healthy(runs, "estimated_force", "tde")),
                      claim(cid, sc, runs)["outcome"])
    return out


def test_fig14_is_a_tie_on_both_instruments(results):
    """Fig. 14: the paper has the proposed method more accurate under closed-loop stiffness control.
    On the true position both hold the step to a fraction of a millimetre: on the rig the proposed
    method's e_RMS is the smaller (0.15 against 0.25 mm) but by less than the 0.41 mm ADC step at
    50 mm; with ideal instruments they are within 0.1 mm (0.10 and 0.08 mm). A tie either way."""
    e = closed_loop_rms(results, "fig13_14_closed_loop_step", "fig14.rms")
    assert e["rig"][0] < e["rig"][1] < 0.4 and e["rig"][2] == "ties"
    assert abs(e["ideal"][0] - e["ideal"][1]) < 0.1 and e["ideal"][2] == "ties"


def test_fig16_is_a_tie_on_the_rig_and_fails_with_ideal_instruments(results):
    """Fig. 16: the paper has the proposed method oscillating less under closed-loop stiffness
    control on a sine. On the rig's instruments the two e_RMS differ by less than the 0.70 mm RMS of
    the ADC step over the sine, the smaller one changing with the noise draw (TDE - proposed:
    -0.18, -0.21, -0.03 mm for seeds 1-3): a tie. With ideal
    instruments TDE's is the smaller by more than the 0.1 mm floor (0.19 against 0.50 mm): it fails."""
    e = closed_loop_rms(results, "fig15_16_closed_loop_sine", "fig16.rms")
    assert e["rig"][2] == "ties"
    assert e["ideal"][1] < e["ideal"][0] - 0.1 and e["ideal"][2] == "fails"
