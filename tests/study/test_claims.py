"""Claims: run health judged from recorded signals (synthetic runs with known pathologies), claim
outcomes and margins, the sampled unknowns, and `smarobot claims --samples 2` end to end."""

import json
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from smarobot.study import claims as C
from smarobot.study import health as H
from smarobot.study import unknowns as U
from smarobot.cosim.master import Result

ROOT = Path(__file__).resolve().parents[2]
DT = 0.05


@dataclass
class FakeRun:
    controller: str
    result: Result


def run(e_of_t, ref_of_t=None, u_of_t=None, i_sma3=None, duration=200.0, command="V_sma2", controller="x"):
    """A run whose x_meas - x_ref is e(t), x_ref a step to 40 mm at 10 s unless given."""
    t = DT * np.arange(int(round(duration / DT)) + 1)
    ref = ref_of_t(t) if ref_of_t else np.where(t >= 10, 40.0, 0.0)
    e = e_of_t(t)
    u = u_of_t(t) if u_of_t else np.full_like(t, 3.0)
    signals = {"x_ref": ref, "x_meas": ref + e, command: u}
    if i_sma3 is not None:
        signals["i_sma3"] = i_sma3(t)
    return FakeRun(controller, Result(t, signals, {}))


def settled(t):
    return np.where(t < 10, 0.0, -40.0 * np.exp(-(t - 10) / 3.0))     # first-order rise to the step


def test_a_settled_step_is_healthy():
    h = H.health(run(settled))
    assert h["healthy"], h["reasons"]
    assert [w["window"] for w in h["windows"]] == [[10.0, 200.0]]    # the rest before the step is not judged


def test_a_limit_cycle_is_caught():
    h = H.health(run(lambda t: settled(t) + 5.0 * np.sin(2 * np.pi * t / 8.0) * (t > 10)))
    assert not h["healthy"]
    assert not h["checks"]["no_limit_cycle"] and not h["checks"]["settles"] and h["checks"]["bounded"]
    # a sine's score is its peak-to-peak, here 10 mm plus what the 10 s mean of an 8 s period leaves
    assert any("hunts, score 11.7 mm" in r for r in h["reasons"]), h["reasons"]


def test_a_steady_offset_does_not_settle_but_is_no_limit_cycle():
    h = H.health(run(lambda t: settled(t) + 3.0 * (t > 10)))
    assert h["checks"] == {"finite": True, "bounded": True, "settles": False, "no_limit_cycle": True,
                           "no_lag": True, "not_pinned": True}


def test_a_command_pinned_at_its_limit():
    h = H.health(run(settled, u_of_t=lambda t: np.where(t > 150, 6.0, 3.0)))
    assert not h["checks"]["not_pinned"] and h["checks"]["settles"]
    assert "V_sma2 at a limit (0 or 6) 100% of the tail" in h["reasons"][0]
    # PWM commands are judged against 0-255: 6 counts is not a limit
    assert H.health(run(settled, u_of_t=lambda t: np.where(t > 150, 6.0, 3.0), command="PWM_sma2"))["healthy"]
    assert not H.health(run(settled, u_of_t=lambda t: np.where(t > 150, 255.0, 3.0), command="PWM_sma2"))["healthy"]


def test_a_run_that_is_not_finite():
    h = H.health(run(lambda t: np.where(t > 100, np.nan, 0.0)))
    assert not h["healthy"] and not h["checks"]["finite"]


def test_a_fall_after_a_stiffness_change_is_unbounded_even_if_it_recovers():
    """The tip dropping to rest (-40 mm) during a 20 s pulse is no win for the other controller."""
    def e(t):
        return settled(t) + np.where((t > 105) & (t < 125), -38.0, 0.0)
    pulse = lambda t: np.where((t >= 100) & (t < 120), 1.2, 0.0)          # noqa: E731
    h = H.health(run(e, i_sma3=pulse, duration=220.0))
    assert not h["checks"]["bounded"]
    assert any("after the stiffness change" in r for r in h["reasons"])
    assert H.health(run(settled, i_sma3=pulse, duration=220.0))["healthy"]


