"""Sweeps: a scenario run over many configurations of named overrides (study/overrides.py), on
Dask (study/engine.py).

`--param` values on the command line (`parse_param`):

    NAME=LO:HI:N        N values from LO to HI, evenly spaced (a grid; with --samples: drawn among them)
    NAME=LO:HI          with --samples: drawn uniformly from [LO, HI]
    NAME=V1,V2,...      these values (drawn among them with --samples)

Without --samples the configurations are the grid (every combination, the first parameter
varying slowest); with --samples N they are N draws from numpy.random.default_rng(seed), made
up front in configuration order, so the first k configurations of a sample of N are the
sample of k.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smarobot.cosim.metrics import metric_units
from smarobot.cosim.results import atomic_write, versions, write_json
from smarobot.cosim.scenario import from_data

from .engine import Task, metrics_only, run_tasks
from .overrides import NAME_GRAMMAR, Budget, SweepError, describe, override_path, read_data, typed

PARAM_GRAMMAR = "NAME=LO:HI:N (N an integer >= 1), NAME=LO:HI (with --samples) or NAME=V1,V2,..."


# -- the --param grammar and configurations ---------------------------------------------------

@dataclass
class Param:
    """One swept override: either listed `values` or a uniform range [lo, hi] (random samples only)."""
    name: str
    values: list | None = None
    lo: float | None = None
    hi: float | None = None


def _number(text: str, spec: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise SweepError(f"--param {spec!r}: {text.strip()!r} is not a number; expected {PARAM_GRAMMAR}") from None
    if not math.isfinite(v):
        raise SweepError(f"--param {spec!r}: {text.strip()!r} is not a finite number")
    return int(v) if v.is_integer() and "." not in text and "e" not in text.lower() else v


def parse_param(spec: str, budget: Budget = Budget()) -> Param:
    """NAME=LO:HI:N | NAME=LO:HI | NAME=V1,V2,...  (see the module docstring); N and the number of
    values are checked against the budget before any value is made."""
    name, sep, value = spec.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise SweepError(f"--param {spec!r}: expected {PARAM_GRAMMAR}")
    try:
        override_path(name)
    except SweepError:
        raise SweepError(f"--param {spec!r}: unknown override {name!r}: expected {NAME_GRAMMAR}") from None
    if ":" in value:
        parts = value.split(":")
        if len(parts) not in (2, 3):
            raise SweepError(f"--param {spec!r}: expected {PARAM_GRAMMAR}")
        lo, hi = _number(parts[0], spec), _number(parts[1], spec)
        if hi < lo:
            raise SweepError(f"--param {spec!r}: LO {parts[0]} is above HI {parts[1]}")
        if len(parts) == 2:
            return Param(name, lo=float(lo), hi=float(hi))
        try:
            n = int(parts[2])
        except ValueError:
            n = 0
        if n < 1 or str(n) != parts[2].strip():
            raise SweepError(f"--param {spec!r}: N = {parts[2].strip()[:40]!r} is not an integer >= 1; "
                             f"expected {PARAM_GRAMMAR}")
        budget.count(n, f"--param {spec!r}: N = {n}")
        if n == 1 and lo != hi:
            raise SweepError(f"--param {spec!r}: one value (N = 1) needs LO = HI")
        grid = np.linspace(lo, hi, n)
        ints = all(isinstance(v, int) for v in (lo, hi)) and all(float(g).is_integer() for g in grid)
        return Param(name, values=[int(g) if ints else float(g) for g in grid])
    budget.count(value.count(",") + 1, f"--param {spec[:60]!r}...: its list of values" if len(spec) > 60 else
                 f"--param {spec!r}: its list of values")
    return Param(name, values=[_number(v, spec) for v in value.split(",")])


def configurations(params: list, samples: int | None = None, seed: int = 0, budget: Budget = Budget()) -> list:
    """The grid of the parameters' values, or `samples` random draws (made up front, in order); their
    number is checked against the budget before any is made."""
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise SweepError(f"--param {dup}: given twice")
    if samples is None:
        ranged = [p.name for p in params if p.values is None]
        if ranged:
            raise SweepError(f"--param {ranged[0]}=LO:HI: a range without N is drawn from, so it needs --samples "
                             f"(or give LO:HI:N for a grid)")
        sizes = [len(p.values) for p in params]
        budget.count(math.prod(sizes), f"the grid of {', '.join(names)} ({' x '.join(map(str, sizes))})")
        return [dict(zip(names, combo)) for combo in itertools.product(*(p.values for p in params))]
    if samples < 1:
        raise SweepError(f"--samples {samples}: expected an integer >= 1")
    budget.count(samples, f"--samples {samples}")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(samples):
        config = {}
        for p in params:
            if p.values is not None:
                config[p.name] = typed(p.values[int(rng.integers(len(p.values)))])
            else:
                config[p.name] = float(rng.uniform(p.lo, p.hi))
        out.append(config)
    return out


# -- a sweep over one scenario ----------------------------------------------------------------

@dataclass
class SweepResult:
    scenario: str
    params: list
    configs: list                  # [{name: value}]
    results: list                  # per configuration: {"runs": {controller: summary}} or {"error": ...}
    samples: int | None = None
    seed: int = 0
    units: dict = field(default_factory=dict)      # column -> unit (the metrics'; cosim/metrics.py UNITS)


def sweep(path: str | Path, params: list, samples: int | None = None, seed: int = 0, summarise=metrics_only,
          scheduler: str | None = None, workers: int | None = None, progress: bool = True,
          budget: Budget = Budget(), fast: bool = True) -> SweepResult:
    """Run the scenario's controllers in every configuration of `params` (Param objects); the
    configuration count and the estimated memory are checked against `budget` first. Each loop
    runs as its loop FMU (fast=False: on the Python master)."""
    path = str(path)
    data = read_data(path)
    configs = configurations(params, samples, seed, budget)
    budget.memory(len(configs), [data], workers or os.cpu_count() or 1, f"the sweep of {path}")
    tasks = [Task(path, data, c, label=describe(c), fast=fast) for c in configs]
    results = run_tasks(tasks, summarise, scheduler=scheduler, workers=workers, progress=progress)
    units = {"healthy": "1", **metric_units(from_data(data, path))}
    return SweepResult(path, params, configs, results, samples, seed, units)


def _columns(result: SweepResult) -> tuple:
    """The metric columns (a [max, min] metric gives two) in first-seen order."""
    cols = []
    for r in result.results:
        for summary in r.get("runs", {}).values():
            for name, v in summary.get("metrics", {}).items():
                for c in ([f"{name} max", f"{name} min"] if isinstance(v, list) else [name]):
                    if c not in cols:
                        cols.append(c)
    return cols


def rows(result: SweepResult) -> tuple:
    """(header, rows): one row per configuration and controller."""
    names = [p.name for p in result.params]
    cols = _columns(result)
    header = ["config", *names, "controller", "healthy", *cols, "note"]
    out = []
    for i, (config, r) in enumerate(zip(result.configs, result.results)):
        values = [config[n] for n in names]
        if "error" in r:
            out.append([i, *values, "", "", *[""] * len(cols), r["error"]])
            continue
        for controller, summary in r["runs"].items():
            flat = {}
            for name, v in summary.get("metrics", {}).items():
                if isinstance(v, list):
                    flat[f"{name} max"], flat[f"{name} min"] = v
                else:
                    flat[name] = v
            health = summary.get("health")
            healthy = "" if health is None else int(bool(health["healthy"]))
            note = "" if health is None or health["healthy"] else "; ".join(health["reasons"])
            out.append([i, *values, controller, healthy, *[flat.get(c, "") for c in cols], note])
    return header, out


def write_sweep(result: SweepResult, out_dir: Path, stem: str, batch=None) -> list:
    """<stem>.csv (one row per configuration and controller) and <stem>.json (strict); with a batch
    (cosim.results.Batch) they appear when it commits, together with its other files."""
    header, table = rows(result)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in table:            # numbers as every result CSV writes them (cosim/results.py csv_text: repr)
        w.writerow([repr(v) if isinstance(v, float) else v for v in row])
    text = buf.getvalue().encode()
    csv_path = atomic_write(out_dir / f"{stem}.csv", lambda f: f.write(text), batch)
    meta = {
        "scenario": result.scenario,
        "params": [{"name": p.name, **({"values": p.values} if p.values is not None else {"lo": p.lo, "hi": p.hi})}
                   for p in result.params],
        "samples": result.samples, "seed": result.seed,
        "units": {c: result.units[c] for c in header if c in result.units},
        "configurations": [{"index": i, "overrides": c, **r} for i, (c, r) in
                           enumerate(zip(result.configs, result.results))],
        "versions": versions(),
    }
    return [csv_path, write_json(out_dir / f"{stem}.json", meta, batch)]
