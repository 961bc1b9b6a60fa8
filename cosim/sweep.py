"""Sweeps: a scenario run over many configurations of named overrides, on Dask.

A configuration is a dict of overrides applied to the scenario's parsed TOML data, then turned
into a Scenario by `cosim.scenario.from_data`. An override's name says where it goes:

    dt | duration | seed                          top-level numbers
    plant.parameters.<variable>                   e.g. plant.parameters.flex.noise_std
    reference.<key>[i][j]                         e.g. reference.value, reference.segments[1][2]
    stiffness.<key>[i][j]                         e.g. stiffness.pulses[0][2], stiffness.initial
    controller.<block>.<parameter>                e.g. controller.tde.B, controller.estimator.stiffness_heat.a1

`--param` values on the command line (`parse_param`):

    NAME=LO:HI:N        N values from LO to HI, evenly spaced (a grid; with --samples: drawn among them)
    NAME=LO:HI          with --samples: drawn uniformly from [LO, HI]
    NAME=V1,V2,...      these values (drawn among them with --samples)

Without --samples the configurations are the grid (every combination, the first parameter
varying slowest); with --samples N they are N draws from numpy.random.default_rng(seed), made
up front in configuration order, so the first k configurations of a sample of N are the
sample of k.

Each task (a scenario variant) is fully determined by its data, so the results are the same
whatever the number of workers; they are gathered in configuration order. Before anything is
submitted the client runs one scenario for one step per distinct scenario file: that builds
every FMU and the first calibration in build/, so no worker builds an FMU; the calibration of
every further distinct plant configuration is computed once, by one task the runs of that
plant wait for (`_plant_key`), and read from build/calibration/ by the others.
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import json
import logging
import math
import os
import re
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smarobot.models.errors import SmarobotError


class SweepError(SmarobotError, ValueError):
    """A sweep that cannot run: bad --param grammar, an override with no place, an unreachable
    scheduler. The message is one line naming the culprit."""


# -- the budget, checked before any configuration is made -------------------------------------
MAX_CONFIGURATIONS = 10_000          # configurations of a sweep or a claims run (--max-configurations)
MAX_MEMORY_GIB = 4.0                 # estimated memory of the tasks and their results (--max-memory)
TASK_OVERHEAD = 16 * 1024            # bytes per task besides its scenario data: future, overrides, summary
RUN_SIGNALS = 64                     # recorded signals assumed per run when estimating a worker's memory


@dataclass(frozen=True)
class Budget:
    """The limits of a sweep or claims run; the command line's --max-configurations and --max-memory."""

    configurations: int = MAX_CONFIGURATIONS
    memory_gib: float = MAX_MEMORY_GIB

    def count(self, n, what: str) -> None:
        """Refuse `n` configurations above the limit, naming `what` gave them (an option and its value)."""
        if n > self.configurations:
            raise SweepError(f"{what}: {_count(n)} configurations, above the limit of {self.configurations} "
                             f"(--max-configurations N raises it)")

    def memory(self, tasks: int, datas: list, workers: int, what: str) -> float:
        """The estimated memory [bytes] of `tasks` scenario runs over these scenario data: each task's
        pickled data and TASK_OVERHEAD on the client and the scheduler, and on each of `workers` the
        recorded values of one run (RUN_SIGNALS signals over the longest scenario's samples); refused above
        the limit."""
        import pickle

        per_task = max((len(pickle.dumps(d)) for d in datas), default=0) + TASK_OVERHEAD
        samples = max((_samples(d) for d in datas), default=0)
        estimate = 2.0 * tasks * per_task + workers * samples * RUN_SIGNALS * 8.0
        if estimate > self.memory_gib * 2 ** 30:
            raise SweepError(f"{what}: {tasks} scenario runs need an estimated {estimate / 2 ** 30:.3g} GiB "
                             f"({per_task / 1024:.0f} KiB per task, {workers} worker(s)), above the limit of "
                             f"{self.memory_gib:g} GiB (--max-memory GIB raises it)")
        return estimate