def test_tracking_a_sine_with_a_lagging_error_is_healthy_but_a_fast_oscillation_is_not():
    ref = lambda t: 45 + 15 * np.sin(2 * np.pi * t / 120)                 # noqa: E731
    lag = lambda t: -3.0 * np.cos(2 * np.pi * t / 120)                    # noqa: E731
    good = H.health(run(lag, ref_of_t=ref, duration=300.0))
    assert good["healthy"], good["reasons"]
    assert good["windows"][0]["kind"] == "track"
    bad = H.health(run(lambda t: lag(t) + 3.0 * np.sin(2 * np.pi * t / 6), ref_of_t=ref, duration=300.0))
    assert not bad["checks"]["no_limit_cycle"] and bad["checks"]["bounded"]


def test_hunting_has_no_knife_edge_at_4_mm():
    """The old rule (peak-to-peak > 4 mm and 3 crossings of +-1.5 mm) passed a 3.97 mm hunt; the score
    (2 sqrt 2 RMS about the 10 s mean: a sine's peak-to-peak) puts the limit at 2 mm, between the
    healthy runs' scores (at most about 1 mm) and hunting ones (4 mm and more)."""
    def hunt(pp, period=5.0):                   # two periods in the 10 s mean: it removes nothing of them
        return H.health(run(lambda t: settled(t) + 0.5 * pp * np.sin(2 * np.pi * t / period) * (t > 10)))
    caught = hunt(3.97)
    assert not caught["checks"]["no_limit_cycle"] and caught["checks"]["settles"]      # within +-2 mm, yet hunting
    assert caught["windows"][0]["hunting_score"] == pytest.approx(3.97, rel=0.02)
    quiet = hunt(1.0)
    assert quiet["healthy"] and quiet["windows"][0]["hunting_score"] == pytest.approx(1.0, rel=0.02)
    assert quiet["marginal"] == []
    # within a factor 1.2 under the limit: healthy, but marginal (a claim does not count such a baseline)
    close = hunt(1.8)
    assert close["healthy"] and close["marginal"] and close["marginal"][0].startswith("no_limit_cycle: 10-200 s")
    # the crossings' hysteresis scales with the score: a slow drift of the same size is no hunt
    drift = H.health(run(lambda t: settled(t) + 1.9 * np.clip((t - 150) / 50, 0, 1)))
    assert drift["checks"]["no_limit_cycle"], drift["reasons"]


def triangle(t, period=160.0):
    """x_d: a 20-60 mm triangle from 10 s (reversals every 80 s)."""
    phase = np.mod(t - 10, period) / period
    return np.where(t < 10, 0.0, 20 + 40 * (1 - np.abs(2 * phase - 1)))


def test_a_sustained_lag_at_each_reversal_fails_health():
    """Issue 15: a PI lagging 14-17 mm for about 40 s at each reversal of a triangle passed. The 10 s
    mean of |x - x_d| while x_d moves is limited to 12 mm (twice the paper's largest tracking error,
    the PI's 6.1 mm in Fig. 8); a 3 mm lag passes."""
    def lagging(size):
        def e(t):
            since = np.mod(t - 10, 80.0)                    # time since the last reversal
            return np.where((t > 10) & (since < 40), -size * np.clip(np.sin(np.pi * since / 40), 0, 1) ** 0.3, 0.0)
        return e
    bad = H.health(run(lagging(16.0), ref_of_t=triangle, duration=490.0))
    assert not bad["healthy"] and not bad["checks"]["no_lag"], bad["reasons"]
    assert bad["windows"][0]["lag"] == pytest.approx(15.4, abs=0.5)
    assert any("averages 15" in r and "while x_d moves (limit 12)" in r for r in bad["reasons"]), bad["reasons"]
    low = H.health(run(lagging(14.0), ref_of_t=triangle, duration=490.0))       # the lower end
    assert not low["checks"]["no_lag"] and low["windows"][0]["lag"] == pytest.approx(13.5, abs=0.5)
    good = H.health(run(lagging(3.0), ref_of_t=triangle, duration=490.0))
    assert good["checks"]["no_lag"] and good["windows"][0]["lag"] < 3.0, good["reasons"]
    close = H.health(run(lagging(11.0), ref_of_t=triangle, duration=490.0))       # 10.6 mm: 10-12 is marginal
    assert close["healthy"] and [m.split(":")[0] for m in close["marginal"]] == ["no_lag"], close


