"""`smarobot tune`: one procedure that chooses the free gains of every position controller.

The procedure (docs/controllers.md, "Tuning"), the same for every controller:

* **Scenario**: a scenario file (scenarios/tuning.toml, which no claim study reads), run with the
  one controller being tuned at the sample time dt (`--dt`; default the scenario's).
* **Cost** of one closed-loop run, on the plant's true position x (the recorded `x`, not the
  quantised x_meas), from the reference's first move to the end:
      J = e_RMS + ACTIVITY_WEIGHT * activity,
  e_RMS = RMS(x - x_d) [mm]; activity = sum |u(k) - u(k-1)| / (u_max - u_min) / T [1/s], the
  command's total variation as full-range swings per second (dt-independent for a smooth command;
  a command chattering between its limits at every sample scores 1/dt, 10-50 mm at dt = 0.1-0.02 s,
  more than any loop that tracks; the ADC's dither through a healthy loop scores 0.1-1 mm, of the
  order of the differences in tracking, so it breaks ties rather than dominating). Lag shows in
  e_RMS, hunting and saturation chatter in both. A run that fails (an FMU error, a block's
  arithmetic error) or whose x or command is not finite costs FAIL_COST; it never stops the search.
* **Start**: the declaration's default gains, each scaled to dt by the law's own exponent
  (`gain_dt_exponents`: TDE's B_bar ~ dt, its stability bound being proportional to dt; the others
  are continuous-time gains and do not scale), unless the scenario's [controller.NAME] table gives
  a gain or a gain set (then that).
* **Search**: a compass (coordinate pattern) search in log10-gain space, inside a box of BOX
  decades either side of the start: from the best point, each gain in turn (a seeded order, and a
  seeded order of up and down) is moved by the step; the first move that lowers J is taken; a sweep
  over all gains without one halves the step (STEP decades at first); below MIN_STEP it starts
  again from STEP at the best point. It stops after `budget` closed-loop runs (default BUDGET, the
  start included; a point already run is not run again), so every controller gets the same number
  of runs. The best point is returned: never worse than the start, which is the first run. BOX
  holds every controller's printed (Table 3) and default gains at every dt in 0.02-0.1 s.

`tune(...)` returns a Tuning; `write(...)` writes the gains file a scenario names (cosim/gains.py).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smarobot.cosim import gains as gainsets
from smarobot.cosim.checks import check
from smarobot.cosim.loop import name_of, plots
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import from_data, read
from smarobot.cosim.spec import SECTIONS
from smarobot.models.errors import SmarobotError

BUDGET = 40              # closed-loop runs per tuning, the start included
BOX = 2.0                # decades either side of the start: holds the printed and the default gains
STEP = 0.5               # first step, decades
MIN_STEP = 1.0 / 64      # decades: below this the search has converged
ACTIVITY_WEIGHT = 1.0    # mm s: a full-range swing of the command per second costs 1 mm
FAIL_COST = 1000.0       # a failed or non-finite run
DIGITS = 4               # significant digits of a candidate's gains


class TuneError(SmarobotError, ValueError):
    """A tuning that cannot start (a scenario without the controller, a plant without x); one line."""


@dataclass
class Evaluation:
    gains: dict
    cost: float
    e_rms: float = math.nan
    activity: float = math.nan
    failure: str = ""            # why the run scored FAIL_COST


@dataclass
class Tuning:
    controller: str
    dt: float
    scenario: str
    sha256: str
    budget: int
    seed: int
    start: Evaluation
    best: Evaluation
    evaluations: list = field(default_factory=list)
    units: dict = field(default_factory=dict)


def _command_range(cls, params: dict) -> tuple:
    if "V_max" in cls.params:
        return params.get("V_min", cls.params["V_min"].value if "V_min" in cls.params else 0.0), \
            params.get("V_max", cls.params["V_max"].value)
    if "pwm_max" in cls.params:
        return 0.0, params.get("pwm_max", cls.params["pwm_max"].value)
    return 0.0, 1.0


def cost(result, signal: str, limits: tuple) -> Evaluation:
    """The cost of one run (module docstring) from its recorded x, x_ref and command `signal`."""
    if "x" not in result.signals:
        raise TuneError("the run records no true position x (the plant FMU has no output x)")
    t, x, xr, u = result.time, result["x"], result["x_ref"], result[signal]
    moved = np.flatnonzero(np.abs(np.diff(xr)) > 0)
    a = int(moved[0]) if moved.size else 0
    if not (np.all(np.isfinite(x[a:])) and np.all(np.isfinite(u[a:]))):
        return Evaluation({}, FAIL_COST, failure="x or the command is not finite")
    e_rms = float(np.sqrt(np.mean((x[a:] - xr[a:]) ** 2)))
    span = max(float(t[-1] - t[a]), float(t[1] - t[0]) if len(t) > 1 else 1.0)
    activity = float(np.sum(np.abs(np.diff(u[a:])))) / (limits[1] - limits[0]) / span
    return Evaluation({}, e_rms + ACTIVITY_WEIGHT * activity, e_rms, activity)


def _variant(data: dict, spec: str, name: str, dt: float, table: dict) -> dict:
    """The scenario data with only controller `spec`, at dt, with its table `table`, no metrics."""
    out = copy.deepcopy(data)
    out["dt"] = dt
    out["controllers"] = [spec]
    out["metrics"] = []
    out["ablations"] = []
    sections = {k: v for k, v in out.get("controller", {}).items() if k in SECTIONS}
    out["controller"] = {**sections, name: dict(table)}
    return out


def setup(path: str | Path, controller: str, dt: float | None = None) -> tuple:
    """(scenario data, controller spec, its name, its class, dt, the resolved table of its
    parameters) for tuning `controller` on the scenario file `path`; every check of the file and of
    the FMUs is done here, once, so that only the candidates' own runs can fail later."""
    path = Path(path)
    data, digest = read(path)
    base = from_data(data, path, digest)          # the file as written: errors name its keys
    specs = {name_of(c): c for c in base.controllers}
    if controller not in specs and controller not in base.controllers:
        raise TuneError(f"{base.key('controllers')}: the scenario has no controller {controller!r} "
                        f"(it has {', '.join(specs)})")
    spec = specs.get(controller, controller)
    name = name_of(spec)
    dt = base.dt if dt is None else float(dt)
    cls = base.loop(spec).cls
    if not gainsets.free_gains(cls):
        raise TuneError(f"{cls.__name__} declares no free gains to tune (a class attribute gains = (...))")
    raw = data.get("controller", {}).get(name, {})
    sc = from_data(_variant(data, spec, name, dt, raw), path, digest)   # the table's gain set at this dt
    check(sc)
    return data, digest, spec, name, cls, dt, dict(sc.controller_parameters.get(name, {})), raw