def _count(n) -> str:
    return f"{n:,}".replace(",", " ") if n < 10 ** 15 else f"{float(n):.3g}"


def _samples(data: dict) -> float:
    duration, dt = data.get("duration"), data.get("dt")
    try:
        return float(duration) / float(dt) + 1.0 if float(dt) > 0 else 0.0
    except (TypeError, ValueError, OverflowError):
        return 0.0


NAME_GRAMMAR = ("dt, duration, seed, plant.parameters.<variable>, reference.<key>[i], stiffness.<key>[i] or "
                "controller.<block>.<parameter>")
PARAM_GRAMMAR = "NAME=LO:HI:N (N an integer >= 1), NAME=LO:HI (with --samples) or NAME=V1,V2,..."

_INDEXED = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


# -- override names and values ----------------------------------------------------------------

def override_path(name: str) -> tuple:
    """The key path of an override name in the scenario's TOML data, e.g.
    'plant.parameters.flex.noise_std' -> ('plant', 'parameters', 'flex.noise_std'),
    'reference.segments[1][2]' -> ('reference', 'segments', 1, 2)."""
    if name in ("dt", "duration", "seed"):
        return (name,)
    head, _, rest = name.partition(".")
    if head == "plant" and rest.startswith("parameters.") and len(rest) > len("parameters."):
        return ("plant", "parameters", rest[len("parameters."):])
    if head == "controller":
        block, _, param = rest.partition(".")
        if block and param:
            return ("controller", block, param)
    if head in ("reference", "stiffness") and rest:
        m = _INDEXED.match(rest)
        if m:
            return (head, m.group(1), *(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))))
    raise SweepError(f"override {name!r}: expected {NAME_GRAMMAR}")


def apply_overrides(data: dict, overrides: dict, where: str = "scenario") -> dict:
    """A deep copy of the scenario data with the overrides set (tables created where missing);
    an index past the end of a list is an error naming the override."""
    data = copy.deepcopy(data)
    for name, value in overrides.items():
        path = override_path(name)
        node = data
        for depth, key in enumerate(path[:-1]):
            if isinstance(key, int):
                if not isinstance(node, list) or key >= len(node):
                    size = len(node) if isinstance(node, list) else "no"
                    raise SweepError(f"override {name!r}: {where} has {size} entries at "
                                     f"{_dotted(path[:depth])}, no index {key}")
                node = node[key]
            else:
                if not isinstance(node, dict):
                    raise SweepError(f"override {name!r}: {_dotted(path[:depth])} of {where} is not a table")
                node = node.setdefault(key, {} if not isinstance(path[depth + 1], int) else [])
        last = path[-1]
        if isinstance(last, int):
            if not isinstance(node, list) or last >= len(node):
                size = len(node) if isinstance(node, list) else "no"
                raise SweepError(f"override {name!r}: {where} has {size} entries at {_dotted(path[:-1])}, "
                                 f"no index {last}")
            node[last] = _typed(value)
        else:
            if not isinstance(node, dict):
                raise SweepError(f"override {name!r}: {_dotted(path[:-1])} of {where} is not a table")
            node[last] = int(round(value)) if name == "seed" and _integral(value) else _typed(value)
    return data


def _typed(value):
    return value.item() if isinstance(value, np.generic) else value


def _integral(value) -> bool:
    return isinstance(value, (int, float, np.number)) and not isinstance(value, bool) and float(value).is_integer()


def _dotted(path) -> str:
    out = ""
    for k in path:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out or "the top level"


def check_steps(data: dict, where: str) -> None:
    """The master runs round(duration/dt) steps: refuse a dt that does not divide the duration."""
    dt, duration = data.get("dt"), data.get("duration")
    if isinstance(dt, (int, float)) and isinstance(duration, (int, float)) and dt > 0:
        n = duration / dt
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            raise SweepError(f"{where}: dt = {dt:g} s does not divide the duration {duration:g} s "
                             f"({n:.4g} steps)")


