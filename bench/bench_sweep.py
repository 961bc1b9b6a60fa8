"""The Dask sweep engine: scenario runs per second per worker, the speed-up from 1 to 2 workers
on the same sweep (target >= 1.7x on an idle 2-core machine), and the wall time of the default
`smarobot claims` run (200 configurations), estimated from a smaller sample. Prints the load
average beside every timing: on a busy machine the ratios are lower bounds. Asserts nothing.

    python bench/bench_sweep.py [--configs N] [--claims-samples K] [--skip-claims]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from smarobot.study.engine import Task, dask_client, run_task, run_tasks
from smarobot.study.overrides import read_data
from smarobot.study.sweep import configurations, parse_param

ROOT = Path(__file__).resolve().parents[1]


def load() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def _imports():
    import smarobot.study.claims_study  # noqa: F401
    import smarobot.cosim.runner  # noqa: F401


def timed_sweep(tasks, workers: int) -> tuple:
    """(seconds, results) of the tasks on a fresh local cluster of `workers`, its start-up and the
    workers' imports excluded."""
    with dask_client(workers=workers) as client:
        client.wait_for_workers(workers)
        client.run(_imports)                        # every worker imports smarobot before the clock starts
        t0 = time.perf_counter()
        results = run_tasks(tasks, progress=False, client=client)
        return time.perf_counter() - t0, results


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", type=int, default=16, help="configurations of the timed sweep (default 16)")
    ap.add_argument("--claims-samples", type=int, default=4, help="sample of the claims estimate (default 4)")
    ap.add_argument("--skip-claims", action="store_true", help="do not estimate the claims run")
    args = ap.parse_args(argv)
    os.chdir(ROOT)                                  # build/ caches are the repository's

    path = ROOT / "scenarios" / "fig09_step_stiffness.toml"
    data = read_data(path)
    n_b = max(1, args.configs // 2)
    params = [parse_param(f"controller.tde.B=0.004:0.02:{n_b}"), parse_param("plant.parameters.flex.noise_std=0,0.001")]
    configs = configurations(params)[:args.configs]
    tasks = lambda: [Task(str(path), data, c, label=str(c)) for c in configs]   # noqa: E731
    timed_sweep(tasks(), 2)                         # fills build/calibration: the timed runs compute none
    print(f"fig09 (460 s, estimated force + TDE), {len(configs)} configurations, 2 controller runs each")
    t0 = time.perf_counter()
    for t in tasks():
        run_task(t)
    serial = time.perf_counter() - t0
    print(f"  in this process, no Dask: {serial:6.2f} s   [{load()}]")
    times = {}
    for workers in (1, 2):
        seconds, results = timed_sweep(tasks(), workers)
        times[workers] = seconds
        errors = sum("error" in r for r in results)
        print(f"  {workers} worker(s): {seconds:6.2f} s  {len(configs) / seconds / workers:5.2f} scenario runs/s per "
              f"worker ({2 * len(configs) / seconds / workers:5.2f} controller runs/s per worker)"
              f"{f', {errors} raised' if errors else ''}   [{load()}]")
        if workers == 1:
            reference = results
        elif results != reference:
            print("  RESULTS DIFFER between 1 and 2 workers")
    print(f"  Dask overhead on 1 worker: {times[1] / serial:5.2f}x the in-process time")
    speedup = times[1] / times[2]
    print(f"  speed-up 1 -> 2 workers: {speedup:5.2f}x   target >= 1.7x on an idle 2-core machine: "
          f"{'met' if speedup >= 1.7 else 'NOT met'} ({os.cpu_count()} cores, {load()})")

    if args.skip_claims:
        return 0
    from smarobot.study.claims_study import DEFAULT_SAMPLES, run_claims
    k = args.claims_samples
    run_claims(samples=1, seed=12345, workers=2, progress=False)     # the FMUs and the nominal calibrations
    t0 = time.perf_counter()
    seed = int(time.time())                         # fresh draws: no calibration of theirs is cached
    st = run_claims(samples=k, seed=seed, workers=2, progress=False)
    wall = time.perf_counter() - t0
    per = st.wall_time / (k + 1)                    # the nominal configuration is one more
    estimate = wall - st.wall_time + per * (DEFAULT_SAMPLES + 1)
    print(f"smarobot claims --samples {k} --seed {seed}: {wall:.1f} s wall on {st.workers} workers "
          f"({per:.1f} s per configuration of {len(st.studies)} studies)   [{load()}]")
    print(f"  default run (--samples {DEFAULT_SAMPLES}), estimated: {estimate / 60:.1f} min on {st.workers} workers "
          f"(calibrations included, as a first run computes them)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