def test_assert_healthy_fails_loudly_naming_the_controller():
    with pytest.raises(AssertionError, match=r"tde is not healthy: settles: 10-200 s"):
        H.assert_healthy(run(lambda t: settled(t) + 3.0 * (t > 10), controller="tde"))
    assert H.assert_healthy(run(settled))["healthy"]


# -- claims: outcomes and margins -------------------------------------------------------------------

def summaries(ef, tde, pi=None, healthy=("estimated_force", "tde", "pi"), ties=None):
    """A study's task result; `ties`: {controller: tie bands} (none: the 0.1 mm floor)."""
    out = {}
    for c, v in (("estimated_force", ef), ("tde", tde), ("pi", pi)):
        if v is not None:
            out[c] = {"metrics": v, "health": {"healthy": c in healthy}, "ties": (ties or {}).get(c, {})}
    return {"runs": out}


FIG07 = next(c for c in C.CLAIMS if c.id == "fig07.rms")
FIG09 = next(c for c in C.CLAIMS if c.id == "fig09.pulses")


def test_a_claim_holds_with_its_smallest_margin():
    r = C.evaluate(FIG07, summaries({"e_RMS 50-320 s": 3.0}, {"e_RMS 50-320 s": 3.5}, {"e_RMS 50-320 s": 10.0}))
    assert r["outcome"] == "holds" and r["margin"] == pytest.approx(0.5)
    assert [(lab, v) for lab, _, v in r["comparisons"]] == [("e_RMS: TDE - proposed", "holds"),
                                                            ("e_RMS: PI - TDE", "holds")]


def test_a_claim_fails_where_one_ordering_does_not_hold():
    r = C.evaluate(FIG07, summaries({"e_RMS 50-320 s": 3.0}, {"e_RMS 50-320 s": 12.0}, {"e_RMS 50-320 s": 10.0}))
    assert r["outcome"] == "fails" and r["margin"] == pytest.approx(-2.0)


def test_an_unhealthy_baseline_is_never_a_win():
    r = C.evaluate(FIG07, summaries({"e_RMS 50-320 s": 3.0}, {"e_RMS 50-320 s": 30.0}, {"e_RMS 50-320 s": 40.0},
                                    healthy=("estimated_force", "pi")))
    assert r["outcome"] == "unhealthy" and r["unhealthy"] == ["tde"]


def test_a_marginal_baseline_is_not_counted():
    r = summaries({"e_RMS 50-320 s": 3.0}, {"e_RMS 50-320 s": 30.0}, {"e_RMS 50-320 s": 40.0})
    r["runs"]["pi"]["health"]["marginal"] = ["no_lag: 10-280 s: lag 11 mm, within a factor 1.2 of the limit 12"]
    e = C.evaluate(FIG07, r)
    assert e["outcome"] == "marginal" and e["marginal"] == ["pi"] and e["unhealthy"] == []
    r["runs"]["estimated_force"]["health"]["marginal"] = r["runs"]["pi"]["health"].pop("marginal")
    assert C.evaluate(FIG07, r)["outcome"] == "holds"               # the proposed controller's never gates


def test_an_unhealthy_proposed_controller_is_counted_with_its_metrics():
    """Its hunting is in its metrics: the configuration counts (a win or a loss), flagged."""
    loses = C.evaluate(FIG07, summaries({"e_RMS 50-320 s": 9.0}, {"e_RMS 50-320 s": 5.0}, {"e_RMS 50-320 s": 10.0},
                                        healthy=("tde", "pi")))
    assert loses["outcome"] == "fails" and loses["proposed_healthy"] is False and loses["unhealthy"] == []
    wins = C.evaluate(FIG07, summaries({"e_RMS 50-320 s": 3.0}, {"e_RMS 50-320 s": 5.0}, {"e_RMS 50-320 s": 10.0},
                                       healthy=("tde", "pi")))
    assert wins["outcome"] == "holds" and wins["proposed_healthy"] is False


def test_pulse_windows_compare_max_and_min_separately():
    names = ["max/min error, 1.2 A pulse", "max/min error, 0.8 A pulse", "max/min error, 0.6 A pulse"]
    ef = {n: [1.0, -1.0] for n in names}
    tde = {n: [2.0, -3.0] for n in names}
    tde[names[2]] = [2.0, -0.5]                 # TDE's min error smaller after the 0.6 A pulse
    r = C.evaluate(FIG09, summaries(ef, tde))
    assert r["outcome"] == "fails" and r["margin"] == pytest.approx(-0.5)
    assert len(r["comparisons"]) == 6


