"""The `smarobot` command line.

    smarobot export [DIAGRAM] [--fmi 3] [-o FILE.fmu]     build an FMU (FMI 2.0, or 3.0); its path is the last line printed
    smarobot export SCENARIO.toml --controller NAME [--fmi 3] [-o FILE.fmu]   the scenario's whole loop as one FMU
    smarobot export SCENARIO.toml --controller NAME -o FILE.ssp   the loop as SSP: one FMU per node, wired
    smarobot simulate FMU [-o DIR] [...]         simulate an FMU with fmpy, write CSV/JSON/PNG
        [--input-file CSV] [--output-variables NAME,...]   inputs over time, the variables to record
    smarobot figure NAME [-o DIR] [--fmu FILE]   a figure of the plant alone (stiffness: Fig. 3,
                                                 actuator: Fig. 5), with the paper's statements beside
    smarobot run SCENARIO... | --all [-o DIR]    run paper experiments; metrics beside the paper's
    smarobot analyse [SCENARIO] [-o DIR]         loop analysis with python-control: report, plots, JSON
    smarobot sweep SCENARIO --param NAME=LO:HI:N  a scenario over many overrides, on Dask
    smarobot claims [-o DIR] [--samples N] [--gains SET]   the paper's claims over a sample of the unknowns, on Dask
    smarobot tune SCENARIO --controller NAME     choose a controller's gains (same procedure for every
        [--dt S] [-o FILE] [--budget N]          controller), write a gains file a scenario can name
    smarobot list                                the diagrams, the loop's blocks and the controllers

Every error is one line on stderr and a non-zero exit status; never a traceback.
"""

from __future__ import annotations

# Imports inside functions are deferred: a command loads its job's modules (FMI, SymPy, Dask, matplotlib)
# only when it runs, so `smarobot --help` and a command's argument errors answer at once.

import argparse
import contextlib
import os
import sys
from importlib.metadata import version
from pathlib import Path


class _Parser(argparse.ArgumentParser):
    def error(self, message):          # one line, not usage + error
        raise _CliError(f"{self.prog}: {message} (see --help)", 2)


class _CliError(Exception):
    def __init__(self, message, status=1):
        super().__init__(message)
        self.status = status


