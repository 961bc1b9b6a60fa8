"""Convergence of the CoSimulation integrator with its tolerance, events included.

SoftRobot over 500 s of seeded random inputs (V_sma2 in [0, 6] V and i_sma3 in [0, 1.5] A,
piecewise constant, each held 1-20 s), communication step 0.05 s, run at rtol = 1e-3 ... 1e-9
(atol = 1e-3 rtol) and once at rtol = 1e-12 as the reference. For each tolerance: the wall
time of the run, the largest error of the tip position x against the reference over all
communication points [mm], the events fired and the internal steps (from the FMU's own
count). Also the 99th percentile of the error over the run: the bulk of the trajectory, apart
from its worst instants. Target: the error falls about a decade per decade of rtol from 1e-4
to 1e-9 and the event count does not depend on the tolerance (no chatter at loose tolerances,
no events that only tight ones resolve). Prints; asserts nothing.

The plant is the SMA-2 tendon with rate-independent hysteresis and return-point memory
(models/actuator.TendonPhase): a stop on theta = T2 - sigma2/C, a reversal when theta has
retreated by reversal_width = 1 mK, a 4-deep stack of reversal points. What makes it converge
(docs/fmu.md, "Accuracy"): the tendon's slack is a smooth toe, not a taut/slack event (the
robot's rest sat on that event's kink and bounced taut/slack at every return to rest, one
event per crossing down to 1e-11 mm, more the tighter the tolerance); the kinks of d xi2/dt at
the ends of the active bands are events, and at the far end xi2 is set to the end of its
branch (a pure phase missed by the integration error stayed missed); the state at an event
comes from a fresh step to it, not from the dense output of the step across its kink. The
event count is then the same at every tolerance. What is left of the scatter in the ratios
comes from the SMA-3 kinks (the ends of its bands and its heating/cooling switch), which mark no
event: with i_sma3 held at 0 (--no-sma3) the ratios are about 10 throughout.

    python bench/bench_accuracy.py [--seed N] [--stop SECONDS] [--no-sma3]
"""

from __future__ import annotations

import argparse
import re
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from smarobot.fmu.build import build_fmu
from smarobot.cosim.plant import callbacks
from smarobot.models.soft_robot import SoftRobot

STEP = 0.05
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
REFERENCE_RTOL = 1e-12


def schedule(seed: int, stop: float, sma3: bool = True) -> list:
    """[(time, V_sma2, i_sma3)], each held 1-20 s; times on the communication grid (i_sma3 = 0 if not sma3)."""
    rng, t, rows = np.random.default_rng(seed), 0.0, []
    while t < stop:
        v, i = rng.uniform(0.0, 6.0), rng.uniform(0.0, 1.5)     # drawn either way: the same V_sma2 schedule
        rows.append((round(t / STEP) * STEP, v, i if sma3 else 0.0))
        t += rng.uniform(1.0, 20.0)
    return rows


def run(unzipped: str, md, rtol: float, rows: list, stop: float, count: bool) -> tuple:
    """(wall time, x at every communication point, events, steps, rejected steps)."""
    vr = {v.name: v.valueReference for v in md.modelVariables}
    messages = []
    cb = callbacks(lambda status, category, text, name: messages.append(text))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate(callbacks=cb, loggingOn=False)
    if count:   # only the summary at fmi2Terminate is wanted; logEvents also logs each event, so time it apart
        fmu.setDebugLogging(True, ["logEvents"])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr["solver.rtol"], vr["solver.atol"]], [rtol, 1e-3 * rtol])
    fmu.exitInitializationMode()
    vin, vx = [vr["V_sma2"], vr["i_sma3"]], [vr["x"]]
    n = int(round(stop / STEP))
    x = np.empty(n)
    j = 0
    start = time.perf_counter()
    for k in range(n):
        t = k * STEP
        while j < len(rows) and rows[j][0] <= t + 1e-9:
            fmu.setReal(vin, list(rows[j][1:]))
            j += 1
        fmu.doStep(t, STEP)
        x[k] = fmu.getReal(vx)[0]
    wall = time.perf_counter() - start
    fmu.terminate()
    fmu.freeInstance()
    events = steps = rejected = None
    for text in messages:
        m = re.search(r"after (\d+) steps \((\d+) rejected\), (\d+) events", text)
        if m:
            steps, rejected, events = (int(g) for g in m.groups())
    return wall, x, events, steps, rejected


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--stop", type=float, default=500.0)
    ap.add_argument("--no-sma3", action="store_true", help="hold i_sma3 at 0: the SMA-2 tendon alone")
    args = ap.parse_args(argv)
    rows = schedule(args.seed, args.stop, sma3=not args.no_sma3)
    with tempfile.TemporaryDirectory() as folder:
        path = build_fmu(SoftRobot(), Path(folder) / "SoftRobot.fmu")
        md = read_model_description(str(path))
        unzipped = extract(str(path), unzipdir=str(Path(folder) / "unzipped"))
        _, x_ref, ev_ref, _, _ = run(unzipped, md, REFERENCE_RTOL, rows, args.stop, count=True)
        print(f"SoftRobot, {args.stop:g} s of random inputs (seed {args.seed}, {len(rows)} input changes), "
              f"step {STEP} s, atol = 1e-3 rtol; reference rtol {REFERENCE_RTOL:g} ({ev_ref} events)")
        print(f"{'rtol':>7s} {'time [s]':>9s} {'max |x - x_ref| [mm]':>21s} {'ratio':>6s} {'p99 [mm]':>9s} "
              f"{'ratio':>6s} {'events':>7s} {'steps':>8s} {'rejected':>9s}")
        previous = previous99 = None
        for rtol in RTOLS:
            wall, x, _, _, _ = run(unzipped, md, rtol, rows, args.stop, count=False)
            _, _, events, steps, rejected = run(unzipped, md, rtol, rows, args.stop, count=True)
            err = float(np.max(np.abs(x - x_ref)))
            err99 = float(np.quantile(np.abs(x - x_ref), 0.99))
            ratio = f"{previous / err:6.1f}" if previous and err > 0 else "      "
            ratio99 = f"{previous99 / err99:6.1f}" if previous99 and err99 > 0 else "      "
            print(f"{rtol:7.0e} {wall:9.3f} {err:21.3e} {ratio} {err99:9.2e} {ratio99} {events:7d} {steps:8d} "
                  f"{rejected:9d}")
            previous, previous99 = err, err99
        print("ratio: error at the previous (10x looser) rtol / error here; target about 10 from 1e-4 to 1e-9")


if __name__ == "__main__":
    main()
