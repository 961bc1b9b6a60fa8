"""The paper's claims about its controllers, evaluated over a sample of what the paper does not
give (docs/claims.md): the health of every run first, then each claim's orderings and margins,
then a report (Markdown, PNG, strict JSON: study/report.py). The unknowns are study/unknowns.py's,
the run on Dask study/claims_study.py's.

Health (`health`, `assert_healthy`: study/health.py) is judged from a run's recorded signals
alone, on the plant's true position x. Every metric a claim reads is on x too (cosim/metrics.py).

Each comparison is judged against its tie band (cosim/metrics.py tie_bands: one ADC step of the
flex-sensor reading where the metric is read, at least 0.1 mm): a margin above the band holds,
below minus the band fails, inside it is a tie. A settling-time comparison holds (fails) where
its ordering is the same at the stated tolerance and at that tolerance -+ the band, the same for
both controllers; else it is a tie. A claim fails where any of its comparisons fails, is a tie
where none fails and one ties, and holds where all hold.

A claim is counted in a configuration only where every baseline it compares (TDE, PI) is healthy
and not marginal there; a configuration with an unhealthy (or marginal) baseline is reported as
such, never as a win. The
proposed controller's own health does not gate a claim: its hunting or drift is in its metrics,
and excluding the configurations where it is unhealthy would hide exactly its failures. Each
counted outcome records whether the proposed controller was healthy, and the report says how
many held or failed with it unhealthy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from smarobot.cosim.metrics import TIE_FLOOR
from smarobot.models.errors import SmarobotError
from smarobot.models.stiffness import N_WIRES, BendingStiffness, StiffnessWires

from .health import HealthCriteria, health

PROPOSED, TDE, PI = "estimated_force", "tde", "pi"


class ClaimsError(SmarobotError, ValueError):
    """A claims study that cannot run (a missing scenario, an unknown whose variable does not exist)."""


def summarise(sc, runs, force_window: tuple | None = None, criteria: HealthCriteria = HealthCriteria()) -> dict:
    """What a claims or sweep task sends back per controller (no time series): its metrics, its
    health and, where the run estimates the bending force, the relative RMS of F_d_est - F_d."""
    out = {}
    for r in runs:
        s = {"metrics": r.metrics, "ties": getattr(r, "ties", None) or {}, "health": health(r, criteria)}
        if force_window is not None and {"F_d_est", "F_d"} <= set(r.result.signals):
            s["force_rel_rms"] = force_tracking(r.result, force_window)
        out[r.controller] = s
    return out


def force_tracking(result, window: tuple) -> float:
    """RMS(F_d_est - F_d) / RMS(F_d) over the window: how closely the estimated bending force
    follows the plant's (the load cell of Fig. 2(a))."""
    t = result.time
    m = (t >= window[0]) & (t < window[1])
    f = result["F_d"][m]
    ref = float(np.sqrt(np.mean(f ** 2)))
    return float(np.sqrt(np.mean((result["F_d_est"][m] - f) ** 2)) / ref) if ref > 0 else math.inf


# -- the studies (scenarios the claims run) and the claims --------------------------------------

@dataclass(frozen=True)
class Study:
    """A paper scenario as the claims run it: cut to `duration` (only the windows the claims
    read) with the claims' own metrics."""
    name: str
    scenario: str                  # file stem in the scenarios folder
    duration: float                # s, the cut
    metrics: tuple                 # ({kind, window, name[, tolerance]}, ...)
    force_window: tuple | None = None


SETTLING_BAND = 2.0                # mm, = HealthCriteria.band: a 10-bit reading can settle

