"""The paper's claims about its controllers, evaluated over a sample of what the paper does not
give (docs/claims.md): the health of every run first, then each claim's orderings and margins,
then a report (Markdown, PNG, strict JSON).

Health (`health`, `assert_healthy`: analysis/health.py) is judged from a run's recorded signals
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

import dataclasses
import functools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smarobot.cosim.metrics import TIE_FLOOR
from smarobot.models.errors import SmarobotError

PROPOSED, TDE, PI = "estimated_force", "tde", "pi"


class ClaimsError(SmarobotError, ValueError):
    """A claims study that cannot run (a missing scenario, an unknown whose variable does not exist)."""


# -- health (analysis/health.py) and the tie bands (cosim/metrics.py tie_bands) --------------------

from .health import CHECKS, HealthCriteria, assert_healthy, command, health, windows  # noqa: E402,F401 (re-exported)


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
    from smarobot.models.stiffness import N_WIRES, BendingStiffness, StiffnessWires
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
    healthy baseline with a hunting score or lag within the margin under its limit (analysis/health.py)."""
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
    gains: str = "default"            # the position controllers' gain set (cosim/gains.py)


def with_gains(data: dict, gains: str) -> dict:
    """A study's scenario data with every position controller that declares free gains running the
    gain set `gains` ("default" leaves the scenario as written; "tuned" follows each configuration's
    sample time, cosim/gains.py)."""
    from smarobot.controllers import REGISTRY
    from smarobot.cosim.gains import SETS, free_gains
    from smarobot.cosim.sweep import apply_overrides

    if gains not in SETS:
        raise ClaimsError(f"--gains {gains!r}: expected one of {', '.join(SETS)}")
    if gains == "default":
        return data
    tuned = {}
    for name in data.get("controllers", []):
        cls = REGISTRY.get(name) if isinstance(name, str) else None    # a study's controllers are the registry's
        if cls is not None and free_gains(cls):
            tuned[f"controller.{name}.gains"] = gains
    return apply_overrides(data, tuned, "the study")


def run_claims(samples: int = DEFAULT_SAMPLES, seed: int = 0, scenarios_dir: str | Path = "scenarios",
               scheduler: str | None = None, workers: int | None = None, progress: bool = True,
               claims: tuple = CLAIMS, unknowns: tuple = UNKNOWNS, gains: str = "default",
               budget=None) -> ClaimsStudy:
    """Every study once as written (the nominal configuration) and in `samples` drawn
    configurations, on Dask; each claim evaluated per configuration, every position controller
    under the gain set `gains`."""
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
    base = {k: (path, with_gains(data, gains), paper) for k, (path, data, paper) in base.items()}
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
                       unknowns, studies, wall, n_workers, gains)


def _quantiles(values) -> dict:
    v = np.array([x for x in values if x is not None and math.isfinite(x)])
    out = {"n_finite": int(len(v)), "n_infinite": int(sum(1 for x in values if x is not None and math.isinf(x)))}
    if len(v):
        q = np.quantile(v, [0.0, 0.05, 0.5, 0.95, 1.0])
        out.update({"min": q[0], "p05": q[1], "median": q[2], "p95": q[3], "max": q[4]})
    return out