def test_a_margin_inside_the_tie_band_is_a_tie_counted_apart():
    """Issue 15: exact ADC-code ties (margin 0 or -0.002 mm) counted as failures. Inside the band
    (one ADC step where the metric is read, at least 0.1 mm) a comparison is a tie; a claim with
    a tie and no failure is a tie, one failure makes it fail."""
    assert [C.judge(m, 0.1) for m in (0.0, -0.002, 0.1, 0.11, -0.11, math.nan)] == \
        ["tie", "tie", "tie", "holds", "fails", "tie"]
    names = ["max/min error, 1.2 A pulse", "max/min error, 0.8 A pulse", "max/min error, 0.6 A pulse"]
    ef = {n: [0.51, -0.72] for n in names}
    tde = {n: [0.51, -0.72] for n in names}
    tde[names[0]] = [1.9, -2.0]
    r = C.evaluate(FIG09, summaries(ef, tde))                # the floor: the 0.8 and 0.6 A windows tie
    assert r["outcome"] == "ties" and r["margin"] == 0.0
    assert [v for _, _, v in r["comparisons"]] == ["holds", "holds", "tie", "tie", "tie", "tie"]
    # with a tie band of 1.4 mm (a 10-bit reading near 30 mm) the 1.2 A window ties too
    wide = {c: {n: [1.4, 1.4] for n in names} for c in ("estimated_force", "tde")}
    assert [v for _, _, v in C.evaluate(FIG09, summaries(ef, tde, ties=wide))["comparisons"]][:2] == ["tie", "tie"]
    tde[names[2]] = [0.51, -0.5]                             # TDE's |min| 0.22 mm smaller: beyond the floor
    assert C.evaluate(FIG09, summaries(ef, tde))["outcome"] == "fails"


SETTLING = next(c for c in C.CLAIMS if c.id == "fig09.settling")
M9 = "settling after the step"


def test_settling_comparisons_hold_at_the_tolerance_and_one_band_either_side_or_tie():
    def verdict(ef, tde):
        return C.evaluate(SETTLING, summaries({M9: ef[0]}, {M9: tde[0]}, ties={
            "estimated_force": {M9: {"band": 0.4, "early": ef[1], "late": ef[2]}},
            "tde": {M9: {"band": 0.4, "early": tde[1], "late": tde[2]}}}))
    # (at 2 mm, at 2.4 mm, at 1.6 mm): Fig. 9 nominal, the proposed first on every band
    r = verdict((12.2, 9.4, 32.9), (53.4, 26.1, 56.4))
    assert r["outcome"] == "holds" and r["margin"] == pytest.approx(41.2)
    # Fig. 7 nominal: TDE first at 2 mm, the proposed at 3.1 mm, neither at 0.9 mm (left out): a tie
    assert verdict((47.3, 9.3, math.inf), (29.6, 14.3, math.inf))["outcome"] == "ties"
    assert verdict((47.3, 20.0, math.inf), (29.6, 14.3, 35.0))["outcome"] == "fails"
    # neither settles on any band: inf - inf is no margin, a tie, and the margin is left out
    never = (math.inf, math.inf, math.inf)
    r = verdict(never, never)
    assert r["outcome"] == "ties" and math.isnan(r["margin"])
    # only the proposed does not settle: it fails by an infinite margin
    r = verdict(never, (29.6, 14.3, 35.0))
    assert r["outcome"] == "fails" and r["margin"] == -math.inf


def test_a_study_that_raised_is_an_error_outcome():
    assert C.evaluate(FIG07, {"error": "FmuError: boom"})["outcome"] == "error"


def test_force_tracking_is_relative_to_the_force():
    t = DT * np.arange(2001)
    f = 1.0 + 0.0 * t
    res = Result(t, {"F_d": f, "F_d_est": f * 1.1}, {})
    assert C.force_tracking(res, (10, 100)) == pytest.approx(0.1)


# -- the studies' cuts ----------------------------------------------------------------------------

