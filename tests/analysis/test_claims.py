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

from smarobot.analysis import claims as C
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
    h = C.health(run(settled))
    assert h["healthy"], h["reasons"]
    assert [w["window"] for w in h["windows"]] == [[10.0, 200.0]]    # the rest before the step is not judged


def test_a_limit_cycle_is_caught():
    h = C.health(run(lambda t: settled(t) + 5.0 * np.sin(2 * np.pi * t / 8.0) * (t > 10)))
    assert not h["healthy"]
    assert not h["checks"]["no_limit_cycle"] and not h["checks"]["settles"] and h["checks"]["bounded"]
    assert any("oscillates, 10 mm peak to peak" in r for r in h["reasons"]), h["reasons"]


def test_a_steady_offset_does_not_settle_but_is_no_limit_cycle():
    h = C.health(run(lambda t: settled(t) + 3.0 * (t > 10)))
    assert h["checks"] == {"finite": True, "bounded": True, "settles": False, "no_limit_cycle": True,
                           "not_pinned": True}


def test_a_command_pinned_at_its_limit():
    h = C.health(run(settled, u_of_t=lambda t: np.where(t > 150, 6.0, 3.0)))
    assert not h["checks"]["not_pinned"] and h["checks"]["settles"]
    assert "V_sma2 at a limit (0 or 6) 100% of the tail" in h["reasons"][0]
    # PWM commands are judged against 0-255: 6 counts is not a limit
    assert C.health(run(settled, u_of_t=lambda t: np.where(t > 150, 6.0, 3.0), command="PWM_sma2"))["healthy"]
    assert not C.health(run(settled, u_of_t=lambda t: np.where(t > 150, 255.0, 3.0), command="PWM_sma2"))["healthy"]


def test_a_run_that_is_not_finite():
    h = C.health(run(lambda t: np.where(t > 100, np.nan, 0.0)))
    assert not h["healthy"] and not h["checks"]["finite"]


def test_a_fall_after_a_stiffness_change_is_unbounded_even_if_it_recovers():
    """The tip dropping to rest (-40 mm) during a 20 s pulse is no win for the other controller."""
    def e(t):
        return settled(t) + np.where((t > 105) & (t < 125), -38.0, 0.0)
    pulse = lambda t: np.where((t >= 100) & (t < 120), 1.2, 0.0)          # noqa: E731
    h = C.health(run(e, i_sma3=pulse, duration=220.0))
    assert not h["checks"]["bounded"]
    assert any("after the stiffness change" in r for r in h["reasons"])
    assert C.health(run(settled, i_sma3=pulse, duration=220.0))["healthy"]


def test_tracking_a_sine_with_a_lagging_error_is_healthy_but_a_fast_oscillation_is_not():
    ref = lambda t: 45 + 15 * np.sin(2 * np.pi * t / 120)                 # noqa: E731
    lag = lambda t: -3.0 * np.cos(2 * np.pi * t / 120)                    # noqa: E731
    good = C.health(run(lag, ref_of_t=ref, duration=300.0))
    assert good["healthy"], good["reasons"]
    assert good["windows"][0]["kind"] == "track"
    bad = C.health(run(lambda t: lag(t) + 3.0 * np.sin(2 * np.pi * t / 6), ref_of_t=ref, duration=300.0))
    assert not bad["checks"]["no_limit_cycle"] and bad["checks"]["bounded"]


def test_assert_healthy_fails_loudly_naming_the_controller():
    with pytest.raises(AssertionError, match=r"tde is not healthy: settles: 10-200 s"):
        C.assert_healthy(run(lambda t: settled(t) + 3.0 * (t > 10), controller="tde"))
    assert C.assert_healthy(run(settled))["healthy"]


# -- claims: outcomes and margins -------------------------------------------------------------------

def summaries(ef, tde, pi=None, healthy=("estimated_force", "tde", "pi")):
    out = {}
    for c, v in (("estimated_force", ef), ("tde", tde), ("pi", pi)):
        if v is not None:
            out[c] = {"metrics": v, "health": {"healthy": c in healthy}}
    return {"runs": out}


FIG07 = next(c for c in C.CLAIMS if c.id == "fig07.rms")
FIG09 = next(c for c in C.CLAIMS if c.id == "fig09.pulses")


def test_a_claim_holds_with_its_smallest_margin():
    r = C.evaluate(FIG07, summaries({"e_RMS 50-320 s": 3.0}, {"e_RMS 50-320 s": 3.5}, {"e_RMS 50-320 s": 10.0}))
    assert r["outcome"] == "holds" and r["margin"] == pytest.approx(0.5)
    assert [lab for lab, _ in r["comparisons"]] == ["e_RMS: TDE - proposed", "e_RMS: PI - TDE"]


def test_a_claim_fails_where_one_ordering_does_not_hold():
    r = C.evaluate(FIG07, summaries({"e_RMS 50-320 s": 3.0}, {"e_RMS 50-320 s": 12.0}, {"e_RMS 50-320 s": 10.0}))
    assert r["outcome"] == "fails" and r["margin"] == pytest.approx(-2.0)


