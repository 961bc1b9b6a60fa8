"""The paper's claims about its controllers, evaluated over a sample of what the paper does not
give (docs/claims.md): the health of every run first, then each claim's orderings and margins,
then a report (Markdown, PNG, strict JSON).

Health (`health`, `assert_healthy`) is judged from a run's recorded signals alone, on the
plant's position x where the run records it (else x_meas; `position`). The run is
cut into windows at every jump of x_ref and of i_sma3 (the open-loop stiffness command): "hold"
where x_ref and S_d are constant, "track" where either moves. Each window of at least
`min_window` seconds is judged on its last `tail` fraction:

  finite          every sample of x and of the command is finite
  bounded         |x - x_d| <= bound in the tail, and over the whole of a window begun by
                  a stiffness change (no reference transient there)       (stable)
  settles         hold: |x - x_d| <= band over the whole tail             (settling time finite)
  no_limit_cycle  hold: not (peak-to-peak > 2 band with >= 3 crossings of +-osc_band);
                  track: crossings of +-osc_band by the error minus its `detrend` moving
                  mean at most twice those of x_ref and S_d, plus 4
  not_pinned      the command at V_min/V_max (PWM 0/255) in at most `pinned` of the tail

A claim is counted in a configuration only where every baseline it compares (TDE, PI) is healthy
there; a configuration with an unhealthy baseline is reported as such, never as a win. The
proposed controller's own health does not gate a claim: its hunting or drift is in its metrics,
and excluding the configurations where it is unhealthy would hide exactly its failures. Each
counted outcome records whether the proposed controller was healthy, and the report says how
many held or failed with it unhealthy.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smarobot.models.errors import SmarobotError

PROPOSED, TDE, PI = "estimated_force", "tde", "pi"


class ClaimsError(SmarobotError, ValueError):
    """A claims study that cannot run (a missing scenario, an unknown whose variable does not exist)."""


# -- health -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class HealthCriteria:
    band: float = 2.0          # mm: settled (twice a 10-bit ADC step at mid-range, about 1 mm)
    bound: float = 25.0        # mm: bounded error (the paper's largest is 14 mm; a tip dropped to rest is 50)
    tail: float = 0.25         # the judged last fraction of each window
    min_window: float = 30.0   # s: shorter windows (the 20 s stiffness pulses) are not judged
    osc_band: float = 1.5      # mm: hysteresis of a crossing
    pinned: float = 0.05       # largest fraction of the tail at a command limit
    jump: float = 0.5          # mm: a reference change by more than this in one sample starts a window
    detrend: float = 10.0      # s: tracking windows count crossings of the error minus its moving mean
    limits: tuple = ()         # (lo, hi) of the command; default V 0-6 or PWM 0-255


CHECKS = ("finite", "bounded", "settles", "no_limit_cycle", "not_pinned")


def _crossings(e: np.ndarray, h: float) -> int:
    """Sign changes of e counted with hysteresis: e must go from above +h to below -h or back."""
    above, below = e > h, e < -h
    state = np.where(above, 1, np.where(below, -1, 0))
    s = state[state != 0]
    return int(np.count_nonzero(s[1:] != s[:-1])) if len(s) > 1 else 0


def position(result) -> np.ndarray:
    """The position health judges: the plant's x where the run records it, else x_meas. The loop's
    health is the robot's motion; the sensor's quantisation and noise (about 1 mm per 12-bit ADC
    step at 30 mm) are in x_meas whatever the controller does, and would fail a settled loop."""
    return result["x"] if "x" in result.signals else result["x_meas"]


def command(result) -> tuple:
    """(signal name, samples) of the position controller's output: V_sma2, else PWM_sma2."""
    for name in ("V_sma2", "PWM_sma2"):
        if name in result.signals:
            return name, result[name]
    raise KeyError("the run records neither V_sma2 nor PWM_sma2")


def windows(result, criteria: HealthCriteria = HealthCriteria()) -> list:
    """[(a, b, kind, cause)], sample index ranges: the run cut at every jump of x_ref and of
    i_sma3 (the open-loop stiffness command); kind "hold" where x_ref and S_d (if recorded) are
    constant, else "track"; cause "start", "reference" or "stiffness", what began the window.
    The part before the reference first jumps (the robot at rest) is dropped."""
    r = result["x_ref"]
    ref_cuts = set((np.flatnonzero(np.abs(np.diff(r)) > criteria.jump) + 1).tolist())
    first_jump = min(ref_cuts) if ref_cuts else None
    cuts = set(ref_cuts)
    if "i_sma3" in result.signals:
        cuts |= set((np.flatnonzero(np.abs(np.diff(result["i_sma3"])) > 1e-6) + 1).tolist())
    edges = sorted(cuts | {0, len(r)})
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        if first_jump is not None and b <= first_jump:
            continue
        moving = [s for s in ("x_ref", "S_d") if s in result.signals and not _constant(result[s][a:b])]
        cause = "start" if a == 0 else "reference" if a in ref_cuts else "stiffness"
        out.append((a, b, "track" if moving else "hold", cause))
    return out


