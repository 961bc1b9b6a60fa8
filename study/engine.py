"""The Dask engine of the studies (sweeps and claims): tasks, each a scenario variant, run in
worker processes.

Each task is fully determined by its data, so the results are the same whatever the number of
workers; they are gathered in task order. Before anything is submitted the client checks every
variant and runs one scenario for one step per distinct scenario file: that builds every FMU and
the first calibration in build/, so no worker builds an FMU; the calibration of every further
distinct plant configuration is computed once, by one task the runs of that plant wait for
(`plant_key`), and read from build/calibration/ by the others.

Each controller's loop runs as its whole-loop FMU (cosim/loop_run.py; `Task.fast`, the default)
or on the Python master (fast=False, `smarobot claims/sweep --master`). The loop FMUs, one per
loop structure, are built by one task per scenario file the file's runs wait for, before any
run: a worker never compiles while another waits for its result.
"""

from __future__ import annotations

import json
import logging
import os
from contextlib import contextmanager
from dataclasses import dataclass, field

from smarobot.common.progress import Progress
from smarobot.cosim.loop_run import prepare_fast, run_scenario_fast
from smarobot.cosim.runner import check, prepare, run_scenario
from smarobot.cosim.scenario import from_data

from .overrides import SweepError, apply_overrides, variant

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
    fast: bool = True              # each loop as its loop FMU (cosim/loop_run.py); False: the Python master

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
    _enter(task.workdir)
    try:
        sc = task.scenario()
        runs = run_scenario_fast(sc) if task.fast else run_scenario(sc, progress=False)
        return {"runs": (task.summarise or summarise)(sc, runs)}
    except Exception as e:            # noqa: BLE001 - recorded per configuration, reported by the caller
        return {"error": f"{type(e).__name__}: {e}"}


def warm_task(task: Task) -> str:
    """Compute and cache what the runs of a plant configuration share (its FMUs and calibration)."""
    _enter(task.workdir)
    try:
        prepare(from_data(apply_overrides(task.data, task.overrides, task.path), task.path))
    except Exception as e:            # noqa: BLE001 - the runs themselves will report it
        return f"{type(e).__name__}: {e}"
    return ""


def build_task(task: Task) -> str:
    """Build the loop FMUs of a task's scenario (cosim/loop_run.py prepare_fast), before its runs."""
    _enter(task.workdir)
    try:
        prepare_fast(task.scenario())
    except Exception as e:            # noqa: BLE001 - the runs themselves will report it
        return f"{type(e).__name__}: {e}"
    return ""


def _enter(workdir: str) -> None:
    # build/ and relative FMU paths are relative to the client's folder; a worker of a remote
    # cluster started elsewhere works there (the folder must be on a shared file system)
    if workdir and os.path.isdir(workdir) and os.path.abspath(os.getcwd()) != workdir:
        os.chdir(workdir)


def plant_key(task: Task) -> str:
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
        from distributed import Client, LocalCluster  # deferred: Dask, only when a study runs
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
        first_keys.add(plant_key(t))
    if client is None:
        with dask_client(scheduler, workers) as c:
            return _submit(c, tasks, summarise, first_keys, progress, Progress)
    return _submit(client, tasks, summarise, first_keys, progress, Progress)


def _submit(client, tasks, summarise, first_keys, progress, Progress) -> list:
    from distributed import as_completed  # deferred: Dask, only when a study runs

    warm, built = {}, {}
    futures = []
    for i, t in enumerate(tasks):
        key = plant_key(t)
        deps = ()
        if key not in first_keys:
            if key not in warm:
                warm[key] = client.submit(warm_task, t, pure=False)
            deps = (warm[key],)
        if t.fast:
            if t.path not in built:       # the file's loop FMUs, built once before its runs
                built[t.path] = client.submit(build_task, t, pure=False)
            deps += (built[t.path],)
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
    client.cancel(list(warm.values()) + list(built.values()) + futures)
    return results