def start_gains(cls, dt: float, table: dict, raw: dict) -> dict:
    """The start: the defaults scaled to dt by the declared exponents, then what the scenario gives."""
    period = cls.params["period"].value if "period" in cls.params else dt
    start = gainsets.scaled(cls, gainsets.default_gains(cls), period, dt)
    given = {g for g in start if g in raw} | (set(start) if "gains" in raw else set())
    return {g: float(table[g]) if g in given and g in table else v for g, v in start.items()}


def evaluate(data, digest, path, spec, name, cls, dt, table, gains: dict) -> Evaluation:
    """One closed-loop run with `gains`; a run that fails scores FAIL_COST."""
    values = {k: v for k, v in table.items() if k != "gains"} | gains
    try:
        sc = from_data(_variant(data, spec, name, dt, values), path, digest)
        run, = run_scenario(sc, progress=False)
    except SmarobotError as e:
        return Evaluation(dict(gains), FAIL_COST, failure=" ".join(str(e).split()))
    except (ArithmeticError, FloatingPointError) as e:
        return Evaluation(dict(gains), FAIL_COST, failure=f"{type(e).__name__}: {e}")
    signal = plots(cls)["input"][0]
    ev = cost(run.result, signal, _command_range(cls, values))
    ev.gains = dict(gains)
    return ev


class _Spent(Exception):
    pass


