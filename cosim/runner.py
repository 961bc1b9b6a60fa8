"""Run a scenario: each controller's loop (cosim/assembly.py), co-simulated, and its metrics.
Writing the results is cosim.results' job; printing and plotting are the CLI's; the checks
before a run are cosim/checks.py's. A run's own failures (an FMU call, a formula) are one line
naming the scenario file, the controller and the time."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from smarobot.controllers.expressions import ExpressionError, evaluate
from smarobot.models.errors import describe

from . import loop
from .ablations import ABLATIONS, applies, variant
from .assembly import Loops, open_loops
from .checks import budget, check
from .master import BlockFailure
from .metrics import compute_metrics, tie_bands
from .plant import FmuError
from .scenario import Scenario, ScenarioError
from .spec import CONTROLLER, LoopSpec


@dataclass
class Run:
    """One controller's run of a scenario."""

    controller: str             # its name: the registry name or the class of 'file.py:Class'
    result: object              # cosim.master.Result
    metrics: dict
    fmu: Path                   # the plant FMU it ran
    guid: str
    plots: dict = None          # what the controller declares to plot (cosim/loop.py plots)
    ties: dict = None           # per position metric, the band a comparison of it cannot resolve (metrics.tie_bands)


def _block_failure(sc: Scenario, ls: LoopSpec, e: BlockFailure) -> ScenarioError:
    """A block that failed at run time, as one line: a reference or S_d formula by its key and the
    time (the formula is evaluated again there for its own message), the controller by its file and
    class, any other block by name."""
    if e.block == CONTROLLER:
        return ScenarioError(f"{sc.key(f'the run with {ls.name}')}: controller {ls.origin}: its equations (update "
                             f"and output) at t = {e.t:g} s raised {describe(e.error)}")
    formulas = {"reference": [sc.reference.expr] if sc.reference.expr is not None else [],
                "stiffness_reference": [row[2] for row in sc.stiffness.segments]}
    for text in formulas.get(e.block, []):
        try:
            evaluate(text, [e.t])
        except ExpressionError as x:
            return ScenarioError(f"{sc.key(_formula_key(sc, x.text))}: {x}")
    return ScenarioError(f"{sc.key(f'the run with {ls.name}')}: {e}")


def _formula_key(sc: Scenario, text) -> str:
    if sc.reference.expr is not None and text == sc.reference.expr:
        return "reference.expr"
    for i, row in enumerate(sc.stiffness.segments):
        if row[2] == text:
            return f"stiffness.segments[{i}][2]"
    return "reference"


def prepare(sc: Scenario) -> None:
    """Build (or find in build/) everything the scenario's runs share: its FMUs and the plant's
    calibration; a sweep does this once per plant configuration before its runs."""
    with open_loops(sc) as loops:
        loops.cal                             # noqa: B018 - computed (or read) now: Loops computes it lazily


def run_scenario(sc: Scenario, progress: bool = True, loops: Loops | None = None) -> list:
    """Run every controller of the scenario, then each of its ablations (cosim/ablations.py) for
    every controller it applies to; return one Run each (write them with cosim.results). `loops`:
    the scenario's opened, calibrated Loops (cosim/assembly.py), e.g. those check() was given."""
    if loops is None:
        with open_loops(sc) as own:
            runs = [_run(sc, ls, own, progress) for ls in sc.loops]
    else:
        runs = [_run(sc, ls, loops, progress) for ls in sc.loops]
    return runs + ablation_runs(sc, progress)


def ablation_runs(sc: Scenario, progress: bool = True) -> list:
    """Each of the scenario's ablations (cosim/ablations.py) run on the master for every controller
    it applies to, named "<controller>+<ablation>"."""
    runs = []
    for a in sc.ablations:
        ablation = ABLATIONS[a]
        for ls in sc.loops:
            if applies(ablation, ls.reads_estimate, ls.closed_loop):
                v = variant(sc, ls.controller, ablation)
                with open_loops(v) as own:
                    run = _run(v, v.loops[0], own, progress)
                runs.append(dataclasses.replace(run, controller=f"{run.controller}+{a}"))
    return runs


def _run(sc: Scenario, ls: LoopSpec, loops: Loops, progress: bool) -> Run:
    cosim = loops.ready(ls.controller)
    budget(sc, [cosim])
    plant, name = loops.plant, ls.name
    try:
        result = cosim.run(sc.duration, progress=progress)
    except FmuError as e:
        raise FmuError(f"{sc.key(f'the run with {name}')}: {e}") from None
    except ExpressionError as e:
        raise ScenarioError(f"{sc.key(_formula_key(sc, e.text))}: {e}") from None
    except BlockFailure as e:
        raise _block_failure(sc, ls, e) from None
    except loop.ControllerFailure as e:
        raise ScenarioError(f"{sc.key(f'the run with {name}')}: {e}") from None
    return finished(sc, ls, result, plant)


def finished(sc: Scenario, ls: LoopSpec, result, plant) -> Run:
    """The Run of a loop's result: its metrics and tie bands (`plant`: the FMU whose parameters they
    read, the plant's or the loop FMU's) and what the controller declares to plot."""
    try:
        shown = loop.plot_scales(ls.cls, sc.plant.parameters)
    except loop.ControllerFailure as e:
        raise ScenarioError(f"{sc.key(f'the run with {ls.name}')}: {e}") from None
    return Run(ls.name, result, compute_metrics(sc, result, plant), plant.path, plant.md.guid, shown,
               tie_bands(sc, result, plant))


__all__ = ["Run", "ablation_runs", "check", "finished", "prepare", "run_scenario"]     # check: cosim/checks.py's, here for callers of run