def summary(st: ClaimsStudy) -> dict:
    """Per claim: outcome counts (holds, ties, fails, not counted, errors) and fractions, the margin's
    distribution where counted, each comparison's verdicts; per study and controller: the fraction
    healthy and of each check."""
    claims = {}
    for c in st.claims:
        evals = [evaluate(c, r[c.study]) for r in st.results]
        counts = {o: sum(e["outcome"] == o for e in evals) for o in OUTCOMES}
        counted = sum(counts[o] for o in COUNTED)
        sick_proposed = {o: sum(e["outcome"] == o and e["proposed_healthy"] is False for e in evals)
                         for o in COUNTED}
        labels = [lab for e in evals for lab, _, _ in e["comparisons"]]
        per = {}
        for lab in dict.fromkeys(labels):
            vs = [v for e in evals if e["outcome"] in COUNTED for l2, _, v in e["comparisons"] if l2 == lab]
            per[lab] = {"holds": vs.count("holds"), "ties": vs.count("tie"), "fails": vs.count("fails"),
                        "counted": len(vs)}
        nom = evaluate(c, st.nominal[c.study])
        claims[c.id] = {
            "figure": c.figure, "statement": c.statement, "study": c.study, "controllers": list(c.controllers),
            "unit": c.unit, "counts": counts, "n": len(evals), "proposed_unhealthy": sick_proposed,
            "fraction_holds": counts["holds"] / len(evals) if evals else math.nan,
            "fraction_holds_where_counted": counts["holds"] / counted if counted else math.nan,
            "margin": _quantiles([e["margin"] for e in evals if e["outcome"] in COUNTED]),
            "comparisons": per,
            "per_configuration": [{"outcome": e["outcome"], "margin": e["margin"], "comparisons": e["comparisons"],
                                   "unhealthy": e["unhealthy"], "marginal": e.get("marginal", []),
                                   "proposed_healthy": e["proposed_healthy"],
                                   **({"error": e["error"]} if "error" in e else {})} for e in evals],
            "nominal": nom,
        }
    health_table = {}
    for k in st.studies:
        rows = {}
        for r in st.results:
            for ctrl, s in r[k].get("runs", {}).items():
                row = rows.setdefault(ctrl, {"n": 0, "healthy": 0, "marginal": 0, **{ch: 0 for ch in CHECKS}})
                row["n"] += 1
                row["healthy"] += bool(s["health"]["healthy"])
                row["marginal"] += bool(s["health"]["healthy"] and s["health"].get("marginal"))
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
        f"the nominal ones, in {st.wall_time:.0f} s on {st.workers} Dask worker(s); the position controllers "
        f"ran their {st.gains!r} gains (docs/controllers.md, Tuning).",
        "A claim is counted in a configuration only where every baseline it compares (TDE, PI) is healthy "
        "there (stable, no limit cycle, no sustained lag, settles, not pinned at a voltage limit: docs/claims.md) "
        "and not marginal (a hunting score or lag within the margin under its limit); an unhealthy baseline is "
        "never counted as a win. The proposed controller's health does not gate a claim (that "
        "would hide its failures); \"proposed unhealthy\" counts the holds, ties and fails in which it was. "
        "A comparison whose margin is inside its tie band (one ADC step of the reading where the metric is "
        "read, at least 0.1 mm) is a tie, counted apart from holds and fails.", "",
        "## Claims", "",
        "| claim | figure | statement | holds | ties | fails | not counted: a baseline unhealthy (marginal) | errors | "
        "holds where counted | proposed unhealthy (holds, ties, fails) | margin median [5 %, 95 %] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cid, c in summ["claims"].items():
        n, k, m = c["n"], c["counts"], c["margin"]
        where = _fmt(c["fraction_holds_where_counted"])
        margin = (f"{_fmt(m['median'])} [{_fmt(m['p05'])}, {_fmt(m['p95'])}] {c['unit']}" if m["n_finite"] else "-")
        if m["n_infinite"]:
            margin += f" ({m['n_infinite']} infinite)"
        lines.append(f"| {cid} | {c['figure']} | {c['statement']} | {k['holds']}/{n} ({100 * k['holds'] / n:.0f} %) | "
                     f"{k['ties']}/{n} | {k['fails']}/{n} | {k['unhealthy'] + k['marginal']}/{n} ({k['marginal']}) | "
                     f"{k['error']}/{n} | {where} | "
                     f"{', '.join(str(c['proposed_unhealthy'][o]) for o in COUNTED)} | {margin} |")
    lines += ["", "Per comparison (holds / ties / fails where counted):", ""]
    for cid, c in summ["claims"].items():
        parts = [f"{lab}: {p['holds']}/{p['ties']}/{p['fails']}" for lab, p in c["comparisons"].items()]
        lines.append(f"- {cid}: " + "; ".join(parts))
    lines += ["", "## Health", "",
              "Configurations in which each run is healthy (of those, marginal), and the fraction passing each "
              "check.", "",
              "| study | controller | healthy (marginal) | " + " | ".join(CHECKS) + " |",
              "|---|---|---|" + "---|" * len(CHECKS)]
    for k, h in summ["health"].items():
        for ctrl, row in h["controllers"].items():
            n = row["n"]
            lines.append(f"| {k} | {ctrl} | {row['healthy']}/{n} ({row['marginal']}) | " +
                         " | ".join(f"{row[ch] / n:.2f}" for ch in CHECKS) + " |")
        if h["errors"]:
            lines.append(f"| {k} | (runs that raised) | {h['errors']} | " + " | ".join("" for _ in CHECKS) + " |")
    lines += ["", "## The scenarios as written, beside the paper", "",
              "Our comparisons in the nominal configuration (the scenario files, cut to the studies' durations), "
              "with the paper's where it prints the numbers.", "",
              "| claim | comparison | ours | paper | outcome |", "|---|---|---|---|---|"]
    for c in st.claims:
        nom = summ["claims"][c.id]["nominal"]
        paper = {lab: m for lab, m, _ in _paper_comparisons(c, st.paper.get(c.study, {}))}
        for lab, m, verdict in nom["comparisons"]:
            lines.append(f"| {c.id} | {lab} | {_fmt(m, c.unit)} ({verdict}) | {_fmt(paper.get(lab), c.unit)} | "
                         f"{nom['outcome']}{(' (' + ', '.join(nom['unhealthy']) + ')') if nom['unhealthy'] else ''} |")
        if nom["outcome"] == "error":
            lines.append(f"| {c.id} | | | | error: {nom.get('error', '')} |")
    reasons = {}
    for k in st.studies:
        for r in [st.nominal] + st.results:
            for ctrl, s in r[k].get("runs", {}).items():
                for reason in s["health"]["reasons"] + [f"marginal {m}" for m in s["health"].get("marginal", [])]:
                    reasons.setdefault((k, ctrl), {}).setdefault(reason.split(":")[0], reason)
    if reasons:
        lines += ["", "An example of each failed check (and of each marginal one):", ""]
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