def _positive(text: str) -> float:
    """An argparse type: a positive finite number (a usage error otherwise)."""
    value = _finite(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _parse_start(items) -> dict:
    values = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            values[name.strip()] = _finite(value)
        except (ValueError, argparse.ArgumentTypeError):
            raise _CliError(f"--start {item!r}: expected NAME=NUMBER", 2) from None
    return values


def cmd_export(args) -> int:
    from smarobot.fmu.build import build_fmu

    if args.diagram and args.diagram.endswith(".toml"):
        return _export_loop(args)
    if args.controller:
        raise _CliError("smarobot export: --controller goes with a scenario file (SCENARIO.toml)", 2)
    from smarobot.controllers.exportable import diagram    # a diagram, or a block alone named by its node

    model = diagram(args.diagram).compile()
    print(f"compiled {model.name}: {len(model.states)} states, {len(model.inputs)} inputs, "
          f"{len(model.outputs)} outputs, {len(model.events)} event indicators, {len(model.params)} parameters")
    path = build_fmu(model, args.output or Path("build") / f"{model.name}.fmu", fmi_version=args.fmi)
    print(path)
    return 0


def _export_loop(args) -> int:
    """smarobot export SCENARIO.toml [--controller NAME] [-o FILE.fmu]: the scenario's whole loop as one FMU."""
    from smarobot.cosim.checks import check
    from smarobot.cosim.loop_fmu import export_loop
    from smarobot.cosim.scenario import load

    sc = load(args.diagram)
    if args.controller and args.controller not in {ls.name for ls in sc.loops} | set(sc.controllers):
        from smarobot.cosim.loop import LoopError, resolve

        try:                                  # a controller the scenario does not list: its loop alone
            sc.classes[args.controller] = resolve(args.controller, Path(sc.path).parent)
        except LoopError as e:
            raise _CliError(f"smarobot export --controller: {e}", 2) from None
    check(sc)
    if args.output and Path(args.output).suffix == ".ssp":
        return _export_ssp(sc, args)
    path, loop, model = export_loop(sc, args.controller, args.output, fmi_version=args.fmi)
    print(f"compiled {model.name}: the loop of {sc.name} with {args.controller or sc.controllers[0]}: "
          f"{len(model.states)} states, {len(model.clocks)} sampled blocks, {len(model.outputs)} outputs "
          f"(the recorded signals), {len(model.params)} parameters; communication step {loop.dt:g} s")
    if loop.start:
        print("set at run time: " + ", ".join(f"{k} = {v:g}" for k, v in loop.start.items()))
    print(path)
    return 0


def _export_ssp(sc, args) -> int:
    from smarobot.cosim.ssp import export_ssp

    if args.fmi != 2:
        raise _CliError("smarobot export: an SSP holds FMI 2.0 FMUs (libcosim and fmpy's SSP run FMI 1/2 only); "
                        "drop --fmi 3", 2)
    controller = args.controller or sc.controllers[0]
    path, loop = export_ssp(sc, controller, args.output)
    print(f"wrote {sc.name} with {controller} as SSP: {len(loop.diagrams)} FMUs ({', '.join(loop.diagrams)}), "
          f"{len(loop.connections)} connections; communication step {loop.step:g} s (delay / 2) from "
          f"{-loop.step:g} s to {loop.stop:g} s (docs/fmu.md, \"The loop as SSP\")")
    print(path)
    return 0


def cmd_simulate(args) -> int:
    from smarobot.cosim.results import Batch, prepare_folder, write_simulation
    from smarobot.cosim.simulate import run
    from smarobot.tools.plots import plot_simulation

    start = _parse_start(args.start)
    outputs = None
    if args.output_variables is not None:
        outputs = [n.strip() for n in args.output_variables.split(",")]
        if not all(outputs):
            raise _CliError(f"smarobot simulate --output-variables {args.output_variables!r}: expected NAME,NAME,... "
                            f"(no empty name)", 2)
    out = prepare_folder(args.output)
    sim = run(args.fmu, args.interface, args.stop_time, args.step, start, args.rtol, args.input_file, outputs)
    stem = Path(args.fmu).stem
    with Batch() as batch:                      # CSV, JSON and PNG appear together or not at all
        files = write_simulation(sim, out, stem, batch)
        if not args.no_plot:
            files["png"] = plot_simulation(sim.result, files["units"], sim.md.modelName, out / f"{stem}.png", batch)
    print(f"simulated {sim.md.modelName} ({args.interface}) to t={sim.result['time'][-1]:g} s, "
          f"{len(sim.result)} points")
    for kind in ("csv", "json", "png"):
        if kind in files:
            print(files[kind])
    return 0


def cmd_figure(args) -> int:
    from smarobot.cosim.cache import fmu_for
    from smarobot.cosim.plant import FmuPlant
    from smarobot.cosim.results import prepare_folder
    from smarobot.tools.figures import FIGURES

    prepare_folder(args.output)
    fmu = fmu_for(args.fmu or "SoftRobot", "smarobot figure --fmu")     # rebuilt only when a source is newer
    with FmuPlant(fmu) as plant:
        for line in FIGURES[args.name](plant, Path(args.output)):
            print(line)
    return 0


def cmd_run(args) -> int:
    from smarobot.cosim.assembly import open_loops
    from smarobot.cosim.checks import check, check_data
    from smarobot.cosim.results import Batch, output_names, prepare_folder, write_runs
    from smarobot.cosim.runner import run_scenario
    from smarobot.cosim.scenario import load
    from smarobot.tools.plots import plot_runs
    from smarobot.tools.tables import format_table

    if args.all == bool(args.scenarios):
        raise _CliError("smarobot run: give scenario files or --all, not both and not neither (see --help)", 2)
    paths = sorted(Path(args.scenarios_dir).glob("*.toml")) if args.all else [Path(p) for p in args.scenarios]
    if not paths:
        raise _CliError(f"smarobot run: no scenario files in {args.scenarios_dir}", 2)
    scenarios = [load(p) for p in paths]          # check every file before anything runs
    output_names(scenarios)
    for sc in scenarios:
        check_data(sc)
    with contextlib.ExitStack() as stack:         # each scenario's FMUs opened once, for its check and run
        loops = [stack.enter_context(open_loops(sc)) for sc in scenarios]
        for sc, opened in zip(scenarios, loops):
            check(sc, opened)
        out = prepare_folder(args.output)
        for sc, opened in zip(scenarios, loops):
            runs = run_scenario(sc, progress=not args.quiet, loops=opened)
            with Batch() as batch:              # a scenario's CSVs, JSONs and PNG appear together
                write_runs(sc, runs, out, batch)
                plot_runs(sc, runs, out / f"{sc.name}.png", batch)
            print("\n".join(format_table(sc, runs)))
            print()
    print(f"results in {args.output}")
    return 0


def cmd_analyse(args) -> int:
    from smarobot.analysis.report import analyse
    from smarobot.analysis.summary import summary_lines
    from smarobot.cosim.results import prepare_folder
    from smarobot.cosim.runner import check
    from smarobot.cosim.scenario import load

    sc = load(args.scenario)
    check(sc)
    out = prepare_folder(args.output)
    r = analyse(sc, out, x_op=args.x, dt=args.dt, progress=not args.quiet)
    print(f"{sc.name}: dt = {r['dt']:g} s, x = {args.x:g} mm; Eq 31 poles "
          f"{', '.join(f'{p.real:g}' for p in r['eq31']['poles'])}")
    print("\n".join(summary_lines(r)))
    for name in ("analysis.md", "analysis.json"):
        print(out / name)
    return 0


def cmd_sweep(args) -> int:
    from smarobot.tools.study import cmd_sweep as run
    return run(args)


def cmd_claims(args) -> int:
    from smarobot.tools.study import cmd_claims as run
    return run(args)


def cmd_tune(args) -> int:
    from smarobot.study.tune import TuneError, summary_lines, tune, write

    if args.budget < 1:
        raise _CliError(f"smarobot tune --budget {args.budget}: expected an integer >= 1 (closed-loop runs)", 2)
    if args.seed < 0:
        raise _CliError(f"smarobot tune --seed {args.seed}: expected an integer >= 0", 2)

    def progress(k, ev):
        gains = ", ".join(f"{g} = {v:.4g}" for g, v in ev.gains.items())
        note = f" ({ev.failure})" if ev.failure else ""
        print(f"  run {k}/{args.budget}: {gains}: cost {ev.cost:.4g}{note}", file=sys.stderr)

    try:
        t = tune(args.scenario, args.controller, args.dt, args.budget, args.seed,
                 progress=None if args.quiet else progress)
    except TuneError as e:
        if "has no controller" in str(e):
            raise _CliError(f"smarobot tune --controller: {e}", 2) from None
        raise
    out = Path(args.output or Path("out") / "tune" / f"{t.controller}_dt{t.dt:g}.toml")
    command = " ".join(["smarobot tune", args.scenario, "--controller", args.controller]
                       + (["--dt", f"{args.dt:g}"] if args.dt is not None else [])
                       + ["--budget", str(args.budget), "--seed", str(args.seed)]
                       + (["-o", str(args.output)] if args.output else []))
    path = write(t, out, command)
    print("\n".join(summary_lines(t, path)))
    return 0


def cmd_list(args) -> int:
    from smarobot.controllers.exportable import diagram, names
    from smarobot.models.catalog import DEFAULT

    groups = names()
    titles = {"diagrams": "diagrams:", "blocks": "blocks of the loop, exported alone:",
              "controllers": "controllers by registry name (smarobot export NAME; a scenario's controllers):"}
    for group, title in titles.items():
        print(title)
        for name in groups[group]:
            if group == "controllers":
                text = diagram(name).name
            else:
                d = diagram(name)
                text = d.description.removeprefix(f"{d.name} alone: ") + (" (default)" if name == DEFAULT else "")
            print(f"  {name:26s} {text}")
    return 0


MAX_CONFIGURATIONS, MAX_MEMORY_GIB = 10_000, 4.0     # study/overrides.py's (kept here: no import at start-up)


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="smarobot", description="SMA soft-robot co-simulation toolkit")
    p.add_argument("--version", action="version", version=f"smarobot {version('smarobot')}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    e = sub.add_parser("export", help="build the FMU of a diagram, a block or a scenario's whole loop")
    e.add_argument("diagram", nargs="?", help="catalog name, controller name, package.module:Class or "
                                              "file.py:Class (a diagram or a block), or SCENARIO.toml "
                                              "(default: the demonstration model)")
    e.add_argument("--controller", help="with SCENARIO.toml: the controller of the loop (default: the "
                                        "scenario's first)")
    e.add_argument("-o", "--output", help="FMU file to write (default: build/<Model>.fmu); with SCENARIO.toml, "
                                          "FILE.ssp writes the loop as SSP 1.0, one FMU per node")
    e.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version of the FMU: 2 (FMI 2.0, the default) or 3 (FMI 3.0); ME and CS either way")
    e.set_defaults(func=cmd_export)
    s = sub.add_parser("simulate", help="simulate an FMU with fmpy and write CSV, JSON and a plot")
    s.add_argument("fmu")
    s.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    s.add_argument("--interface", choices=("cs", "me"), default="cs", help="CoSimulation or ModelExchange")
    s.add_argument("--stop-time", type=_positive, help="default: the FMU's DefaultExperiment")
    s.add_argument("--step", type=_positive, help="output (communication) interval")
    s.add_argument("--rtol", type=_positive, help="relative tolerance")
    s.add_argument("--start", action="append", metavar="NAME=VALUE", help="start or parameter value (repeatable)")
    s.add_argument("--input-file", metavar="CSV", help="inputs over time in fmpy's format: a header "
                   "'time,<input>,...', one row of numbers per time (linear between rows; a time given "
                   "twice is a step)")
    s.add_argument("--output-variables", metavar="NAME,...", help="the variables to record (default: the "
                   "FMU's outputs)")
    s.add_argument("--no-plot", action="store_true", help="write the CSV and JSON only")
    s.set_defaults(func=cmd_simulate)
    f = sub.add_parser("figure", help="a figure of the plant alone, beside the paper's statements")
    f.add_argument("name", choices=("stiffness", "actuator"), help="stiffness: Fig. 3; actuator: Fig. 5")
    f.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    f.add_argument("--fmu", help="the plant FMU (default: build/SoftRobot.fmu, built when out of date)")
    f.set_defaults(func=cmd_figure)
    r = sub.add_parser("run", help="run scenario files (paper experiments) and print their metrics")
    r.add_argument("scenarios", nargs="*", help="scenario TOML files")
    r.add_argument("--all", action="store_true", help="run every scenario in --scenarios-dir")
    r.add_argument("--scenarios-dir", default="scenarios", help="where --all looks (default: scenarios)")
    r.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)
    a = sub.add_parser("analyse", help="loop analysis with python-control (report, plots, JSON)")
    a.add_argument("scenario", nargs="?", default="scenarios/fig09_step_stiffness.toml",
                   help="scenario file: its dt, its controllers (each analysed) and their parameters "
                        "(default: fig09)")
    a.add_argument("-o", "--output", default="out/analysis", help="output folder (default: out/analysis)")
    a.add_argument("--x", type=_finite, default=35.0, help="tip position of the operating points [mm] (default 35)")
    a.add_argument("--dt", type=_positive, help="sample time [s] (default: the scenario's)")
    a.add_argument("--quiet", action="store_true", help="no progress bar")
    a.set_defaults(func=cmd_analyse)
    w = sub.add_parser("sweep", help="a scenario over a grid or random sample of overrides, on Dask (docs/claims.md)")
    w.add_argument("scenario", help="scenario TOML file")
    w.add_argument("--param", action="append", metavar="NAME=LO:HI:N", help="an override to sweep (repeatable): "
                   "NAME=LO:HI:N, NAME=LO:HI (with --samples) or NAME=V1,V2,...")
    c = sub.add_parser("claims", help="the paper's claims over a sample of the unknowns, on Dask (docs/claims.md)")
    c.add_argument("--scenarios-dir", default="scenarios", help="where the paper's scenarios are (default: scenarios)")
    c.add_argument("--gains", choices=("default", "printed", "tuned"), default="default",
                   help="the position controllers' gain set (default: as the scenarios declare them; "
                        "docs/controllers.md, Tuning)")
    for q, samples, out in ((w, None, "out/sweep"), (c, 200, "out/claims")):
        q.add_argument("--samples", type=int, default=samples, help=f"random configurations (default: "
                       f"{samples or 'the full grid'})")
        q.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
        q.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786 "
                       "(default: a local cluster on this machine's cores)")
        q.add_argument("--workers", type=int, help="local cluster size (default: the number of cores)")
        q.add_argument("-o", "--output", default=out, help=f"output folder (default: {out})")
        q.add_argument("--quiet", action="store_true", help="no progress bar")
        q.add_argument("--master", action="store_true", help="run every loop on the Python master (default: each "
                       "loop as its whole-loop FMU where it can be one, docs/claims.md \"Speed\")")
        q.add_argument("--max-configurations", type=int, default=MAX_CONFIGURATIONS, metavar="N",
                       help=f"refuse more configurations than this (default {MAX_CONFIGURATIONS})")
        q.add_argument("--max-memory", type=_positive, default=MAX_MEMORY_GIB, metavar="GIB",
                       help=f"refuse a run whose estimated memory is above this (default {MAX_MEMORY_GIB:g} GiB)")
    w.set_defaults(func=cmd_sweep)
    c.set_defaults(func=cmd_claims)
    t = sub.add_parser("tune", help="choose a controller's free gains on a tuning scenario, write a gains file "
                                    "(docs/controllers.md, Tuning)")
    t.add_argument("scenario", help="the tuning scenario (e.g. scenarios/tuning.toml)")
    t.add_argument("--controller", required=True, help="the controller to tune (one of the scenario's)")
    t.add_argument("--dt", type=_positive, help="sample time [s] (default: the scenario's)")
    t.add_argument("-o", "--output", help="gains file to write (default: out/tune/NAME_dtDT.toml)")
    t.add_argument("--budget", type=int, default=40, help="closed-loop runs, the start included (default 40)")
    t.add_argument("--seed", type=int, default=0, help="seed of the search's order (default 0)")
    t.add_argument("--quiet", action="store_true", help="no line per run on stderr")
    t.set_defaults(func=cmd_tune)
    ls = sub.add_parser("list", help="list the diagrams, the loop's blocks and the controllers")
    ls.set_defaults(func=cmd_list)
    return p


def main(argv=None) -> int:
    from smarobot.models.errors import SmarobotError     # imports nothing else: start-up stays light

    try:
        args = parser().parse_args(argv)
        return args.func(args)
    except _CliError as e:
        print(" ".join(str(e).split()), file=sys.stderr)
        return e.status
    except SmarobotError as e:
        print(f"smarobot: error: {' '.join(str(e).split())}", file=sys.stderr)     # one line, always
        return 1
    except BrokenPipeError:             # the reader of stdout went away (smarobot list | head -1)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except KeyboardInterrupt:
        print("smarobot: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
