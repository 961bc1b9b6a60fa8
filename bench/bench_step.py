"""Cost of one co-simulation step: the FMU against the Python reference simulator.

For each model: the median wall time of one communication step of the compiled FMU
(fmi2SetReal + fmi2DoStep through fmpy's ctypes binding) and of the reference simulator
over the same steps of the same run at the same tolerances, and their ratio. For the
plant also the wall time of a whole 500 s open-loop run. Targets: the FMU at least 100x
faster than the reference; the 500 s plant run well under 0.5 s. Prints; asserts nothing.

    python bench/bench_step.py [--steps N]
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import statistics
import subprocess
import tempfile
import time
import zipfile
from pathlib import Path

import fmpy

from smarobot.fmu.build import build_fmu
from smarobot.cosim.plant import FmuPlant
from smarobot.models.examples import VanDerPol
from smarobot.models.reference import ReferenceSimulator
from smarobot.models.soft_robot import SoftRobot

RTOL, ATOL = 1e-6, 1e-9


def plant_inputs(t: float) -> dict:
    """An open-loop run that crosses both hysteresis loops: SMA-2 voltage steps, SMA-3 pulses."""
    v = (0.0, 4.4, 3.6, 4.6, 3.2)[int(t // 100) % 5]
    return {"V_sma2": v, "i_sma3": 1.2 if 50 <= t % 200 < 70 else 0.0}


CASES = [  # name, diagram, communication step, inputs(t), stop time of the whole run
    ("VanDerPol", VanDerPol, 0.01, None, 20.0),
    ("SoftRobot", SoftRobot, 0.05, plant_inputs, 500.0),
]


def fmu_runner(plant: FmuPlant, inputs):
    """set inputs + doStep straight through ctypes (no per-call list conversions)."""
    fmu, comp = plant.fmu, plant.fmu.component
    if inputs is None:
        return lambda t, h: fmu.fmi2DoStep(comp, t, h, 1)
    names = list(inputs(0.0))
    vrs = (ctypes.c_uint * len(names))(*[plant.vr[n] for n in names])
    vals = (ctypes.c_double * len(names))()

    def step(t, h):
        for j, v in enumerate(inputs(t).values()):
            vals[j] = v
        fmu.fmi2SetReal(comp, vrs, len(names), vals)
        fmu.fmi2DoStep(comp, t, h, 1)
    return step


def c_step_cost(path: Path, h: float, n: int, start: dict, vr: dict, folder: str) -> float | None:
    """Seconds per fmi2DoStep measured by bench/step_driver.c (no Python in the loop)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if not cc:
        return None
    driver = Path(folder) / "step_driver"
    if not driver.exists():
        headers = Path(fmpy.__file__).parent / "c-code"
        subprocess.run([cc, "-O2", "-I", str(headers), "-o", str(driver),
                        str(Path(__file__).parent / "step_driver.c"), "-ldl"], check=True)
    unzipped = Path(folder) / path.stem
    zipfile.ZipFile(path).extractall(unzipped)
    lib, = (unzipped / "binaries").glob("*/*.so")
    guid = fmpy.read_model_description(str(path)).guid
    out = subprocess.run([str(driver), str(lib), guid, repr(h), str(n),
                          *(f"{vr[k]}={v!r}" for k, v in start.items())], capture_output=True, text=True, check=True)
    return float(out.stdout) * 1e-9


def median_cost(step, t0: float, n: int, h: float) -> float:
    """Median seconds per step over n steps from t0, in batches of 10."""
    costs, t = [], t0
    for _ in range(n // 10):
        start = time.perf_counter()
        for _ in range(10):
            step(t, h)
            t += h
        costs.append((time.perf_counter() - start) / 10)
    return statistics.median(costs)


def bench(name, cls, h, inputs, stop, steps, folder):
    model = cls().compile()
    path = build_fmu(model, Path(folder) / f"{name}.fmu")
    tol = {"solver.rtol": RTOL, "solver.atol": ATOL}
    n_run = int(round(stop / h))
    with FmuPlant(path) as plant:
        vr = plant.vr
        plant.reset(tol)
        fmu_cost = median_cost(fmu_runner(plant, inputs), 0.0, min(steps, n_run), h)
        plant.reset(tol)
        step = fmu_runner(plant, inputs)
        start = time.perf_counter()
        for k in range(n_run):
            step(k * h, h)
        fmu_run = time.perf_counter() - start
    ref = ReferenceSimulator(model, rtol=RTOL, atol=ATOL)
    ref.initialize()

    def ref_step(t, dt):
        for k, v in (inputs(t) if inputs else {}).items():
            ref.set(k, v)
        ref.step(dt)
    ref_cost = median_cost(ref_step, 0.0, max(min(steps, n_run) // 10, 50), h)
    ref_run = None
    if n_run * ref_cost < 5.0:           # the whole run in the reference too, if it takes seconds only
        ref.reset()
        ref.initialize()
        start = time.perf_counter()
        for k in range(n_run):
            ref_step(k * h, h)
        ref_run = time.perf_counter() - start
    c_cost = c_step_cost(path, h, min(steps, n_run), tol, vr, folder) if inputs is None else None
    return fmu_cost, c_cost, ref_cost, fmu_run, ref_run, n_run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="FMU steps to time (the reference gets a tenth)")
    args = ap.parse_args(argv)
    print(f"one co-simulation step (set inputs + doStep), rtol={RTOL:g}, atol={ATOL:g}; median of batches of 10")
    print(f"{'model':10s} {'step':>6s} {'FMU':>10s} {'reference':>11s} {'ratio':>7s}  target >= 100x")
    runs = []
    with tempfile.TemporaryDirectory() as folder:
        for name, cls, h, inputs, stop in CASES:
            fmu_cost, c_cost, ref_cost, fmu_run, ref_run, n_run = bench(name, cls, h, inputs, stop, args.steps,
                                                                        folder)
            ratio = ref_cost / fmu_cost
            print(f"{name:10s} {h * 1e3:4.0f}ms {fmu_cost * 1e6:8.2f}us {ref_cost * 1e6:9.1f}us {ratio:6.0f}x  "
                  f"{'met' if ratio >= 100 else 'NOT met'}  (from Python through ctypes)")
            if c_cost:
                print(f"{'':10s} {'':6s} {c_cost * 1e6:8.2f}us {'':11s} {ref_cost / c_cost:6.0f}x  "
                      f"{'met' if ref_cost / c_cost >= 100 else 'NOT met'}  (from a C importer: the FMU's own cost)")
            runs.append((name, stop, n_run, fmu_run, ref_run))
    print()
    for name, stop, n_run, fmu_run, ref_run in runs:
        line = f"whole run: {name} {stop:g} s in {n_run} steps: {fmu_run * 1e3:.1f} ms"
        if ref_run:
            line += f" (reference {ref_run * 1e3:.0f} ms, {ref_run / fmu_run:.0f}x)"
        if name == "SoftRobot":
            line += f"  (target < 500 ms: {'met' if fmu_run < 0.5 else 'NOT met'}, {0.5 / fmu_run:.0f}x margin)"
        print(line)


if __name__ == "__main__":
    main()