def plot_margins(st: ClaimsStudy, summ: dict, path: Path, batch=None) -> Path:
    """One histogram per claim: its margin where counted (holds right of 0, fails left)."""
    from smarobot.cosim.results import pyplot, save_figure

    plt = pyplot()
    ids = list(summ["claims"])
    cols = 3
    rows = max(1, math.ceil(len(ids) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.8 * rows), squeeze=False)
    for ax, cid in zip(axes.flat, ids):
        c = summ["claims"][cid]
        counted = [e for e in c["per_configuration"] if e["outcome"] in COUNTED
                   and e["margin"] is not None and math.isfinite(e["margin"])]
        margins = [e["margin"] for e in counted]
        k = c["counts"]
        if margins:
            bins = np.histogram_bin_edges(margins, bins=min(30, max(5, len(margins) // 4)))
            ax.hist([[e["margin"] for e in counted if e["outcome"] == o] for o in COUNTED], bins=bins, stacked=True,
                    color=["seagreen", "goldenrod", "indianred"], label=list(COUNTED))
        ax.axvline(0.0, color="crimson", lw=1)
        ax.set_title(f"{cid}: holds {k['holds']}, ties {k['ties']}, fails {k['fails']}/{c['n']}, "
                     f"not counted {k['unhealthy'] + k['marginal']}", fontsize=8)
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
    out = save_figure(fig, path, batch=batch)
    plt.close(fig)
    return out


def write_report(st: ClaimsStudy, out_dir: Path) -> list:
    """claims.md, claims.png and claims.json (strict) in out_dir, together or not at all (one
    cosim.results.Batch); returns the paths."""
    from smarobot.cosim.results import Batch, atomic_write, versions, write_json

    summ = summary(st)
    md = report_markdown(st, summ)
    doc = {
        "samples": st.samples, "seed": st.seed, "wall_time_s": st.wall_time, "workers": st.workers, "gains": st.gains,
        "unknowns": [dataclasses.asdict(u) for u in st.unknowns],
        "studies": {k: dataclasses.asdict(s) for k, s in st.studies.items()},
        "health_criteria": dataclasses.asdict(HealthCriteria()),
        "claims": summ["claims"], "health": summ["health"],
        "paper": st.paper,                    # printed beside ours in claims.md
        "configurations": [{"unknowns": c, "studies": r} for c, r in zip(st.configs, st.results)],
        "nominal": st.nominal, "versions": versions(),
    }
    with Batch() as batch:
        return [atomic_write(out_dir / "claims.md", lambda f: f.write(md.encode()), batch),
                plot_margins(st, summ, out_dir / "claims.png", batch),
                write_json(out_dir / "claims.json", doc, batch)]