def _constant(x: np.ndarray) -> bool:
    return bool(np.ptp(x) <= 1e-9 * max(1.0, float(np.max(np.abs(x)))))


def _moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving mean over n samples, averaging only the samples that exist at the ends."""
    k = np.ones(n)
    return np.convolve(x, k, mode="same") / np.convolve(np.ones_like(x), k, mode="same")


def _cycles(x: np.ndarray) -> int:
    """Crossings of a driving signal (reference, S_d) about its mid-range, with a hysteresis of a
    tenth of its half range."""
    half = 0.5 * float(np.ptp(x))
    return _crossings(x - (x.max() - half), 0.1 * half) if half > 0 else 0


def health(run, criteria: HealthCriteria = HealthCriteria()) -> dict:
    """{"healthy", "checks": {check: bool}, "reasons": [...], "windows": [...]} of a Run (or a
    Result); each reason names the check, the window and the value that failed it."""
    result = getattr(run, "result", run)
    t = result.time
    e = position(result) - result["x_ref"]
    name, u = command(result)
    lo, hi = criteria.limits or ((0.0, 255.0) if name == "PWM_sma2" else (0.0, 6.0))
    checks = {c: True for c in CHECKS}
    reasons = []

    def fail(check, text):
        checks[check] = False
        reasons.append(f"{check}: {text}")

    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(u))):
        fail("finite", "x or the command is not finite")
        return {"healthy": False, "checks": checks, "reasons": reasons, "windows": []}
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    judged = []
    for a, b, kind, cause in windows(result, criteria):
        t0, t1 = float(t[a]), float(t[b]) if b < len(t) else float(t[-1])
        w = f"{t0:g}-{t1:g} s"
        if cause == "stiffness":      # no reference transient: the whole window is bounded
            worst = float(np.max(np.abs(e[a:b])))
            if worst > criteria.bound:
                fail("bounded", f"{w}: |x - x_d| reaches {worst:.3g} mm after the stiffness change "
                                f"(bound {criteria.bound:g})")
        if t1 - t0 < criteria.min_window:
            continue
        c = max(a, b - int(math.ceil(criteria.tail * (b - a))))
        if b - c < 3:
            continue
        et, ut = e[c:b], u[c:b]
        at_limit = (np.abs(ut - lo) <= 1e-6 * (hi - lo)) | (np.abs(ut - hi) <= 1e-6 * (hi - lo))
        info = {"window": [t0, t1], "kind": kind, "tail_from": float(t[c]),
                "max_abs_error": float(np.max(np.abs(et))), "peak_to_peak": float(np.ptp(et)),
                "crossings": _crossings(et, criteria.osc_band), "at_limit": float(np.mean(at_limit))}
        if info["max_abs_error"] > criteria.bound:
            fail("bounded", f"{w}: |x - x_d| reaches {info['max_abs_error']:.3g} mm in the tail "
                            f"(bound {criteria.bound:g})")
        if kind == "hold":
            if info["max_abs_error"] > criteria.band:
                fail("settles", f"{w}: |x - x_d| reaches {info['max_abs_error']:.3g} mm in the tail "
                                f"(band {criteria.band:g})")
            if info["peak_to_peak"] > 2 * criteria.band and info["crossings"] >= 3:
                fail("no_limit_cycle", f"{w}: x - x_d oscillates, {info['peak_to_peak']:.3g} mm peak to peak, "
                                       f"{info['crossings']} crossings in the tail")
        else:       # a moving reference or S_d drives the error: allow twice their crossings
            n = min(b - a, max(1, int(round(criteria.detrend / dt))))
            fast = (e[a:b] - _moving_mean(e[a:b], n))[c - a:]
            info["crossings"] = _crossings(fast, criteria.osc_band)
            driven = sum(_cycles(result[s][c:b]) for s in ("x_ref", "S_d") if s in result.signals)
            allowed = 2 * driven + 4
            info["crossings_allowed"] = allowed
            if info["crossings"] > allowed:
                fail("no_limit_cycle", f"{w}: x - x_d crosses +-{criteria.osc_band:g} mm about its "
                                       f"{criteria.detrend:g} s mean {info['crossings']} times in the tail "
                                       f"(x_ref and S_d allow {allowed})")
        if info["at_limit"] > criteria.pinned:
            fail("not_pinned", f"{w}: {name} at a limit ({lo:g} or {hi:g}) {100 * info['at_limit']:.0f}% of the "
                               f"tail (at most {100 * criteria.pinned:g}%)")
        judged.append(info)
    if not judged:
        fail("settles", f"no window of at least {criteria.min_window:g} s to judge")
    return {"healthy": all(checks.values()), "checks": checks, "reasons": reasons, "windows": judged}


def assert_healthy(run, criteria: HealthCriteria = HealthCriteria()) -> dict:
    """Fail loudly (AssertionError naming the controller and every failed check) unless the run
    is healthy; return its health otherwise. Call it before asserting any ordering."""
    h = health(run, criteria)
    if not h["healthy"]:
        who = getattr(run, "controller", "the run")
        raise AssertionError(f"{who} is not healthy: " + "; ".join(h["reasons"]))
    return h


def summarise(sc, runs, force_window: tuple | None = None, criteria: HealthCriteria = HealthCriteria()) -> dict:
    """What a claims or sweep task sends back per controller (no time series): its metrics, its
    health and, where the run estimates the bending force, the relative RMS of F_d_est - F_d."""
    out = {}
    for r in runs:
        s = {"metrics": r.metrics, "health": health(r, criteria)}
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
    Study("fig07", "fig07_square", 320.0, (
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
    from smarobot.models.stiffness import N_WIRES, BendingStiffness, StiffnessWires
    i3 = BendingStiffness.params["I3"].value
    return N_WIRES * (StiffnessWires.params["E_A"].value - StiffnessWires.params["E_M"].value) * i3 * 1e6


def _peak(v) -> float:
    return max(abs(v[0]), abs(v[1]))


@dataclass(frozen=True)
class Claim:
    """One claim of the paper: `compare(summaries)` gives [(comparison, margin)] in `unit`; the
    claim holds where every margin is positive (and every controller in `controllers` healthy)."""

    id: str
    figure: str
    statement: str
    study: str
    controllers: tuple
    unit: str
    compare: object = field(repr=False, compare=False)


def _ordering(metric, lesser, greater, part=None, label=""):
    """Compare one metric between two controllers: margin = greater's - lesser's."""
    def value(s, c):
        v = s[c]["metrics"][metric]
        if part == "max":
            return v[0]
        if part == "min":
            return abs(v[1])
        if part == "peak":
            return _peak(v)
        return v

    def compare(s):
        return [(label or f"{greater} - {lesser}", value(s, greater) - value(s, lesser))]
    return compare


def _all(*comparisons):
    def compare(s):
        return [c for f in comparisons for c in f(s)]
    return compare


def _windows_smaller(windows):
    return _all(*[_ordering(w, PROPOSED, TDE, part, f"{'max' if part == 'max' else '|min|'} error {w}: TDE - proposed")
                  for w in windows for part in ("max", "min")])


def _below(key, tolerance, label, controller=PROPOSED, metric=True):
    def compare(s):
        v = s[controller]["metrics"][key] if metric else s[controller][key]
        tol = tolerance() if callable(tolerance) else tolerance
        return [(label, tol - v)]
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


def evaluate(claim: Claim, result: dict) -> dict:
    """A claim in one configuration: {"outcome": holds|fails|unhealthy|error, "margin", "comparisons",
    "unhealthy": [the unhealthy baselines], "proposed_healthy": bool | None} from the study's task
    result; "unhealthy" (not counted) only for an unhealthy baseline."""
    if "error" in result:
        return {"outcome": "error", "margin": None, "comparisons": [], "unhealthy": [], "proposed_healthy": None,
                "error": result["error"]}
    runs = result["runs"]
    missing = [c for c in claim.controllers if c not in runs]
    if missing:
        return {"outcome": "error", "margin": None, "comparisons": [], "unhealthy": [], "proposed_healthy": None,
                "error": f"the study ran no {', '.join(missing)}"}
    sick = [c for c in claim.controllers if c != PROPOSED and not runs[c]["health"]["healthy"]]
    proposed = bool(runs[PROPOSED]["health"]["healthy"]) if PROPOSED in claim.controllers else None
    comparisons = [(label, float(m)) for label, m in claim.compare(runs)]
    margin = min((m for _, m in comparisons), default=math.nan)
    if sick:
        outcome = "unhealthy"
    else:
        outcome = "holds" if all(m > 0 for _, m in comparisons) else "fails"
    return {"outcome": outcome, "margin": margin, "comparisons": comparisons, "unhealthy": sick,
            "proposed_healthy": proposed}


# -- the unknowns the paper does not give ----------------------------------------------------

@dataclass(frozen=True)
class Unknown:
    """A quantity the paper does not give, drawn per configuration: uniformly from [low, high] or
    among `choices`. `mode`: "set" the targets to the draw, "offset" them from their nominal
    (FMU start) value, "scale" their nominal value, or "reference" (the studies' reference levels)."""

    name: str
    unit: str
    low: float = 0.0
    high: float = 0.0
    choices: tuple = ()
    mode: str = "set"
    targets: tuple = ()
    why: str = ""

    @property
    def range_text(self) -> str:
        if self.choices:
            return ", ".join(f"{c:g}" for c in self.choices)
        return f"{self.low:g} to {self.high:g}"


_SMA2 = "Flexinol LT datasheet temperatures are given to +-3 K; M_s/M_f are calibrated (docs/model.md)"
UNKNOWNS = (
    Unknown("step height", "mm", 30.0, 60.0, mode="reference",
            why="Figs 9, 13: not given; the working range (x_max 69 mm) away from both ends"),
    Unknown("square high level", "mm", 50.0, 62.0, mode="reference", why="Fig. 7: not given"),
    Unknown("square low level", "mm", 25.0, 40.0, mode="reference", why="Fig. 7: not given"),
    Unknown("sine offset", "mm", 40.0, 48.0, mode="reference",
            why="Figs 8, 15: not given (Fig. 10's 45 mm is printed); offset + amplitude <= 64 mm"),
    Unknown("sine amplitude", "mm", 10.0, 16.0, mode="reference", why="Figs 8, 15: not given (Fig. 10's is 15 mm)"),
    Unknown("sensor noise", "V", 0.0, 2e-3, targets=("plant.parameters.flex.noise_std",),
            why="not given; up to 2 mV rms, about 0.4 mm of position at mid-range"),
    Unknown("ADC resolution", "bit", choices=(10, 11, 12, 13, 14), targets=("plant.parameters.flex.adc_bits",),
            why="the microcontroller's ADC is not named: 10 bits (Arduino) to 14"),
    Unknown("sample time", "s", choices=(0.02, 0.025, 0.04, 0.05, 0.08, 0.1), targets=("dt",),
            why="not given; each divides every study's duration and event time"),
    Unknown("ambient temperature", "degC", 18.0, 30.0, targets=("plant.parameters.ambient.T_amb",),
            why="Table 2 gives 25 degC for the model; a laboratory's range (the estimator keeps 25)"),
    Unknown("SMA-2 A_s shift", "K", -3.0, 3.0, mode="offset", targets=("plant.parameters.tendon_phase.A_s",),
            why=_SMA2),
    Unknown("SMA-2 A_f shift", "K", -3.0, 3.0, mode="offset", targets=("plant.parameters.tendon_phase.A_f",),
            why=_SMA2),
    Unknown("SMA-2 M_s shift", "K", -3.0, 3.0, mode="offset", targets=("plant.parameters.tendon_phase.M_s",),
            why=_SMA2),
    Unknown("SMA-2 M_f shift", "K", -3.0, 3.0, mode="offset", targets=("plant.parameters.tendon_phase.M_f",),
            why=_SMA2),
    Unknown("estimator convection factor", "1", 0.8, 1.2, mode="scale",
            targets=("controller.estimator.stiffness_heat.a1", "controller.estimator.stiffness_heat.a3",
                     "controller.estimator.stiffness_heat.a4"),
            why="the controller's SMA-3 model (Table 2 a1, a3, a4) against the plant's: +-20 %, a typical spread "
                "of free-convection correlations"),
    Unknown("estimator transformation shift", "K", -2.0, 2.0, mode="offset",
            targets=("controller.estimator.stiffness_phase.A_s", "controller.estimator.stiffness_phase.A_f",
                     "controller.estimator.stiffness_phase.M_s", "controller.estimator.stiffness_phase.M_f"),
            why="the controller's SMA-3 transformation temperatures against the plant's (Table 1), one common shift"),
    Unknown("noise seed", "1", 1.0, 2.0 ** 31 - 1, mode="seed", targets=("seed",),
            why="each configuration its own sensor-noise realisation"),
)


def draw(n: int, seed: int, unknowns: tuple = UNKNOWNS) -> list:
    """n configurations, drawn up front from numpy.random.default_rng(seed) in configuration order
    (the first k of a sample of n are the sample of k)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        config = {}
        for u in unknowns:
            if u.mode == "seed":
                config[u.name] = int(rng.integers(int(u.low), int(u.high)))
            elif u.choices:
                config[u.name] = u.choices[int(rng.integers(len(u.choices)))]
            else:
                config[u.name] = float(rng.uniform(u.low, u.high))
        out.append(config)
    return out


def nominal_values(unknowns: tuple = UNKNOWNS) -> dict:
    """The FMU start values the "offset" and "scale" unknowns move, by override name; an unknown
    whose variable the FMUs lack is an error naming it."""
    from fmpy import read_model_description
    from smarobot.cosim.cache import fmu_for

    starts = {}
    for prefix, fmu in (("plant.parameters.", "SoftRobot"), ("controller.estimator.", "StiffnessModel")):
        md = read_model_description(str(fmu_for(fmu, "smarobot claims")))
        starts[prefix] = ({v.name: v.start for v in md.modelVariables}, fmu)
    out = {}
    for u in unknowns:
        for target in u.targets:
            for prefix, (names, fmu) in starts.items():
                if target.startswith(prefix):
                    var = target[len(prefix):]
                    if var not in names:
                        raise ClaimsError(f"unknown {u.name!r}: the {fmu} FMU has no variable {var!r} "
                                          f"(the unknowns are listed in docs/claims.md)")
                    if u.mode in ("offset", "scale"):
                        out[target] = float(names[var])
    return out


_SINE_EXPR = re.compile(r"^\s*[-+0-9.eE]+\s*\+\s*[-+0-9.eE]+\s*\*\s*(sin\(.*\))\s*$")


def _reference_overrides(ref: dict, config: dict) -> dict:
    kind = ref.get("kind")
    if kind == "step" and "step height" in config:
        return {"reference.value": config["step height"]}
    if kind == "square" and "square high level" in config:
        levels = [s[2] for s in ref["segments"]]
        top = max(levels)
        return {f"reference.segments[{i}][2]": config["square high level" if lv == top else "square low level"]
                for i, lv in enumerate(levels)}
    if kind == "sine" and "sine offset" in config:
        o, a = config["sine offset"], config["sine amplitude"]
        out = {"reference.initial": o}
        for i in range(len(ref["segments"])):
            out[f"reference.segments[{i}][2]"], out[f"reference.segments[{i}][3]"] = o, a
        return out
    if kind == "expr" and "sine offset" in config:
        m = _SINE_EXPR.match(ref.get("expr", ""))
        if m:       # Fig. 10's printed 45 + 15 sin(...): its offset and amplitude as the sines'
            o, a = config["sine offset"], config["sine amplitude"]
            return {"reference.expr": f"{o:.6g} + {a:.6g}*{m.group(1)}", "reference.initial": o}
    return {}


def overrides(data: dict, config: dict, nominal: dict, unknowns: tuple = UNKNOWNS) -> dict:
    """The overrides of one configuration for one study (its scenario data)."""
    out = {}
    for u in unknowns:
        if u.name not in config:
            continue
        v = config[u.name]
        if u.mode == "reference":
            continue
        for target in u.targets:
            out[target] = nominal[target] + v if u.mode == "offset" else nominal[target] * v if u.mode == "scale" else v
    out.update(_reference_overrides(data.get("reference", {}), config))
    return out


def study_data(study: Study, scenarios_dir: Path) -> tuple:
    """(path, data, paper values by metric name) of a study: the scenario file cut to the study's
    duration with the study's metrics (the paper's values kept where kind and window match)."""
    from smarobot.cosim.sweep import read_data

    path = Path(scenarios_dir) / f"{study.scenario}.toml"
    if not path.is_file():
        raise ClaimsError(f"{path}: no such scenario file (study {study.name}; --scenarios-dir)")
    data = read_data(path)
    paper = {}
    for m in study.metrics:
        for fm in data.get("metrics", []):
            if fm.get("kind") == m["kind"] and list(fm.get("window", [])) == list(m["window"]) and fm.get("paper"):
                paper[m["name"]] = fm["paper"]
    data = dict(data, duration=study.duration, metrics=[dict(m) for m in study.metrics])
    return path, data, paper


# -- running the claims and the report ------------------------------------------------------------

DEFAULT_SAMPLES = 200


@dataclass
class ClaimsStudy:
    samples: int
    seed: int
    configs: list                     # the drawn unknowns per configuration
    nominal: dict                     # study -> task result of the scenario as written (cut)
    results: list                     # per configuration: study -> task result
    paper: dict                       # study -> {metric name: {controller: paper value}}
    claims: tuple = CLAIMS
    unknowns: tuple = UNKNOWNS
    studies: dict = field(default_factory=lambda: dict(STUDIES))
    wall_time: float = 0.0
    workers: int = 0


def run_claims(samples: int = DEFAULT_SAMPLES, seed: int = 0, scenarios_dir: str | Path = "scenarios",
               scheduler: str | None = None, workers: int | None = None, progress: bool = True,
               claims: tuple = CLAIMS, unknowns: tuple = UNKNOWNS, budget=None) -> ClaimsStudy:
    """Every study once as written (the nominal configuration) and in `samples` drawn
    configurations, on Dask; each claim evaluated per configuration."""
    import os
    import time

    from smarobot.cosim.sweep import Budget, Task, dask_client, run_tasks

    if samples < 1:
        raise ClaimsError(f"--samples {samples}: expected an integer >= 1")
    budget = budget or Budget()
    budget.count(samples, f"--samples {samples}")
    needed = {c.study for c in claims}
    studies = {k: s for k, s in STUDIES.items() if k in needed}
    base = {k: study_data(s, scenarios_dir) for k, s in studies.items()}
    budget.memory((samples + 1) * len(studies), [b[1] for b in base.values()], workers or os.cpu_count() or 1,
                  f"--samples {samples}")
    nominal_start = nominal_values(unknowns)
    configs = draw(samples, seed, unknowns)
    tasks = []
    for k, s in studies.items():
        path, data, _ = base[k]
        tasks.append(Task(str(path), data, {}, label=f"{k} nominal",
                          summarise=functools.partial(summarise, force_window=s.force_window)))
    for i, config in enumerate(configs):
        for k, s in studies.items():
            path, data, _ = base[k]
            tasks.append(Task(str(path), data, overrides(data, config, nominal_start, unknowns),
                              label=f"{k} configuration {i + 1}/{samples}",
                              summarise=functools.partial(summarise, force_window=s.force_window)))
    start = time.perf_counter()
    with dask_client(scheduler, workers) as client:
        n_workers = len(client.scheduler_info().get("workers", {}))
        out = run_tasks(tasks, scheduler=scheduler, progress=progress, client=client)
    wall = time.perf_counter() - start
    keys = list(studies)
    nominal = dict(zip(keys, out[:len(keys)]))
    results = [dict(zip(keys, out[len(keys) * (i + 1):len(keys) * (i + 2)])) for i in range(samples)]
    return ClaimsStudy(samples, seed, configs, nominal, results, {k: b[2] for k, b in base.items()}, claims,
                       unknowns, studies, wall, n_workers)


def _quantiles(values) -> dict:
    v = np.array([x for x in values if x is not None and math.isfinite(x)])
    out = {"n_finite": int(len(v)), "n_infinite": int(sum(1 for x in values if x is not None and math.isinf(x)))}
    if len(v):
        q = np.quantile(v, [0.0, 0.05, 0.5, 0.95, 1.0])
        out.update({"min": q[0], "p05": q[1], "median": q[2], "p95": q[3], "max": q[4]})
    return out


def summary(st: ClaimsStudy) -> dict:
    """Per claim: outcome counts and fractions, the margin's distribution where counted, each
    comparison's fraction positive; per study and controller: the fraction healthy and of each check."""
    claims = {}
    for c in st.claims:
        evals = [evaluate(c, r[c.study]) for r in st.results]
        counts = {o: sum(e["outcome"] == o for e in evals) for o in ("holds", "fails", "unhealthy", "error")}
        counted = counts["holds"] + counts["fails"]
        sick_proposed = {o: sum(e["outcome"] == o and e["proposed_healthy"] is False for e in evals)
                         for o in ("holds", "fails")}
        labels = [lab for e in evals for lab, _ in e["comparisons"]]
        per = {}
        for lab in dict.fromkeys(labels):
            ms = [m for e in evals if e["outcome"] in ("holds", "fails") for l2, m in e["comparisons"] if l2 == lab]
            per[lab] = {"positive": sum(m > 0 for m in ms), "counted": len(ms)}
        nom = evaluate(c, st.nominal[c.study])
        claims[c.id] = {
            "figure": c.figure, "statement": c.statement, "study": c.study, "controllers": list(c.controllers),
            "unit": c.unit, "counts": counts, "n": len(evals), "proposed_unhealthy": sick_proposed,
            "fraction_holds": counts["holds"] / len(evals) if evals else math.nan,
            "fraction_holds_where_counted": counts["holds"] / counted if counted else math.nan,
            "margin": _quantiles([e["margin"] for e in evals if e["outcome"] in ("holds", "fails")]),
            "comparisons": per,
            "per_configuration": [{"outcome": e["outcome"], "margin": e["margin"], "unhealthy": e["unhealthy"],
                                   "proposed_healthy": e["proposed_healthy"],
                                   **({"error": e["error"]} if "error" in e else {})} for e in evals],
            "nominal": nom,
        }
    health_table = {}
    for k in st.studies:
        rows = {}
        for r in st.results:
            for ctrl, s in r[k].get("runs", {}).items():
                row = rows.setdefault(ctrl, {"n": 0, "healthy": 0, **{ch: 0 for ch in CHECKS}})
                row["n"] += 1
                row["healthy"] += bool(s["health"]["healthy"])
                for ch in CHECKS:
                    row[ch] += bool(s["health"]["checks"][ch])
        errors = sum("error" in r[k] for r in st.results)
        health_table[k] = {"controllers": rows, "errors": errors}
    return {"claims": claims, "health": health_table}