def _events(data) -> set:
    """The times the scenario's reference or stiffness command changes."""
    ref, st = data["reference"], data.get("stiffness", {})
    times = {ref["at"]} if ref["kind"] == "step" else set()
    for row in ref.get("segments", []) + st.get("segments", []) + st.get("pulses", []):
        times |= {float(row[0]), float(row[1])}
    return times


def test_every_study_is_cut_at_an_event_so_no_judged_window_is_cut_short():
    """Issue 15: fig07 cut at 320 s left 30 s after the step at 290 s, and a PI's 27 s settling was
    judged unhealthy there. Each study ends at the scenario's end or at a change of its reference
    or stiffness, so its last window is as long as the scenario's own."""
    from smarobot.study.overrides import read_data
    for s in C.STUDIES.values():
        data = read_data(ROOT / "scenarios" / f"{s.scenario}.toml")
        assert s.duration == data["duration"] or s.duration in _events(data), (s.name, s.duration)
        windows = sorted(t for t in _events(data) | {0.0} if t < s.duration)
        assert s.duration - windows[-1] >= 60.0 or s.duration == data["duration"], (s.name, windows[-1])
    assert C.STUDIES["fig07"].duration == 360.0


# -- the unknowns ---------------------------------------------------------------------------------

def test_draws_are_reproducible_and_a_prefix_of_larger_samples():
    assert U.draw(5, 3) == U.draw(5, 3) and U.draw(2, 3) == U.draw(5, 3)[:2] and U.draw(5, 3) != U.draw(5, 4)
    for config in U.draw(50, 0):
        assert 30 <= config["step height"] <= 60 and config["ADC resolution"] in (10, 11, 12, 13, 14)
        assert 0 <= config["sensor noise"] <= 2e-3 and config["sample time"] in (0.02, 0.025, 0.04, 0.05, 0.08, 0.1)


def test_every_sample_time_divides_every_study():
    for s in C.STUDIES.values():
        for dt in next(u for u in U.UNKNOWNS if u.name == "sample time").choices:
            assert abs(s.duration / dt - round(s.duration / dt)) < 1e-6, (s.name, dt)


def test_unknowns_become_overrides_of_each_study():
    config = {"square high level": 55.0, "square low level": 28.0, "sine offset": 42.0, "sine amplitude": 12.0,
              "SMA-2 A_s shift": 1.5, "estimator convection factor": 1.1, "sample time": 0.1, "step height": 33.0}
    nominal = {"plant.parameters.tendon_phase.A_s": 68.0, "controller.estimator.stiffness_heat.a1": 280.0,
               "controller.estimator.stiffness_heat.a3": 250.0, "controller.estimator.stiffness_heat.a4": 260.0}
    square = {"reference": {"kind": "square", "segments": [[10, 80, 60], [80, 150, 30], [150, 220, 60]]}}
    o = U.overrides(square, config, nominal)
    assert o["reference.segments[0][2]"] == 55.0 and o["reference.segments[1][2]"] == 28.0
    assert o["reference.segments[2][2]"] == 55.0 and o["dt"] == 0.1
    assert o["plant.parameters.tendon_phase.A_s"] == pytest.approx(69.5)
    assert o["controller.estimator.stiffness_heat.a3"] == pytest.approx(275.0)
    expr = {"reference": {"kind": "expr", "expr": "45 + 15*sin(0.01*pi*(t - 10))"}}
    assert U.overrides(expr, config, nominal)["reference.expr"] == "42 + 12*sin(0.01*pi*(t - 10))"
    assert U.overrides({"reference": {"kind": "step"}}, config, nominal)["reference.value"] == 33.0


def test_an_unknown_without_its_variable_is_an_error():
    u = U.Unknown("bogus", "K", -1, 1, mode="offset", targets=("plant.parameters.no_such.thing",))
    with pytest.raises(C.ClaimsError, match="unknown 'bogus': the SoftRobot FMU has no variable 'no_such.thing'"):
        U.nominal_values((u,))


# -- end to end -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def claims_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("claims")
    # --master: the engine end to end without compiling the 14 loop FMUs (tests/study/test_fast_runs.py's)
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "claims", "--samples", "2", "--seed", "1",
                        "--master", "--workers", "2", "--quiet", "-o", str(out),
                        "--scenarios-dir", str(ROOT / "scenarios")],
                       capture_output=True, text=True, cwd=ROOT)
    return p, out


