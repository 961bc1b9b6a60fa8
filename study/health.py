"""The health of a run, judged from its recorded signals alone (docs/claims.md, "Health first"), on
the plant's true position x where the run records it (else x_meas; cosim.metrics.position).

The run is cut into windows at every jump of x_ref and of i_sma3 (the open-loop stiffness
command): "hold" where x_ref and S_d are constant, "track" where either moves. Each window of at
least `min_window` seconds is judged on its last `tail` fraction:

  finite          every sample of x and of the command is finite
  bounded         |x - x_d| <= bound in the tail, and over the whole of a window begun by
                  a stiffness change (no reference transient there)       (stable)
  settles         hold: |x - x_d| <= band over the whole tail             (settling time finite)
  no_limit_cycle  hold: the tail's hunting score H = 2 sqrt(2) RMS(f), f = x - x_d minus its
                  `detrend` moving mean (the peak-to-peak of a sine of that RMS), at most `hunt`,
                  or f not periodic (fewer than 3 crossings of +-H/4: the hysteresis scales with
                  H, so no absolute band decides the count); `hunt` is the settling band: a
                  swing larger than the band the loop must settle in (docs/claims.md).
                  track: crossings of +-osc_band by f in the tail at most twice those of x_ref
                  and S_d, plus 4 (what tracking leaves in f grows with the reference's speed, so
                  a score limit would judge the reference, not the loop)
  no_lag          where x_ref moves: the `detrend` moving mean of |x - x_d| at most `lag` over
                  the window after its first quarter (a sustained lag, not a transient)
  not_pinned      the command at V_min/V_max (PWM 0/255) in at most `pinned` of the tail

The hunting score and the lag are continuous, and their limits have a margin: a value within a
factor `margin` under its limit passes but is listed as "marginal" (the claims engine does not
count a comparison with a marginal baseline: it can be told neither healthy nor unhealthy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from smarobot.cosim.metrics import position


@dataclass(frozen=True)
class HealthCriteria:
    band: float = 2.0          # mm: settled (twice a 10-bit ADC step at mid-range, about 1 mm)
    bound: float = 25.0        # mm: bounded error (the paper's largest is 14 mm; a tip dropped to rest is 50)
    tail: float = 0.25         # the judged last fraction of each window
    min_window: float = 30.0   # s: shorter windows (the 20 s stiffness pulses) are not judged
    hunt: float = 2.0          # mm: hold windows' hunting score limit, the settling band (docs/claims.md)
    osc_band: float = 1.5      # mm: hysteresis of a crossing in track windows
    lag: float = 12.0          # mm: sustained lag limit (twice the paper's largest tracking error, PI's 6.1 mm, Fig. 8)
    pinned: float = 0.05       # largest fraction of the tail at a command limit
    jump: float = 0.5          # mm: a reference change by more than this in one sample starts a window
    detrend: float = 10.0      # s: the moving mean removed before the hunting score, and the lag's averaging time
    limits: tuple = ()         # (lo, hi) of the command; default V 0-6 or PWM 0-255
    margin: float = 1.2        # a hunting score or lag above limit/margin (and at most the limit) is marginal:
                               # the score reads a sine up to 17 % high (its 10 s mean of a non-whole period)


CHECKS = ("finite", "bounded", "settles", "no_limit_cycle", "no_lag", "not_pinned")


def _crossings(e: np.ndarray, h: float) -> int:
    """Sign changes of e counted with hysteresis: e must go from above +h to below -h or back."""
    above, below = e > h, e < -h
    state = np.where(above, 1, np.where(below, -1, 0))
    s = state[state != 0]
    return int(np.count_nonzero(s[1:] != s[:-1])) if len(s) > 1 else 0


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


def hunting(fast: np.ndarray) -> tuple:
    """(score, crossings) of the fast part of an error: H = 2 sqrt(2) RMS, and its crossings of +-H/4."""
    score = 2.0 * math.sqrt(2.0) * float(np.sqrt(np.mean(fast ** 2)))
    return score, _crossings(fast, score / 4.0) if score > 0 else 0


def lag(e: np.ndarray, n: int) -> float:
    """The largest `n`-sample moving mean of |e| after the first quarter of the window."""
    m = _moving_mean(np.abs(e), n)
    return float(np.max(m[len(m) // 4:])) if len(m) else 0.0


def health(run, criteria: HealthCriteria = HealthCriteria()) -> dict:
    """{"healthy", "checks": {check: bool}, "reasons": [...], "marginal": [...], "windows": [...]} of
    a Run (or a Result); each reason names the check, the window and the value that failed it, each
    marginal entry a value that passed within the margin under its limit."""
    result = getattr(run, "result", run)
    t = result.time
    e = position(result) - result["x_ref"]
    name, u = command(result)
    lo, hi = criteria.limits or ((0.0, 255.0) if name == "PWM_sma2" else (0.0, 6.0))
    checks = {c: True for c in CHECKS}
    reasons, marginal = [], []

    def fail(check, text):
        checks[check] = False
        reasons.append(f"{check}: {text}")

    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(u))):
        fail("finite", "x or the command is not finite")
        return {"healthy": False, "checks": checks, "reasons": reasons, "marginal": [], "windows": []}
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
        n = min(b - a, max(1, int(round(criteria.detrend / dt))))
        fast = (e[a:b] - _moving_mean(e[a:b], n))[c - a:]
        score, crossings = hunting(fast)
        at_limit = (np.abs(ut - lo) <= 1e-6 * (hi - lo)) | (np.abs(ut - hi) <= 1e-6 * (hi - lo))
        info = {"window": [t0, t1], "kind": kind, "tail_from": float(t[c]),
                "max_abs_error": float(np.max(np.abs(et))), "peak_to_peak": float(np.ptp(et)),
                "hunting_score": score, "crossings": crossings, "at_limit": float(np.mean(at_limit))}
        if info["max_abs_error"] > criteria.bound:
            fail("bounded", f"{w}: |x - x_d| reaches {info['max_abs_error']:.3g} mm in the tail "
                            f"(bound {criteria.bound:g})")
        if kind == "hold":
            if info["max_abs_error"] > criteria.band:
                fail("settles", f"{w}: |x - x_d| reaches {info['max_abs_error']:.3g} mm in the tail "
                                f"(band {criteria.band:g})")
            if score > criteria.hunt and crossings >= 3:
                fail("no_limit_cycle", f"{w}: x - x_d hunts, score {score:.3g} mm (limit {criteria.hunt:g}: "
                                       f"2 sqrt 2 RMS about its {criteria.detrend:g} s mean), {crossings} crossings "
                                       f"of +-{score / 4:.2g} mm in the tail")
            elif score > criteria.hunt / criteria.margin and crossings >= 3:
                marginal.append(f"no_limit_cycle: {w}: hunting score {score:.3g} mm, within a factor "
                                f"{criteria.margin:g} of the limit {criteria.hunt:g}")
        else:       # a moving reference or S_d drives the error: allow twice their crossings
            info["crossings"] = _crossings(fast, criteria.osc_band)
            allowed = 2 * sum(_cycles(result[s][c:b]) for s in ("x_ref", "S_d") if s in result.signals) + 4
            info["crossings_allowed"] = allowed
            if info["crossings"] > allowed:
                fail("no_limit_cycle", f"{w}: x - x_d crosses +-{criteria.osc_band:g} mm about its "
                                       f"{criteria.detrend:g} s mean {info['crossings']} times in the tail "
                                       f"(x_ref and S_d allow {allowed})")
        if "x_ref" in result.signals and not _constant(result["x_ref"][a:b]):
            info["lag"] = lag(e[a:b], n)
            if info["lag"] > criteria.lag:
                fail("no_lag", f"{w}: |x - x_d| averages {info['lag']:.3g} mm over {criteria.detrend:g} s while "
                               f"x_d moves (limit {criteria.lag:g})")
            elif info["lag"] > criteria.lag / criteria.margin:
                marginal.append(f"no_lag: {w}: lag {info['lag']:.3g} mm, within a factor {criteria.margin:g} of "
                                f"the limit {criteria.lag:g}")
        if info["at_limit"] > criteria.pinned:
            fail("not_pinned", f"{w}: {name} at a limit ({lo:g} or {hi:g}) {100 * info['at_limit']:.0f}% of the "
                               f"tail (at most {100 * criteria.pinned:g}%)")
        judged.append(info)
    if not judged:
        fail("settles", f"no window of at least {criteria.min_window:g} s to judge")
    return {"healthy": all(checks.values()), "checks": checks, "reasons": reasons, "marginal": marginal,
            "windows": judged}


def assert_healthy(run, criteria: HealthCriteria = HealthCriteria()) -> dict:
    """Fail loudly (AssertionError naming the controller and every failed check) unless the run
    is healthy; return its health otherwise. Call it before asserting any ordering."""
    h = health(run, criteria)
    if not h["healthy"]:
        who = getattr(run, "controller", "the run")
        raise AssertionError(f"{who} is not healthy: " + "; ".join(h["reasons"]))
    return h
