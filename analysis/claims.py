"""The paper's claims about its controllers, evaluated over a sample of what the paper does not
give (docs/claims.md): the health of every run first, then each claim's orderings and margins,
then a report (Markdown, PNG, strict JSON).

Health (`health`, `assert_healthy`) is judged from a run's recorded signals alone. The run is
cut into windows at every jump of x_ref and of i_sma3 (the open-loop stiffness command): "hold"
where x_ref and S_d are constant, "track" where either moves. Each window of at least
`min_window` seconds is judged on its last `tail` fraction:

  finite          every sample of x_meas and of the command is finite
  bounded         |x - x_d| <= bound in the tail                          (stable)
  settles         hold: |x - x_d| <= band over the whole tail             (settling time finite)
  no_limit_cycle  hold: not (peak-to-peak > 2 band with >= 3 crossings of +-osc_band);
                  track: crossings of +-osc_band at most twice those of x_ref and S_d, plus 4
  not_pinned      the command at V_min/V_max (PWM 0/255) in at most `pinned` of the tail

A claim is counted as holding in a configuration only where every controller it compares is
healthy there; a configuration with an unhealthy controller is reported as such, never as a win.
"""

from __future__ import annotations

import dataclasses
import functools
import math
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
    bound: float = 15.0        # mm: bounded error (the sines' amplitude)
    tail: float = 0.25         # the judged last fraction of each window
    min_window: float = 30.0   # s: shorter windows (the 20 s stiffness pulses) are not judged
    osc_band: float = 1.5      # mm: hysteresis of a crossing
    pinned: float = 0.05       # largest fraction of the tail at a command limit
    jump: float = 0.5          # mm: a reference change by more than this in one sample starts a window
    limits: tuple = ()         # (lo, hi) of the command; default V 0-6 or PWM 0-255


CHECKS = ("finite", "bounded", "settles", "no_limit_cycle", "not_pinned")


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
    """[(a, b, "hold"|"track")], sample index ranges: the run cut at every jump of x_ref and of
    i_sma3 (the open-loop stiffness command); "hold" where x_ref and S_d (if recorded) are
    constant. The part before the reference first jumps (the robot at rest) is dropped."""
    r = result["x_ref"]
    cuts = set((np.flatnonzero(np.abs(np.diff(r)) > criteria.jump) + 1).tolist())
    first_jump = min(cuts) if cuts else None
    if "i_sma3" in result.signals:
        cuts |= set((np.flatnonzero(np.abs(np.diff(result["i_sma3"])) > 1e-6) + 1).tolist())
    edges = sorted(cuts | {0, len(r)})
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        if first_jump is not None and b <= first_jump:
            continue
        moving = [s for s in ("x_ref", "S_d") if s in result.signals and not _constant(result[s][a:b])]
        out.append((a, b, "track" if moving else "hold"))
    return out


def _constant(x: np.ndarray) -> bool:
    return bool(np.ptp(x) <= 1e-9 * max(1.0, float(np.max(np.abs(x)))))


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
    e = result["x_meas"] - result["x_ref"]
    name, u = command(result)
    lo, hi = criteria.limits or ((0.0, 255.0) if name == "PWM_sma2" else (0.0, 6.0))
    checks = {c: True for c in CHECKS}
    reasons = []

    def fail(check, text):
        checks[check] = False
        reasons.append(f"{check}: {text}")

    if not (np.all(np.isfinite(result["x_meas"])) and np.all(np.isfinite(u))):
        fail("finite", "x_meas or the command is not finite")
        return {"healthy": False, "checks": checks, "reasons": reasons, "windows": []}
    judged = []
    for a, b, kind in windows(result, criteria):
        t0, t1 = float(t[a]), float(t[b]) if b < len(t) else float(t[-1])
        if t1 - t0 < criteria.min_window:
            continue
        c = max(a, b - int(math.ceil(criteria.tail * (b - a))))
        if b - c < 3:
            continue
        et, ut = e[c:b], u[c:b]
        w = f"{t0:g}-{t1:g} s"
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
            driven = sum(_cycles(result[s][c:b]) for s in ("x_ref", "S_d") if s in result.signals)
            allowed = 2 * driven + 4
            info["crossings_allowed"] = allowed
            if info["crossings"] > allowed:
                fail("no_limit_cycle", f"{w}: x - x_d crosses +-{criteria.osc_band:g} mm {info['crossings']} times "
                                       f"in the tail (x_ref and S_d allow {allowed})")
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
