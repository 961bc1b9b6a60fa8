"""The paper's claims about the controllers, asserted on the co-simulations of its scenarios.

The numbers themselves are printed beside the paper's by `smarobot run`; here only what the
paper claims is asserted: the orderings, and that closed-loop stiffness control tracks S_d.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from smarobot.cosim.metrics import error
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import load
from smarobot.models.soft_robot import IDEAL_INSTRUMENTS

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.fixture(scope="module")
def results():
    cache = {}

    def get(name, plant=None):
        key = (name, tuple(sorted((plant or {}).items())))
        if key not in cache:
            sc = load(SCENARIOS / f"{name}.toml")
            sc = dataclasses.replace(sc, plant=dataclasses.replace(
                sc.plant, parameters={**sc.plant.parameters, **(plant or {})}))
            cache[key] = (sc, {r.controller: r for r in run_scenario(sc, progress=False)})
        return cache[key]
    return get


def test_fig07_rms_error_orders_estimated_force_tde_pi(results):
    """Section 3.3: e_RMS over 50-320 s, proposed < TDE < PI (paper: 3.12 < 3.32 < 10.23 mm)."""
    _, runs = results("fig07_square")
    rms = {c: r.metrics["e_RMS 50-320 s"] for c, r in runs.items()}
    assert rms["estimated_force"] < rms["tde"] < rms["pi"], rms


def test_fig07_estimated_force_settles_faster_than_tde(results):
    """Section 3.3: after the step down at 80 s the proposed method settles first (12 s vs 30 s).

    Asserted with ideal instruments (the scenario's 12-bit ADC kept): on the rig's defaults, with
    0.5 mV of sensor noise and 23.5 mV PWM steps (about 7 mm of x per count on the heating branch),
    neither controller stays inside the 1 mm band (docs/reading.md, "SMA-2 tendon and the rig");
    on ideal instruments the proposed method settles in 13.5 s and TDE not at all."""
    _, runs = results("fig07_square", IDEAL_INSTRUMENTS | {"flex.adc_bits": 12.0})
    ef, tde = (runs[c].metrics["settling after 80 s"] for c in ("estimated_force", "tde"))
    assert ef < tde


def test_fig08_estimated_force_has_the_smallest_error_at_1_120_hz(results):
    """Fig. 8: over 50-280 s the proposed method has the smallest max/min errors, PI the largest."""
    _, runs = results("fig08_sine")
    peak = {c: max(abs(v) for v in r.metrics["max/min error, 1/120 Hz"]) for c, r in runs.items()}
    assert peak["estimated_force"] < peak["tde"] and peak["estimated_force"] < peak["pi"], peak


def test_fig09_largest_error_after_the_1_2_A_pulse(results):
    """Table 4: after the 1.2 A pulse (100-220 s) the proposed method's largest error is smaller
    than TDE's (paper: 2.0/-1.8 against 14.0/-4.3 mm)."""
    _, runs = results("fig09_step_stiffness")
    peak = {c: max(abs(v) for v in r.metrics["max/min error, 1.2 A pulse"]) for c, r in runs.items()}
    assert peak["estimated_force"] < peak["tde"], peak


def test_fig09_estimated_force_tracks_the_measured_bending_force(results):
    """Fig. 9(b): the estimated F_d follows the measured one through the stiffness pulses."""
    _, runs = results("fig09_step_stiffness")
    r = runs["estimated_force"].result
    t = r.time
    steady = (t > 60) & (t < 100)
    pulse = (t > 105) & (t < 125)
    # the estimate rises with the stiffness as the measured force does
    for signal in ("F_d_est", "F_d"):
        assert np.mean(r[signal][pulse]) > 1.15 * np.mean(r[signal][steady])
    assert np.corrcoef(r["F_d_est"][(t > 60) & (t < 460)], r["F_d"][(t > 60) & (t < 460)])[0, 1] > 0.7


def test_fig10_estimated_force_errors_are_smaller_than_tde(results):
    """Table 4 (time windows): in every window the proposed method's largest error is smaller."""
    sc, runs = results("fig10_sine_stiffness")
    for m in sc.metrics:
        ef, tde = (max(abs(v) for v in runs[c].metrics[m.name]) for c in ("estimated_force", "tde"))
        assert ef < tde, m.name


@pytest.mark.parametrize("name", ["fig13_14_closed_loop_step", "fig15_16_closed_loop_sine"])
def test_closed_loop_stiffness_tracks_where_reachable(results, name):
    """Figs 13 and 15: S_b follows S_d wherever S_d is reachable (662.7-895.7e-6 N m^2)."""
    sc, runs = results(name)
    for c, run in runs.items():
        r = run.result
        rms = run.metrics["stiffness RMS error where S_d is reachable"]
        assert rms < 20.0, (c, rms)                               # 1e-6 N m^2; S_d spans ~200
        sd, sb, t = r["S_d"] * 1e6, r["S_b"] * 1e6, r.time
        held = (t > 40) & (t < 80)                                # S_d = 667: a slight heating
        assert np.max(np.abs(sb[held] - sd[held])) < 5.0, c
        unreachable = sd < 662.7
        if unreachable.any():                                      # Eq 37 dips to 650: saturates at the minimum
            assert np.all(sb[unreachable] >= 662.7 - 1e-6)


def test_fig13_14_proposed_tracks_the_position_better_than_tde(results):
    """Fig. 14: with closed-loop stiffness control the proposed method tracks more accurately."""
    _, runs = results("fig13_14_closed_loop_step")
    rms = {c: r.metrics["e_RMS 80-350 s"] for c, r in runs.items()}
    assert rms["estimated_force"] < rms["tde"], rms
    e = error(runs["estimated_force"].result)
    assert np.max(np.abs(e[runs["estimated_force"].result.time > 80])) < 10.0