STUDIES = {s.name: s for s in (
    Study("fig07", "fig07_square", 360.0, (          # cut at the step at 360 s: the 290-360 s window whole
        {"kind": "rms_error", "window": [50, 320], "name": "e_RMS 50-320 s"},
        {"kind": "settling_time", "window": [80, 150], "name": "settling after 80 s", "tolerance": SETTLING_BAND})),
    Study("fig08", "fig08_sine", 280.0, (
        {"kind": "max_min_error", "window": [50, 280], "name": "max/min error 50-280 s"},)),
    Study("fig09", "fig09_step_stiffness", 460.0, (
        {"kind": "settling_time", "window": [10, 100], "name": "settling after the step", "tolerance": SETTLING_BAND},
        {"kind": "max_min_error", "window": [100, 220], "name": "max/min error, 1.2 A pulse"},
        {"kind": "max_min_error", "window": [220, 340], "name": "max/min error, 0.8 A pulse"},
        {"kind": "max_min_error", "window": [340, 460], "name": "max/min error, 0.6 A pulse"}), (60.0, 460.0)),
    Study("fig10", "fig10_sine_stiffness", 460.0, (
        {"kind": "max_min_error", "window": [100, 220], "name": "max/min error 100-220 s"},
        {"kind": "max_min_error", "window": [220, 340], "name": "max/min error 220-340 s"},
        {"kind": "max_min_error", "window": [340, 460], "name": "max/min error 340-460 s"}), (60.0, 460.0)),
    Study("fig13", "fig13_14_closed_loop_step", 350.0, (
        {"kind": "stiffness_error", "window": [30, 350], "name": "stiffness RMS error"},
        {"kind": "rms_error", "window": [80, 350], "name": "e_RMS 80-350 s"})),
    Study("fig15", "fig15_16_closed_loop_sine", 350.0, (
        {"kind": "stiffness_error", "window": [30, 350], "name": "stiffness RMS error"},
        {"kind": "rms_error", "window": [80, 350], "name": "e_RMS 80-350 s"})),
)}

FORCE_TOLERANCE = 0.2              # RMS(F_d_est - F_d) / RMS(F_d) at most 20 %: "accurately represents"
STIFFNESS_TOLERANCE = 0.1          # stiffness RMS error at most 10 % of the reachable S_b range


def reachable_span() -> float:
    """The reachable S_b range E1 I1 + 4 E_{M..A} I3 in 1e-6 N m^2 (Eqs 8-10 with Table 1)."""
    i3 = BendingStiffness.params["I3"].value
    return N_WIRES * (StiffnessWires.params["E_A"].value - StiffnessWires.params["E_M"].value) * i3 * 1e6


def _peak(v) -> float:
    return max(abs(v[0]), abs(v[1]))


@dataclass(frozen=True)
class Claim:
    """One claim of the paper: `compare(summaries)` gives [(comparison, margin, verdict)], the margin
    in `unit` and positive where the comparison goes the paper's way, the verdict "holds", "tie" or
    "fails" (module docstring); the claim holds where every comparison holds (and every baseline in
    `controllers` is healthy)."""
    id: str
    figure: str
    statement: str
    study: str
    controllers: tuple
    unit: str
    compare: object = field(repr=False, compare=False)


def judge(margin: float, band: float) -> str:
    """A margin against its tie band: "holds" above it, "fails" below minus it, else "tie"; NaN
    (both settling times "never": inf - inf) is a tie, neither settles first."""
    if math.isnan(margin):
        return "tie"
    return "holds" if margin > band else "fails" if margin < -band else "tie"


def _settling_verdict(s, lesser, greater, metric, margin) -> str:
    """The ordering at the stated tolerance and at tolerance -+ the band (the same for both: the
    reading cannot tell those bands apart): "holds" if the lesser settles first at each, "fails" if
    it settles last at each, else "tie". A band at which neither settles says nothing and is left
    out (a tie if that leaves none)."""
    ties = [s[c].get("ties", {}).get(metric) for c in (lesser, greater)]
    if not all(isinstance(t, dict) for t in ties):
        return judge(margin, 0.0)
    at = [s[c]["metrics"][metric] for c in (lesser, greater)]
    signs = set()
    for ts_l, ts_g in ((ties[0]["late"], ties[1]["late"]), tuple(at), (ties[0]["early"], ties[1]["early"])):
        if math.isinf(ts_l) and math.isinf(ts_g):
            continue
        signs.add("holds" if ts_l < ts_g else "fails" if ts_l > ts_g else "tie")
    return signs.pop() if len(signs) == 1 else "tie"


