"""The whole loop as one FMU against the Python master, on the same scenario: fig09 (460 s,
9200 steps of 50 ms) with one controller. The master: its assembled loop (the plant FMU, the
estimator FMU where the controller reads it, the native blocks), recording every signal. The
loop FMU (smarobot export SCENARIO --controller NAME): a bare fmpy loop of fmi2DoStep and
fmi2GetReal of every output per step, the same recording work, on the master's grid
(doStep(k dt, (k + 1) dt - k dt)). The loop's two ctypes calls per step are not what costs: the
same loop in C, tried on 2026-12-25, took as long (0.50 s against 0.46 s); the FMU's own
integration is the run. Prints the ratio, the internal steps of each (the master's plant FMU and the loop FMU,
their own counts logged at fmi2Terminate) and how far the two runs are apart. Then the same loop
FMU built with -DSMAROBOT_SOLVER_LEGACY_EVAL (every part of the model evaluated in every call, as
before the solver held what reads only parameters, inputs and memories, and evaluated one indicator
alone where one is needed; fmu/runtime/solver.c) against it: their ratio, and whether the two runs
agree bit for bit (they must); the loop FMU with the SMA-3 fraction blended from both branches, as
before models/functions.py's on_branch took only the branch in use, against it; and the master
with its FMUs built with both, the path before these changes, against the loop FMU. Every timed
run is interleaved with the others, the fastest of each counts. Asserts nothing.

    python bench/bench_loop_fmu.py [--controller estimated_force] [--repeat 3]
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from smarobot.cosim.loop_fmu import assembled, export_loop
from smarobot.cosim.plant import FmuPlant, callbacks
from smarobot.cosim.scenario import load
from smarobot.fmu.build import build_fmu
from smarobot.models import stiffness
from smarobot.models.catalog import resolve

from bench_integrator import SUMMARY, CountingPlant

ROOT = Path(__file__).resolve().parents[1]
LEGACY_EVAL = ("-DSMAROBOT_SOLVER_LEGACY_EVAL",)


@contextlib.contextmanager
def blended_branches():
    """The SMA-3 fraction as before on_branch: branch heating + (1 - branch) cooling, both evaluated
    (the same values, bit for bit, as the branch memory is 0 or 1)."""
    taken = stiffness.on_branch
    stiffness.on_branch = lambda branch, heating, cooling: branch * heating + (1 - branch) * cooling
    try:
        yield
    finally:
        stiffness.on_branch = taken


def _fmu_loop(path: Path, outputs: list, start: dict, dt: float, steps: int, repeat: int) -> tuple:
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    refs = [vr[n] for n in outputs]
    folder = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="loop")
    summary = []
    cb = callbacks(lambda status, category, text, name: summary.extend(SUMMARY.findall(text)))
    fmu.instantiate(callbacks=cb)
    best, rec = float("inf"), None
    for i in range(repeat):
        if i:
            fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        if start:
            fmu.setReal([vr[n] for n in start], list(start.values()))
        fmu.exitInitializationMode()
        rec = np.empty((steps + 1, len(refs)))
        # fmpy's raw entry points with arrays made once (as cosim/plant.py does for the master)
        n, vrs = len(refs), (ctypes.c_uint * len(refs))(*refs)
        vals, get, do_step, comp = (ctypes.c_double * n)(), fmu.fmi2GetReal, fmu.fmi2DoStep, fmu.component
        t0 = time.perf_counter()
        get(comp, vrs, n, vals)
        rec[0] = vals[:]
        for k in range(steps):
            if do_step(comp, k * dt, (k + 1) * dt - k * dt, 1) > 1 or get(comp, vrs, n, vals) > 1:
                raise RuntimeError(f"the loop FMU failed at t = {k * dt:g} s")
            rec[k + 1] = vals[:]
        best = min(best, time.perf_counter() - t0)
    fmu.setDebugLogging(True, ["logEvents"])
    fmu.terminate()
    fmu.freeInstance()
    return best, rec, tuple(int(g) for g in summary[-1])


def loop_arguments(doc: str, argv=None, seeds: int | None = None) -> tuple:
    """(args, scenario, steps) of a bench of one controller's loop: --scenario, --controller, --repeat
    (and --seeds, with its default, where given)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "fig09_step_stiffness.toml"))
    ap.add_argument("--controller", default="estimated_force")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs of each, interleaved; the fastest counts")
    if seeds is not None:
        ap.add_argument("--seeds", type=int, default=seeds, help="noise seeds each variant also runs with (untimed)")
    args = ap.parse_args(argv)
    sc = load(args.scenario)
    return args, sc, int(round(sc.duration / sc.dt))