def read_data(path: str | Path) -> dict:
    """The parsed TOML of a scenario file, read as cosim.scenario.load reads it (the same size,
    encoding and syntax checks, the same one-line errors)."""
    from smarobot.cosim.scenario import read
    return read(Path(path))[0]


def variant(data: dict, path, overrides: dict):
    """The Scenario of `data` with `overrides` (checked like a scenario file)."""
    from smarobot.cosim.scenario import from_data
    where = f"{path} with {_describe(overrides)}" if overrides else str(path)
    new = apply_overrides(data, overrides, str(path))
    check_steps(new, where)
    return from_data(new, path)


def _describe(overrides: dict) -> str:
    return ", ".join(f"{k}={_fmt(v)}" for k, v in overrides.items())


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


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
                config[p.name] = _typed(p.values[int(rng.integers(len(p.values)))])
            else:
                config[p.name] = float(rng.uniform(p.lo, p.hi))
        out.append(config)
    return out


# -- tasks and their execution ----------------------------------------------------------------

@dataclass
class Task:
    """One scenario variant to run: the base data, the scenario path (for messages and relative
    FMU paths), the overrides and a label."""

    path: str
    data: dict
    overrides: dict = field(default_factory=dict)
    label: str = ""
    workdir: str = ""
    summarise: object = None       # overrides run_tasks' summarise for this task (a picklable callable)

    def scenario(self):
        return variant(self.data, self.path, self.overrides)


def metrics_only(sc, runs) -> dict:
    """The default summary of a task: each controller's metrics."""
    return {r.controller: {"metrics": r.metrics} for r in runs}


def run_task(task: Task, summarise=metrics_only, *after) -> dict:
    """Run one task (in a worker): {"runs": summarise(sc, runs)} or {"error": message}.

    `after` are the tasks this one waits for (the plant's calibration); their results are ignored.
    A failing configuration is recorded, not raised: one bad corner of a sample must not lose
    the others."""
    from smarobot.cosim.runner import run_scenario

    _enter(task.workdir)
    try:
        sc = task.scenario()
        return {"runs": (task.summarise or summarise)(sc, run_scenario(sc, progress=False))}
    except Exception as e:            # noqa: BLE001 - recorded per configuration, reported by the caller
        return {"error": f"{type(e).__name__}: {e}"}


def warm_task(task: Task) -> str:
    """Compute and cache what the runs of a plant configuration share (its FMUs and calibration)."""
    from smarobot.cosim.runner import prepare
    from smarobot.cosim.scenario import from_data

    _enter(task.workdir)
    try:
        prepare(from_data(apply_overrides(task.data, task.overrides, task.path), task.path))
    except Exception as e:            # noqa: BLE001 - the runs themselves will report it
        return f"{type(e).__name__}: {e}"
    return ""


def _enter(workdir: str) -> None:
    # build/ and relative FMU paths are relative to the client's folder; a worker of a remote
    # cluster started elsewhere works there (the folder must be on a shared file system)
    if workdir and os.path.isdir(workdir) and os.path.abspath(os.getcwd()) != workdir:
        os.chdir(workdir)