def test_an_unhealthy_baseline_is_never_a_win():
    r = C.evaluate(FIG07, summaries({"e_RMS 50-320 s": 3.0}, {"e_RMS 50-320 s": 30.0}, {"e_RMS 50-320 s": 40.0},
                                    healthy=("estimated_force", "pi")))
    assert r["outcome"] == "unhealthy" and r["unhealthy"] == ["tde"]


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


def test_a_study_that_raised_is_an_error_outcome():
    assert C.evaluate(FIG07, {"error": "FmuError: boom"})["outcome"] == "error"


def test_force_tracking_is_relative_to_the_force():
    t = DT * np.arange(2001)
    f = 1.0 + 0.0 * t
    res = Result(t, {"F_d": f, "F_d_est": f * 1.1}, {})
    assert C.force_tracking(res, (10, 100)) == pytest.approx(0.1)


# -- the unknowns ---------------------------------------------------------------------------------

def test_draws_are_reproducible_and_a_prefix_of_larger_samples():
    assert C.draw(5, 3) == C.draw(5, 3) and C.draw(2, 3) == C.draw(5, 3)[:2] and C.draw(5, 3) != C.draw(5, 4)
    for config in C.draw(50, 0):
        assert 30 <= config["step height"] <= 60 and config["ADC resolution"] in (10, 11, 12, 13, 14)
        assert 0 <= config["sensor noise"] <= 2e-3 and config["sample time"] in (0.02, 0.025, 0.04, 0.05, 0.08, 0.1)


def test_every_sample_time_divides_every_study():
    for s in C.STUDIES.values():
        for dt in next(u for u in C.UNKNOWNS if u.name == "sample time").choices:
            assert abs(s.duration / dt - round(s.duration / dt)) < 1e-6, (s.name, dt)


def test_unknowns_become_overrides_of_each_study():
    config = {"square high level": 55.0, "square low level": 28.0, "sine offset": 42.0, "sine amplitude": 12.0,
              "SMA-2 A_s shift": 1.5, "estimator convection factor": 1.1, "sample time": 0.1, "step height": 33.0}
    nominal = {"plant.parameters.tendon_phase.A_s": 68.0, "controller.estimator.stiffness_heat.a1": 280.0,
               "controller.estimator.stiffness_heat.a3": 250.0, "controller.estimator.stiffness_heat.a4": 260.0}
    square = {"reference": {"kind": "square", "segments": [[10, 80, 60], [80, 150, 30], [150, 220, 60]]}}
    o = C.overrides(square, config, nominal)
    assert o["reference.segments[0][2]"] == 55.0 and o["reference.segments[1][2]"] == 28.0
    assert o["reference.segments[2][2]"] == 55.0 and o["dt"] == 0.1
    assert o["plant.parameters.tendon_phase.A_s"] == pytest.approx(69.5)
    assert o["controller.estimator.stiffness_heat.a3"] == pytest.approx(275.0)
    expr = {"reference": {"kind": "expr", "expr": "45 + 15*sin(0.01*pi*(t - 10))"}}
    assert C.overrides(expr, config, nominal)["reference.expr"] == "42 + 12*sin(0.01*pi*(t - 10))"
    assert C.overrides({"reference": {"kind": "step"}}, config, nominal)["reference.value"] == 33.0


def test_an_unknown_without_its_variable_is_an_error():
    u = C.Unknown("bogus", "K", -1, 1, mode="offset", targets=("plant.parameters.no_such.thing",))
    with pytest.raises(C.ClaimsError, match="unknown 'bogus': the SoftRobot FMU has no variable 'no_such.thing'"):
        C.nominal_values((u,))


# -- end to end -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def claims_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("claims")
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "claims", "--samples", "2", "--seed", "1",
                        "--workers", "2", "--quiet", "-o", str(out), "--scenarios-dir", str(ROOT / "scenarios")],
                       capture_output=True, text=True, cwd=ROOT)
    return p, out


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
        assert f"| {cid} | {c['figure']} |" in md and f"{k['holds']}/2" in md


def test_claims_count_only_configurations_with_healthy_baselines(claims_run):
    _, out = claims_run
    doc = json.loads((out / "claims.json").read_text())
    for cid, c in doc["claims"].items():
        for config, e in zip(doc["configurations"], c["per_configuration"]):
            runs = config["studies"][c["study"]].get("runs", {})
            baselines = [runs[k]["health"]["healthy"] for k in c["controllers"] if k in runs and k != "estimated_force"]
            if e["outcome"] in ("holds", "fails"):
                assert all(baselines), (cid, e)
                assert e["proposed_healthy"] == runs["estimated_force"]["health"]["healthy"], (cid, e)
            if e["outcome"] == "unhealthy":
                assert not all(baselines) and e["unhealthy"]
            if e["outcome"] == "holds":
                assert e["margin"] > 0