def main(argv=None):
    args, sc, steps = loop_arguments(__doc__, argv)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path, loop, model = export_loop(sc, args.controller, Path(tmp) / "loop.fmu")
        build = time.perf_counter() - t0
        legacy_path = build_fmu(model, Path(tmp) / "legacy.fmu", extra_flags=LEGACY_EVAL)
        with blended_branches():
            blended_path, blended_loop, _ = export_loop(sc, args.controller, Path(tmp) / "blended.fmu")
        _, rec, loop_steps = _fmu_loop(path, loop.outputs, loop.start, sc.dt, steps, 1)
        with assembled(sc, args.controller) as cosim:
            cosim.run(10.0, progress=False)                      # warm-up
            result = cosim.run(sc.duration, progress=False)
            original = cosim.fmus[0].plant
            with CountingPlant(original.path) as counting:       # the plant's steps over one more run
                cosim.fmus[0].plant = counting
                cosim.run(sc.duration, progress=False)
                counting.fmu.setDebugLogging(True, ["logEvents"])
                counting.fmu.terminate()
                plant_steps = counting.summary
            cosim.fmus[0].plant = original
            # the path before: the master, its FMUs built with the legacy evaluation and both branches blended
            originals = [f.plant for f in cosim.fmus]
            with blended_branches():
                legacy_models = [resolve(p.md.modelName).compile() for p in originals]
            legacy_fmus = [FmuPlant(build_fmu(m, Path(tmp) / "master" / p.path.name, extra_flags=LEGACY_EVAL),
                                    p.instance_name) for m, p in zip(legacy_models, originals)]

            def run_master(fmus):
                for f, p in zip(cosim.fmus, fmus):
                    f.plant = p
                t0 = time.perf_counter()
                run = cosim.run(sc.duration, progress=False)
                return time.perf_counter() - t0, run

            best = dict.fromkeys(("master", "before", "loop", "legacy", "blended"), float("inf"))
            same_master = same_eval = same_blend = True
            for _ in range(args.repeat):          # interleaved: the machine's drift hits every one alike
                t, _ = run_master(originals)
                best["master"] = min(best["master"], t)
                t, run = run_master(legacy_fmus)
                best["before"] = min(best["before"], t)
                same_master &= bool(np.array_equal(run["x"], result["x"]))
                t, _, _ = _fmu_loop(path, loop.outputs, loop.start, sc.dt, steps, 1)
                best["loop"] = min(best["loop"], t)
                t, rec_legacy, _ = _fmu_loop(legacy_path, loop.outputs, loop.start, sc.dt, steps, 1)
                best["legacy"] = min(best["legacy"], t)
                same_eval &= bool(np.array_equal(rec_legacy, rec))
                t, rec_blended, _ = _fmu_loop(blended_path, blended_loop.outputs, blended_loop.start, sc.dt,
                                              steps, 1)
                best["blended"] = min(best["blended"], t)
                same_blend &= blended_loop.outputs == loop.outputs and bool(np.array_equal(rec_blended, rec))
            for f, p, q in zip(cosim.fmus, originals, legacy_fmus):
                f.plant = p
                q.close()
    master, fmu = best["master"], best["loop"]
    x = rec[:, loop.outputs.index("x_meas")]
    print(f"{sc.name}, {args.controller}: {steps} steps of {sc.dt * 1e3:.0f} ms, {len(loop.outputs)} signals recorded")
    print(f"  loop FMU build:              {build:8.1f} s (once)")
    print(f"  Python master:               {master:8.3f} s  ({master / steps * 1e6:6.1f} us/step)")
    print(f"  loop FMU, bare fmpy loop:    {fmu:8.3f} s  ({fmu / steps * 1e6:6.1f} us/step)")
    print(f"  ratio master/loop FMU:       {master / fmu:8.2f}x")
    for label, key, same in (("loop FMU, legacy evaluation:", "legacy", same_eval),
                             ("loop FMU, branches blended: ", "blended", same_blend)):
        print(f"  {label} {best[key]:8.3f} s: {best[key] / fmu:.2f}x the loop FMU's "
              f"({'bit for bit' if same else 'RESULTS DIFFER'})")
    print(f"  master, both before:         {best['before']:8.3f} s: the path before, {best['before'] / fmu:.2f}x the "
          f"loop FMU's time ({'bit for bit' if same_master else 'RESULTS DIFFER'} with the master now)")
    for who, (a, r, e) in (("master's plant FMU", plant_steps), ("loop FMU", loop_steps)):
        print(f"  {who + ':':27s} {a:8d} steps accepted, {r} rejected ({100 * r / (a + r):.1f} %), {e} events")
    dx = x - result["x_meas"]
    same = "bit for bit" if not np.any(dx) else f"first at t = {np.argmax(dx != 0) * sc.dt:g} s"
    print(f"  x_meas, loop FMU - master:   largest {np.max(np.abs(dx)):.3g} mm ({same}); tip x "
          f"{np.max(np.abs(rec[:, loop.outputs.index('x')] - result['x'])):.3g} mm")


if __name__ == "__main__":
    main()