def tune(path: str | Path, controller: str, dt: float | None = None, budget: int = BUDGET, seed: int = 0,
         progress=None) -> Tuning:
    """Tune `controller`'s free gains on the scenario file `path` (module docstring); `progress`,
    if given, is called with (evaluation number, Evaluation) after each run."""
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise TuneError(f"--budget {budget!r}: expected an integer >= 1 (closed-loop runs, the start included)")
    data, digest, spec, name, cls, dt, table, raw = setup(path, controller, dt)
    names = gainsets.free_gains(cls)
    start = start_gains(cls, dt, table, raw)
    z0 = np.log10([start[g] for g in names])
    lo, hi = z0 - BOX, z0 + BOX
    evaluations, cache = [], {}

    def run(z) -> Evaluation:
        key = tuple(np.round(z, 12))
        if key in cache:
            return cache[key]
        if len(evaluations) >= budget:
            raise _Spent
        # a candidate's gains to DIGITS significant digits (the start exactly): what runs is what is written
        g = {n: start[n] if v == v0 else float(f"{10.0 ** v:.{DIGITS}g}") for n, v, v0 in zip(names, z, z0)}
        ev = evaluate(data, digest, Path(path), spec, name, cls, dt, table, g)
        evaluations.append(ev)
        cache[key] = ev
        if progress:
            progress(len(evaluations), ev)
        return ev

    rng = np.random.default_rng(seed)
    best_z, best = z0.copy(), run(z0)
    first = best
    step, spent_at_restart = STEP, 0
    try:
        while True:
            if step < MIN_STEP:             # converged: restart from the best point, unless nothing was new
                if len(evaluations) == spent_at_restart:
                    break
                step, spent_at_restart = STEP, len(evaluations)
            improved = False
            for i in rng.permutation(len(names)):
                for sign in rng.permutation([1.0, -1.0]):
                    z = best_z.copy()
                    z[i] = min(max(z[i] + sign * step, lo[i]), hi[i])
                    if z[i] == best_z[i]:
                        continue
                    ev = run(z)
                    if ev.cost < best.cost:
                        best_z, best, improved = z, ev, True
                        break
            if not improved:
                step /= 2
    except _Spent:
        pass
    units = {g: cls.params[g].unit for g in names}
    return Tuning(name, dt, str(path), digest, budget, seed, first, best, evaluations, units)


def tuning_table(t: Tuning, command: str = "") -> dict:
    """The [tuning] table of a gains file: how the gains were found."""
    def num(v):
        return round(float(v), 6) if math.isfinite(v) else float(v)

    return {**({"command": command} if command else {}), "scenario": t.scenario, "scenario_sha256": t.sha256,
            "budget": t.budget, "seed": t.seed, "evaluations": len(t.evaluations),
            "cost_start": num(t.start.cost), "cost": num(t.best.cost),
            "e_rms_start": num(t.start.e_rms), "e_rms": num(t.best.e_rms),
            "activity_start": num(t.start.activity), "activity": num(t.best.activity),
            "start": {g: float(f"{v:.6g}") for g, v in t.start.gains.items()}}


def write(t: Tuning, out: str | Path, command: str = "") -> Path:
    """The gains file of a tuning (cosim/gains.py): the best candidate's gains, as they ran."""
    gains = dict(t.best.gains)
    comment = (f"The gains of {t.controller} at dt = {t.dt:g} s chosen by smarobot tune (docs/controllers.md, "
               f"\"Tuning\").\nA scenario names this file as [controller.{t.controller}] gains = \"path/to/it.toml\".")
    return gainsets.write_file(out, t.controller, t.dt, gains, tuning_table(t, command), comment)


def summary_lines(t: Tuning, path: Path | None = None) -> list:
    """What `smarobot tune` prints: the costs, one line per gain, the file."""
    def fmt(v):
        return f"{v:.4g}"

    s, b = t.start, t.best
    lines = [f"tuned {t.controller} on {t.scenario} at dt = {t.dt:g} s: {len(t.evaluations)} closed-loop runs "
             f"(budget {t.budget}, seed {t.seed})",
             f"cost {fmt(s.cost)} -> {fmt(b.cost)} (e_RMS on x {fmt(s.e_rms)} -> {fmt(b.e_rms)} mm, command "
             f"activity {fmt(s.activity)} -> {fmt(b.activity)} 1/s)"]
    if s.failure:
        lines.append(f"the start failed: {s.failure}")
    lines += [f"{g} = {s.gains[g]:.4g} -> {v:.4g} {t.units.get(g, '')}".rstrip() for g, v in b.gains.items()]
    if path is not None:
        lines.append(str(path))
    return lines