def _plant_key(task: Task) -> str:
    """What a run's calibration depends on: the plant table, the seed, closed-loop stiffness or not
    (a guess at the runner's cache key: a wrong guess costs a calibration computed twice, not a
    wrong result, as the cache is written atomically)."""
    data = apply_overrides(task.data, task.overrides, task.path)
    closed = (data.get("stiffness") or {}).get("kind") == "closed_loop"
    return json.dumps([task.workdir, data.get("plant"), data.get("seed", 1), closed], sort_keys=True, default=str)


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A distributed.Client: on an existing scheduler, or on a local cluster of `workers`
    single-threaded processes (default: the machine's cores), closed on exit."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:                # pragma: no cover - a dependency of smarobot
        raise SweepError("sweeps need Dask: pip install 'dask[distributed]'") from None
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as e:
            raise SweepError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({e})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise SweepError(f"--workers {n}: expected an integer >= 1")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.CRITICAL)
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def run_tasks(tasks: list, summarise=metrics_only, scheduler: str | None = None, workers: int | None = None,
              progress: bool = True, client=None) -> list:
    """Run the tasks on Dask; return their results in task order.

    The client first runs one step of each distinct scenario file itself (building the FMUs and
    the first calibration), then one calibration task per further plant configuration, each
    run waiting for its plant's."""
    from smarobot.cosim.master import Progress
    from smarobot.cosim.runner import check

    if not tasks:
        return []
    workdir = os.path.abspath(os.getcwd())
    for t in tasks:
        t.workdir = t.workdir or workdir
    seen_files = {}
    for t in tasks:                 # every variant is checked before anything runs
        sc = t.scenario()
        if t.path not in seen_files:
            check(sc)
            seen_files[t.path] = t
    first_keys = set()
    for t in seen_files.values():
        error = warm_task(t)
        if error:
            raise SweepError(f"{t.path}: the scenario does not run: {error}")
        first_keys.add(_plant_key(t))
    if client is None:
        with dask_client(scheduler, workers) as c:
            return _submit(c, tasks, summarise, first_keys, progress, Progress)
    return _submit(client, tasks, summarise, first_keys, progress, Progress)


def _submit(client, tasks, summarise, first_keys, progress, Progress) -> list:
    from distributed import as_completed

    warm = {}
    futures = []
    for i, t in enumerate(tasks):
        key = _plant_key(t)
        deps = ()
        if key not in first_keys:
            if key not in warm:
                warm[key] = client.submit(warm_task, t, pure=False)
            deps = (warm[key],)
        futures.append(client.submit(run_task, t, summarise, *deps, pure=False))
    index = {f.key: i for i, f in enumerate(futures)}
    bar = Progress(len(futures), enabled=progress)
    for done, f in enumerate(as_completed(futures)):
        bar.update(done, tasks[index[f.key]].label)
    bar.close()
    results = []
    for f in futures:
        try:
            results.append(f.result())
        except Exception as e:        # noqa: BLE001 - a worker that died (KilledWorker) or a lost task
            results.append({"error": f"{type(e).__name__}: {e}"})
    client.cancel(list(warm.values()) + futures)
    return results


# -- a sweep over one scenario ----------------------------------------------------------------

@dataclass
class SweepResult:
    scenario: str
    params: list
    configs: list                  # [{name: value}]
    results: list                  # per configuration: {"runs": {controller: summary}} or {"error": ...}
    samples: int | None = None
    seed: int = 0


def sweep(path: str | Path, params: list, samples: int | None = None, seed: int = 0, summarise=metrics_only,
          scheduler: str | None = None, workers: int | None = None, progress: bool = True,
          budget: Budget = Budget()) -> SweepResult:
    """Run the scenario's controllers in every configuration of `params` (Param objects); the
    configuration count and the estimated memory are checked against `budget` first."""
    path = str(path)
    data = read_data(path)
    configs = configurations(params, samples, seed, budget)
    budget.memory(len(configs), [data], workers or os.cpu_count() or 1, f"the sweep of {path}")
    tasks = [Task(path, data, c, label=_describe(c)) for c in configs]
    results = run_tasks(tasks, summarise, scheduler=scheduler, workers=workers, progress=progress)
    return SweepResult(path, params, configs, results, samples, seed)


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
    from smarobot.cosim.results import atomic_write, versions, write_json

    header, table = rows(result)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in table:
        w.writerow([f"{v:.12g}" if isinstance(v, float) else v for v in row])
    text = buf.getvalue().encode()
    csv_path = atomic_write(out_dir / f"{stem}.csv", lambda f: f.write(text), batch)
    meta = {
        "scenario": result.scenario,
        "params": [{"name": p.name, **({"values": p.values} if p.values is not None else {"lo": p.lo, "hi": p.hi})}
                   for p in result.params],
        "samples": result.samples, "seed": result.seed,
        "configurations": [{"index": i, "overrides": c, **r} for i, (c, r) in
                           enumerate(zip(result.configs, result.results))],
        "versions": versions(),
    }
    return [csv_path, write_json(out_dir / f"{stem}.json", meta, batch)]