def _ordering(metric, lesser, greater, part=None, label=""):
    """Compare one metric between two controllers: margin = greater's - lesser's, judged against the
    larger of their tie bands for the part compared (TIE_FLOOR where a run records none)."""
    def value(s, c):
        v = s[c]["metrics"][metric]
        if part == "max":
            return v[0]
        if part == "min":
            return abs(v[1])
        if part == "peak":
            return _peak(v)
        return v

    def band(s, c):
        t = s[c].get("ties", {}).get(metric)
        if t is None:
            return TIE_FLOOR
        if part in ("max", "min"):
            return t[0 if part == "max" else 1]
        if part == "peak":          # the band where the controller's largest |error| is
            v = s[c]["metrics"][metric]
            return t[0 if abs(v[0]) >= abs(v[1]) else 1]
        return t

    def compare(s):
        margin = value(s, greater) - value(s, lesser)
        if metric_kind(s, lesser, metric) == "settling":
            verdict = _settling_verdict(s, lesser, greater, metric, margin)
        else:
            verdict = judge(margin, max(band(s, lesser), band(s, greater)))
        return [(label or f"{greater} - {lesser}", margin, verdict)]
    return compare


def metric_kind(s, controller, metric) -> str:
    """"settling" for a settling-time metric (its tie record is a dict; without one, by its name)."""
    t = s[controller].get("ties", {}).get(metric)
    return "settling" if isinstance(t, dict) or (t is None and "settling" in metric) else "position"


def _all(*comparisons):
    def compare(s):
        return [c for f in comparisons for c in f(s)]
    return compare


def _windows_smaller(windows):
    return _all(*[_ordering(w, PROPOSED, TDE, part, f"{'max' if part == 'max' else '|min|'} error {w}: TDE - proposed")
                  for w in windows for part in ("max", "min")])


def _below(key, tolerance, label, controller=PROPOSED, metric=True):
    """A threshold of ours (force, stiffness): no tie band, a margin > 0 holds."""
    def compare(s):
        v = s[controller]["metrics"][key] if metric else s[controller][key]
        tol = tolerance() if callable(tolerance) else tolerance
        return [(label, tol - v, "holds" if tol - v > 0 else "fails")]
    return compare


CLAIMS = (
    Claim("fig07.rms", "Fig. 7", "e_RMS over 50-320 s: proposed < TDE < PI", "fig07", (PROPOSED, TDE, PI), "mm",
          _all(_ordering("e_RMS 50-320 s", PROPOSED, TDE, label="e_RMS: TDE - proposed"),
               _ordering("e_RMS 50-320 s", TDE, PI, label="e_RMS: PI - TDE"))),
    Claim("fig07.settling", "Fig. 7", "after the step down at 80 s the proposed method settles before TDE", "fig07",
          (PROPOSED, TDE), "s", _ordering("settling after 80 s", PROPOSED, TDE, label="settling: TDE - proposed")),
    Claim("fig08.peak", "Fig. 8", "1/120 Hz sine, 50-280 s: the proposed method has the smallest largest error",
          "fig08", (PROPOSED, TDE, PI), "mm",
          _all(_ordering("max/min error 50-280 s", PROPOSED, TDE, "peak", "largest |error|: TDE - proposed"),
               _ordering("max/min error 50-280 s", PROPOSED, PI, "peak", "largest |error|: PI - proposed"))),
    Claim("fig09.settling", "Fig. 9", "after the step at 10 s the proposed method settles before TDE", "fig09",
          (PROPOSED, TDE), "s", _ordering("settling after the step", PROPOSED, TDE, label="settling: TDE - proposed")),
    Claim("fig09.pulses", "Fig. 9, Table 4", "after each stiffness pulse (1.2, 0.8, 0.6 A) the proposed method's "
          "max and min errors are smaller than TDE's", "fig09", (PROPOSED, TDE), "mm",
          _windows_smaller(["max/min error, 1.2 A pulse", "max/min error, 0.8 A pulse",
                            "max/min error, 0.6 A pulse"])),
    Claim("fig10.windows", "Fig. 10, Table 4", "sine with 1.2 A pulses: in each window the proposed method's max and "
          "min errors are smaller than TDE's", "fig10", (PROPOSED, TDE), "mm",
          _windows_smaller(["max/min error 100-220 s", "max/min error 220-340 s", "max/min error 340-460 s"])),
    Claim("fig09.force", "Fig. 9(b)", "the estimated F_d follows the measured F_d (relative RMS error <= 20 %)",
          "fig09", (PROPOSED,), "1",
          _below("force_rel_rms", FORCE_TOLERANCE, "0.2 - RMS(F_d_est - F_d)/RMS(F_d)", metric=False)),
    Claim("fig10.force", "Fig. 10(b)", "the estimated F_d follows the measured F_d (relative RMS error <= 20 %)",
          "fig10", (PROPOSED,), "1",
          _below("force_rel_rms", FORCE_TOLERANCE, "0.2 - RMS(F_d_est - F_d)/RMS(F_d)", metric=False)),
    Claim("fig13.stiffness", "Fig. 13", "closed-loop stiffness control tracks S_d where it is reachable (RMS error "
          "<= 10 % of the reachable range)", "fig13", (PROPOSED,), "1e-6 N m^2",
          _below("stiffness RMS error", lambda: STIFFNESS_TOLERANCE * reachable_span(),
                 "0.1 range - stiffness RMS error")),
    Claim("fig15.stiffness", "Fig. 15", "closed-loop stiffness control tracks S_d where it is reachable (RMS error "
          "<= 10 % of the reachable range)", "fig15", (PROPOSED,), "1e-6 N m^2",
          _below("stiffness RMS error", lambda: STIFFNESS_TOLERANCE * reachable_span(),
                 "0.1 range - stiffness RMS error")),
    Claim("fig14.rms", "Fig. 14", "with closed-loop stiffness control (step) the proposed method tracks more "
          "accurately than TDE (e_RMS 80-350 s)", "fig13", (PROPOSED, TDE), "mm",
          _ordering("e_RMS 80-350 s", PROPOSED, TDE, label="e_RMS: TDE - proposed")),
    Claim("fig16.rms", "Fig. 16", "with closed-loop stiffness control (sine) the proposed method oscillates less "
          "than TDE (read as e_RMS 80-350 s)", "fig15", (PROPOSED, TDE), "mm",
          _ordering("e_RMS 80-350 s", PROPOSED, TDE, label="e_RMS: TDE - proposed")),
)