def _fmt(v, unit="") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "never" if v > 0 else str(v)
    return f"{v:.3g}{(' ' + unit) if unit and unit != '1' else ''}"


def _paper_comparisons(claim: Claim, paper: dict) -> list:
    """The claim's comparisons computed from the paper's own numbers, where it prints them."""
    runs = {}
    for metric, by_ctrl in paper.items():
        for ctrl, v in by_ctrl.items():
            runs.setdefault(ctrl, {"metrics": {}, "health": {"healthy": True}})["metrics"][metric] = v
    if not all(c in runs for c in claim.controllers):
        return []
    try:
        return claim.compare(runs)
    except (KeyError, TypeError, IndexError):
        return []


def report_markdown(st: ClaimsStudy, summ: dict) -> str:
    lines = [
        "# The paper's claims across the unknowns", "",
        f"{st.samples} configurations drawn with seed {st.seed} (numpy.random.default_rng), each running "
        f"{len(st.studies)} studies ({', '.join(st.studies)}): {st.samples * len(st.studies)} scenario runs plus "
        f"the nominal ones, in {st.wall_time:.0f} s on {st.workers} Dask worker(s).",
        "A claim is counted in a configuration only where every baseline it compares (TDE, PI) is healthy "
        "there (stable, no limit cycle, settles, not pinned at a voltage limit: docs/claims.md); an unhealthy "
        "baseline is never counted as a win. The proposed controller's health does not gate a claim (that "
        "would hide its failures); \"proposed unhealthy\" counts the holds and fails in which it was.", "",
        "## Claims", "",
        "| claim | figure | statement | holds | fails | not counted: a baseline unhealthy | errors | "
        "holds where counted | proposed unhealthy (holds, fails) | margin median [5 %, 95 %] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cid, c in summ["claims"].items():
        n, k, m = c["n"], c["counts"], c["margin"]
        where = _fmt(c["fraction_holds_where_counted"])
        margin = (f"{_fmt(m['median'])} [{_fmt(m['p05'])}, {_fmt(m['p95'])}] {c['unit']}" if m["n_finite"] else "-")
        if m["n_infinite"]:
            margin += f" ({m['n_infinite']} infinite)"
        lines.append(f"| {cid} | {c['figure']} | {c['statement']} | {k['holds']}/{n} ({100 * k['holds'] / n:.0f} %) | "
                     f"{k['fails']}/{n} | {k['unhealthy']}/{n} | {k['error']}/{n} | {where} | "
                     f"{c['proposed_unhealthy']['holds']}, {c['proposed_unhealthy']['fails']} | {margin} |")
    lines += ["", "Per comparison (positive where counted):", ""]
    for cid, c in summ["claims"].items():
        parts = [f"{lab}: {p['positive']}/{p['counted']}" for lab, p in c["comparisons"].items()]
        lines.append(f"- {cid}: " + "; ".join(parts))
    lines += ["", "## Health", "",
              "Fraction of configurations in which each run is healthy, and passes each check.", "",
              "| study | controller | healthy | " + " | ".join(CHECKS) + " |",
              "|---|---|---|" + "---|" * len(CHECKS)]
    for k, h in summ["health"].items():
        for ctrl, row in h["controllers"].items():
            n = row["n"]
            lines.append(f"| {k} | {ctrl} | {row['healthy']}/{n} | " +
                         " | ".join(f"{row[ch] / n:.2f}" for ch in CHECKS) + " |")
        if h["errors"]:
            lines.append(f"| {k} | (runs that raised) | {h['errors']} | " + " | ".join("" for _ in CHECKS) + " |")
    lines += ["", "## The scenarios as written, beside the paper", "",
              "Our comparisons in the nominal configuration (the scenario files, cut to the studies' durations), "
              "with the paper's where it prints the numbers.", "",
              "| claim | comparison | ours | paper | outcome |", "|---|---|---|---|---|"]
    for c in st.claims:
        nom = summ["claims"][c.id]["nominal"]
        paper = dict(_paper_comparisons(c, st.paper.get(c.study, {})))
        for lab, m in nom["comparisons"]:
            lines.append(f"| {c.id} | {lab} | {_fmt(m, c.unit)} | {_fmt(paper.get(lab), c.unit)} | "
                         f"{nom['outcome']}{(' (' + ', '.join(nom['unhealthy']) + ')') if nom['unhealthy'] else ''} |")
        if nom["outcome"] == "error":
            lines.append(f"| {c.id} | | | | error: {nom.get('error', '')} |")
    reasons = {}
    for k in st.studies:
        for r in [st.nominal] + st.results:
            for ctrl, s in r[k].get("runs", {}).items():
                for reason in s["health"]["reasons"]:
                    reasons.setdefault((k, ctrl), {}).setdefault(reason.split(":")[0], reason)
    if reasons:
        lines += ["", "An example of each failed check:", ""]
        for (k, ctrl), by_check in reasons.items():
            for reason in by_check.values():
                lines.append(f"- {k} {ctrl}: {reason}")
    errors = [(i, k, r[k]["error"]) for i, r in enumerate(st.results) for k in st.studies if "error" in r[k]]
    if errors:
        lines += ["", f"## Runs that raised ({len(errors)})", ""]
        lines += [f"- configuration {i + 1}, {k}: {e}" for i, k, e in errors[:20]]
    lines += ["", "## Unknowns", "", "| unknown | unit | range | why |", "|---|---|---|---|"]
    lines += [f"| {u.name} | {u.unit} | {u.range_text}{' (shift)' if u.mode == 'offset' else ''} | {u.why} |"
              for u in st.unknowns]
    return "\n".join(lines) + "\n"


def plot_margins(st: ClaimsStudy, summ: dict, path: Path) -> Path:
    """One histogram per claim: its margin where counted (holds right of 0, fails left)."""
    from smarobot.cosim.results import pyplot, save_figure

    plt = pyplot()
    ids = list(summ["claims"])
    cols = 3
    rows = max(1, math.ceil(len(ids) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.8 * rows), squeeze=False)
    for ax, cid in zip(axes.flat, ids):
        c = summ["claims"][cid]
        margins = [e["margin"] for e in c["per_configuration"] if e["outcome"] in ("holds", "fails")
                   and e["margin"] is not None and math.isfinite(e["margin"])]
        k = c["counts"]
        if margins:
            bins = np.histogram_bin_edges(margins, bins=min(30, max(5, len(margins) // 4)))
            ax.hist([[m for m in margins if m > 0], [m for m in margins if m <= 0]], bins=bins, stacked=True,
                    color=["seagreen", "indianred"], label=["holds", "fails"])
        ax.axvline(0.0, color="crimson", lw=1)
        ax.set_title(f"{cid}: holds {k['holds']}/{c['n']}, unhealthy {k['unhealthy']}", fontsize=9)
        ax.set_xlabel(f"margin [{c['unit']}]", fontsize=8)
        ax.tick_params(labelsize=7)
        if not margins:
            ax.text(0.5, 0.5, "no configuration counted", ha="center", va="center", transform=ax.transAxes,
                    fontsize=8)
    for ax in list(axes.flat)[len(ids):]:
        ax.set_visible(False)
    fig.suptitle(f"Claim margins over {st.samples} configurations (counted where all compared runs are healthy)",
                 fontsize=10)
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def write_report(st: ClaimsStudy, out_dir: Path) -> list:
    """claims.md, claims.png and claims.json (strict) in out_dir; returns the paths."""
    from smarobot.cosim.results import atomic_write, versions, write_json

    summ = summary(st)
    md = report_markdown(st, summ)
    paths = [atomic_write(out_dir / "claims.md", lambda f: f.write(md.encode())),
             plot_margins(st, summ, out_dir / "claims.png")]
    doc = {
        "samples": st.samples, "seed": st.seed, "wall_time_s": st.wall_time, "workers": st.workers,
        "unknowns": [dataclasses.asdict(u) for u in st.unknowns],
        "studies": {k: dataclasses.asdict(s) for k, s in st.studies.items()},
        "health_criteria": dataclasses.asdict(HealthCriteria()),
        "claims": summ["claims"], "health": summ["health"],
        "paper": st.paper,                    # printed beside ours in claims.md
        "configurations": [{"unknowns": c, "studies": r} for c, r in zip(st.configs, st.results)],
        "nominal": st.nominal, "versions": versions(),
    }
    paths.append(write_json(out_dir / "claims.json", doc))
    return paths
