"""`smarobot sweep` and `smarobot claims`: the Dask engine's two commands, their printing and
the sweep's plot (the studies are study/'s)."""

from __future__ import annotations

# Imports inside functions are deferred: a command loads its job's modules (FMI, SymPy, Dask, matplotlib)
# only when it runs, so `smarobot --help` and a command's argument errors answer at once.

import math
import os
from pathlib import Path


def cmd_sweep(args) -> int:
    from smarobot.study.claims import summarise
    from smarobot.cosim.results import Batch, prepare_folder
    from smarobot.study.overrides import SweepError, read_data
    from smarobot.study.sweep import configurations, parse_param, sweep, write_sweep

    if not args.param:
        raise SweepError("smarobot sweep: give at least one --param NAME=LO:HI:N")
    budget = _budget(args)
    params = [parse_param(p, budget) for p in args.param]
    n = len(configurations(params, args.samples, args.seed, budget))      # the budget, before the folder
    budget.memory(n, [read_data(args.scenario)], args.workers or os.cpu_count() or 1, f"the sweep of {args.scenario}")
    out = prepare_folder(args.output)
    result = sweep(args.scenario, params, samples=args.samples, seed=args.seed, summarise=summarise,
                   scheduler=args.scheduler, workers=args.workers, progress=not args.quiet, budget=budget,
                   fast=not args.master)
    stem = f"{Path(args.scenario).stem}_sweep"
    with Batch() as batch:                          # CSV, JSON and PNG appear together or not at all
        paths = write_sweep(result, out, stem, batch)
        paths.append(plot_sweep(result, out / f"{stem}.png", batch))
    errors = sum("error" in r for r in result.results)
    print(f"{Path(args.scenario).name}: {len(result.configs)} configurations of "
          f"{', '.join(p.name for p in params)}" + (f", {errors} raised" if errors else ""))
    for controller, (ok, n) in _health_counts(result).items():
        print(f"  {controller:16s} healthy in {ok}/{n}")
    if errors:
        first = next(r["error"] for r in result.results if "error" in r)
        print(f"  first error: {first}")
    for p in paths:
        print(p)
    return 0


def _budget(args):
    from smarobot.study.overrides import Budget, SweepError

    if args.max_configurations < 1:
        raise SweepError(f"--max-configurations {args.max_configurations}: expected an integer >= 1")
    if not (args.max_memory > 0 and math.isfinite(args.max_memory)):
        raise SweepError(f"--max-memory {args.max_memory:g}: expected a positive number of GiB")
    return Budget(args.max_configurations, args.max_memory)


def _health_counts(result) -> dict:
    counts = {}
    for r in result.results:
        for controller, s in r.get("runs", {}).items():
            ok, n = counts.get(controller, (0, 0))
            counts[controller] = (ok + bool(s.get("health", {}).get("healthy")), n + 1)
    return counts


def plot_sweep(result, path: Path, batch=None) -> Path:
    """Each metric (on the true position; the reading's "(x_meas)" variants are in the CSV) against
    each swept parameter, one colour per controller; unhealthy runs hollow."""
    from smarobot.cosim.metrics import MEAS
    from smarobot.cosim.results import pyplot, save_figure
    from smarobot.study.sweep import rows

    plt = pyplot()
    header, table = rows(result)
    names = [p.name for p in result.params]
    first = header.index("healthy") + 1
    metrics = [m for m in header[first:-1] if MEAS not in m]
    n_rows, n_cols = max(1, len(metrics)), len(names)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(4.5 * n_cols, 2.6 * n_rows), squeeze=False)
    controllers = list(dict.fromkeys(row[header.index("controller")] for row in table if row[len(names) + 1]))
    colours = dict(zip(controllers, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    for i, metric in enumerate(metrics):
        col = header.index(metric)
        for j, name in enumerate(names):
            ax = axes[i][j]
            for c in controllers:
                pts = [(row[1 + j], row[col], row[len(names) + 2]) for row in table
                       if row[len(names) + 1] == c and isinstance(row[col], (int, float))
                       and math.isfinite(row[col])]
                if not pts:
                    continue
                pts.sort(key=lambda p: p[0])
                x, y, ok = zip(*pts)
                healthy = [k for k, h in enumerate(ok) if h != 0]
                sick = [k for k, h in enumerate(ok) if h == 0]
                if result.samples is None and len(names) == 1:
                    ax.plot(x, y, color=colours[c], lw=0.8)
                ax.scatter([x[k] for k in healthy], [y[k] for k in healthy], s=14, color=colours[c],
                           label=c if (i, j) == (0, 0) else None)
                ax.scatter([x[k] for k in sick], [y[k] for k in sick], s=14, facecolors="none",
                           edgecolors=colours[c])
            ax.set_xlabel(name, fontsize=8)
            unit = result.units.get(metric)
            ax.set_ylabel(f"{metric} [{unit}]" if unit else metric, fontsize=8)
            ax.tick_params(labelsize=7)
    if controllers:
        axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{Path(result.scenario).name}: {len(result.configs)} configurations (hollow: unhealthy run)",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_figheight()))    # the title above the first row
    out = save_figure(fig, path, batch=batch)
    plt.close(fig)
    return out


def cmd_claims(args) -> int:
    from smarobot.study.claims import ClaimsError
    from smarobot.study.claims_study import run_claims
    from smarobot.study.report import not_counted_by, summary, write_report
    from smarobot.cosim.results import prepare_folder

    if args.samples < 1:
        raise ClaimsError(f"--samples {args.samples}: expected an integer >= 1")
    budget = _budget(args)
    budget.count(args.samples, f"--samples {args.samples}")
    out = prepare_folder(args.output)
    st = run_claims(samples=args.samples, seed=args.seed, scenarios_dir=args.scenarios_dir,
                    scheduler=args.scheduler, workers=args.workers, progress=not args.quiet, gains=args.gains,
                    budget=budget, fast=not args.master)
    paths = write_report(st, out)
    summ = summary(st)
    print(f"{st.samples} configurations (seed {st.seed}, {st.gains} gains), {st.wall_time:.0f} s on "
          f"{st.workers} worker(s)")
    for cid, c in summ["claims"].items():
        k, n = c["counts"], c["n"]
        print(f"  {cid:16s} holds {k['holds']:4d}/{n}  ties {k['ties']:4d}  fails {k['fails']:4d}  "
              f"not counted {k['unhealthy'] + k['marginal']:4d} ({k['marginal']} marginal)  errors {k['error']:3d}"
              f"{'  unhealthy or marginal' + not_counted_by(c) if c['not_counted_by'] else ''}")
    for p in paths:
        print(p)
    return 0