OUTCOMES = ("holds", "ties", "fails", "unhealthy", "marginal", "error")
COUNTED = ("holds", "ties", "fails")          # where every compared baseline is healthy


def evaluate(claim: Claim, result: dict) -> dict:
    """A claim in one configuration: {"outcome": holds|ties|fails|unhealthy|marginal|error, "margin" (the
    smallest; NaN margins, both "never", left out), "comparisons": [(label, margin, verdict)],
    "unhealthy": [the unhealthy baselines], "proposed_healthy": bool | None} from the study's task
    result; "unhealthy" (not counted) only for an unhealthy baseline, "marginal" (not counted) for a
    healthy baseline with a hunting score or lag within the margin under its limit (study/health.py)."""
    if "error" in result:
        return {"outcome": "error", "margin": None, "comparisons": [], "unhealthy": [], "proposed_healthy": None,
                "error": result["error"]}
    runs = result["runs"]
    missing = [c for c in claim.controllers if c not in runs]
    if missing:
        return {"outcome": "error", "margin": None, "comparisons": [], "unhealthy": [], "proposed_healthy": None,
                "error": f"the study ran no {', '.join(missing)}"}
    sick = [c for c in claim.controllers if c != PROPOSED and not runs[c]["health"]["healthy"]]
    marginal = [c for c in claim.controllers if c != PROPOSED and c not in sick and runs[c]["health"].get("marginal")]
    proposed = bool(runs[PROPOSED]["health"]["healthy"]) if PROPOSED in claim.controllers else None
    comparisons = [(label, float(m), verdict) for label, m, verdict in claim.compare(runs)]
    margin = min((m for _, m, _ in comparisons if not math.isnan(m)), default=math.nan)
    verdicts = {v for _, _, v in comparisons}
    if sick:
        outcome = "unhealthy"
    elif marginal:
        outcome = "marginal"
    else:
        outcome = "fails" if "fails" in verdicts else "ties" if "tie" in verdicts else "holds"
    return {"outcome": outcome, "margin": margin, "comparisons": comparisons, "unhealthy": sick,
            "marginal": marginal, "proposed_healthy": proposed}
