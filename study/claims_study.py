"""Running the claims: every study as written and in each drawn configuration, on the Dask engine
(study/engine.py), every position controller under one gain set."""

from __future__ import annotations

import functools
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from smarobot.controllers import REGISTRY
from smarobot.cosim.gains import SETS, free_gains

from .claims import CLAIMS, STUDIES, ClaimsError, Study, summarise
from .engine import Task, dask_client, run_tasks
from .overrides import Budget, apply_overrides, read_data
from .unknowns import UNKNOWNS, draw, nominal_values, overrides


def study_data(study: Study, scenarios_dir: Path) -> tuple:
    """(path, data, paper values by metric name) of a study: the scenario file cut to the study's
    duration with the study's metrics (the paper's values kept where kind and window match)."""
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
               budget=None, fast: bool = True) -> ClaimsStudy:
    """Every study once as written (the nominal configuration) and in `samples` drawn
    configurations, on Dask; each claim evaluated per configuration, every position controller
    under the gain set `gains`; each loop as its loop FMU (fast=False: on the Python master)."""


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
                          summarise=functools.partial(summarise, force_window=s.force_window), fast=fast))
    for i, config in enumerate(configs):
        for k, s in studies.items():
            path, data, _ = base[k]
            tasks.append(Task(str(path), data, overrides(data, config, nominal_start, unknowns),
                              label=f"{k} configuration {i + 1}/{samples}",
                              summarise=functools.partial(summarise, force_window=s.force_window), fast=fast))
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
