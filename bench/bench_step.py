"""Cost of one co-simulation step: the FMU against the Python reference simulator.

For each model: the median wall time of one communication step of the compiled FMU
(fmi2DoStep through fmpy's ctypes binding) and of the reference simulator over the
same interval at the same tolerances, and their ratio. Target: the FMU at least 100x
faster than the reference. Prints; asserts nothing.

    python bench/bench_step.py [--steps N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from support.fmi import Instance  # noqa: E402

from smarobot.fmu.build import build_fmu  # noqa: E402
from smarobot.models.examples import VanDerPol  # noqa: E402
from smarobot.models.reference import ReferenceSimulator  # noqa: E402

RTOL, ATOL = 1e-6, 1e-9
CASES = [("VanDerPol", VanDerPol, 0.01)]


def median_step_cost(step, n: int, h: float) -> float:
    """Median seconds per call of step(t, h) over n calls, in batches of 10."""
    costs, t = [], 0.0
    for _ in range(n // 10):
        t0 = time.perf_counter()
        for _ in range(10):
            step(t, h)
            t += h
        costs.append((time.perf_counter() - t0) / 10)
    return statistics.median(costs)


def bench(name, diagram_cls, h, steps, folder):
    model = diagram_cls().compile()
    path = build_fmu(model, Path(folder) / f"{name}.fmu")
    inst = Instance(path, "cs").initialize({"solver.rtol": RTOL, "solver.atol": ATOL})
    do_step, comp = inst.fmu.fmi2DoStep, inst.fmu.component
    fmu_cost = median_step_cost(lambda t, dt: do_step(comp, t, dt, 1), steps, h)
    inst.free()
    ref = ReferenceSimulator(model, rtol=RTOL, atol=ATOL)
    ref.initialize()
    ref_cost = median_step_cost(lambda t, dt: ref.step(dt), max(steps // 10, 50), h)
    # the integrators alone: the whole default run as one step
    stop = model.experiment["stop_time"]
    inst = Instance(path, "cs").initialize({"solver.rtol": RTOL, "solver.atol": ATOL})
    t0 = time.perf_counter()
    inst.fmu.doStep(0.0, stop)
    fmu_run = time.perf_counter() - t0
    inst.free()
    ref = ReferenceSimulator(model, rtol=RTOL, atol=ATOL)
    ref.initialize()
    t0 = time.perf_counter()
    ref.step(stop)
    ref_run = time.perf_counter() - t0
    return fmu_cost, ref_cost, stop, fmu_run, ref_run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="FMU steps to time (the reference gets a tenth)")
    args = ap.parse_args(argv)
    print(f"one co-simulation step, rtol={RTOL:g}, atol={ATOL:g}; median of batches of 10 steps")
    print(f"{'model':12s} {'step':>7s} {'FMU':>11s} {'reference':>11s} {'ratio':>9s}  target >= 100x")
    with tempfile.TemporaryDirectory() as folder:
        for name, cls, h in CASES:
            fmu_cost, ref_cost, stop, fmu_run, ref_run = bench(name, cls, h, args.steps, folder)
            ratio = ref_cost / fmu_cost
            print(f"{name:12s} {h * 1e3:5.0f}ms {fmu_cost * 1e6:9.2f}us {ref_cost * 1e6:9.1f}us {ratio:8.0f}x  "
                  f"{'met' if ratio >= 100 else 'NOT met'}")
            print(f"{'':12s} {stop:5.0f} s {fmu_run * 1e3:9.3f}ms {ref_run * 1e3:9.1f}ms {ref_run / fmu_run:8.0f}x  "
                  f"(the whole run as one step: integrator cost alone)")


if __name__ == "__main__":
    main()