@pytest.mark.slow
def test_claims_writes_markdown_png_and_strict_json(claims_run):
    p, out = claims_run
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-3:] == [str(out / n) for n in ("claims.md", "claims.png", "claims.json")]
    assert (out / "claims.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads((out / "claims.json").read_text(), parse_constant=lambda c: pytest.fail(f"non-strict {c}"))
    assert set(doc["claims"]) == {c.id for c in C.CLAIMS} and len(doc["configurations"]) == 2
    md = (out / "claims.md").read_text()
    for cid, c in doc["claims"].items():
        k = c["counts"]
        assert sum(k.values()) == c["n"] == 2
        assert c["fraction_holds"] == k["holds"] / 2
        assert f"| {cid} | {c['figure']} |" in md and f"{k['holds']}/2 " in md and f"| {k['ties']}/2 |" in md
        for e in c["per_configuration"]:          # the outcome follows its comparisons' verdicts
            verdicts = {v for _, _, v in e["comparisons"]}
            expected = {"holds": {"holds"}, "ties": {"holds", "tie"}, "fails": {"holds", "tie", "fails"}}
            if e["outcome"] in expected:
                assert verdicts <= expected[e["outcome"]] and e["outcome"].rstrip("s") in \
                    {v.rstrip("s") for v in verdicts}, (cid, e)
    assert "| holds | ties | fails | not counted: a baseline unhealthy (marginal): by baseline |" in md
    lines = {ln.split()[0]: ln for ln in p.stdout.splitlines() if ln.startswith("  ")}
    for cid, c in doc["claims"].items():          # who kept each claim from being counted, counted per baseline
        sick = [e for e in c["per_configuration"] if e["outcome"] in ("unhealthy", "marginal")]
        by = {k: sum(k in e["unhealthy"] + e["marginal"] for e in sick) for k in c["controllers"]}
        assert c["not_counted_by"] == {k: n for k, n in by.items() if n}, cid
        assert all(1 <= n <= len(sick) for n in c["not_counted_by"].values())
        assert bool(sick) == bool(c["not_counted_by"])
        shown = ", ".join(f"{k} {n}" for k, n in c["not_counted_by"].items())
        assert lines[cid].endswith(f"unhealthy or marginal: {shown}" if sick else f"errors {c['counts']['error']:3d}")


@pytest.mark.slow
def test_claims_count_only_configurations_with_healthy_baselines(claims_run):
    _, out = claims_run
    doc = json.loads((out / "claims.json").read_text())
    for cid, c in doc["claims"].items():
        for config, e in zip(doc["configurations"], c["per_configuration"]):
            runs = config["studies"][c["study"]].get("runs", {})
            baselines = [runs[k]["health"]["healthy"] for k in c["controllers"] if k in runs and k != "estimated_force"]
            if e["outcome"] in ("holds", "ties", "fails"):
                assert all(baselines), (cid, e)
                assert e["proposed_healthy"] == runs["estimated_force"]["health"]["healthy"], (cid, e)
            if e["outcome"] == "unhealthy":
                assert not all(baselines) and e["unhealthy"]
            if e["outcome"] == "marginal":
                assert all(baselines) and e["marginal"] and all(runs[k]["health"]["marginal"] for k in e["marginal"])
            if e["outcome"] == "holds":
                assert e["margin"] > 0


def test_with_gains_selects_a_set_for_every_position_controller():
    """`smarobot claims --gains SET`: each controller with free gains runs SET; 'default' leaves the
    study as written; an unknown set is one ClaimsError."""
    from smarobot.study.claims import ClaimsError
    from smarobot.study.claims_study import with_gains
    from smarobot.study.overrides import read_data

    data = read_data(Path(__file__).resolve().parents[2] / "scenarios" / "fig09_step_stiffness.toml")
    tuned = with_gains(data, "tuned")
    assert {n: t.get("gains") for n, t in tuned["controller"].items()} == {"estimated_force": "tuned", "tde": "tuned"}
    assert "gains" not in str(data.get("controller", {}))           # the study's own data is not touched
    assert with_gains(data, "default") is data
    with pytest.raises(ClaimsError, match="--gains 'best': expected one of default, printed, tuned"):
        with_gains(data, "best")
