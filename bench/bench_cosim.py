"""Co-simulation steps per second: the master with the estimated-force controller on fig09,
against a bare fmpy setReal/doStep/getReal loop over the same FMU, inputs and steps.
Targets: the master (controller included) at most 3x the bare loop per step; `smarobot run
--all` under 60 s on 2 cores. Prints; asserts nothing.

    python bench/bench_cosim.py [--skip-all]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from smarobot.cosim.plant import FmuPlant
from smarobot.cosim import assembly, cache
from smarobot.cosim.master import fmu_node
from smarobot.cosim.scenario import load

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-all", action="store_true", help="do not time `smarobot run --all`")
    args = ap.parse_args(argv)
    sc = load(ROOT / "scenarios" / "fig09_step_stiffness.toml").replace(controllers=("estimated_force",))
    plant_path = cache.fmu_for(sc.plant.fmu, "bench")
    model_path = cache.fmu_for("StiffnessModel", "bench")
    with FmuPlant(plant_path) as plant, FmuPlant(model_path, instance_name="estimator") as model:
        start = assembly.plant_start_values(sc, sc.loops[0], plant)
        cal = cache.calibration(plant, start, False)
        estimator = fmu_node("estimator", model, {"i_sma3": "i_sma3"}, {"S_b": "S_b_est"})
        cosim = assembly.assemble(sc.loops[0], sc, plant, start, cal, [estimator])
        cosim.run(10.0, progress=False)                     # warm-up
        t0 = time.perf_counter()
        result = cosim.run(sc.duration, progress=False)
        master = time.perf_counter() - t0
        steps = len(result.time) - 1
        voltages = result["V_sma2"]
        # the bare loop: fmpy's own wrappers, the same FMU, inputs and steps, no controller
        fmu, vr = plant.fmu, plant.vr
        plant.reset(start)
        outs = [vr[n] for n in ("V_sensor", "R3", "x")]
        t0 = time.perf_counter()
        for k in range(steps):
            fmu.setReal([vr["V_sma2"]], [voltages[k]])
            fmu.doStep(k * sc.dt, sc.dt)
            fmu.getReal(outs)
        bare = time.perf_counter() - t0
    print(f"fig09, estimated-force controller, {steps} steps of {sc.dt * 1e3:.0f} ms")
    print(f"  master + controller: {steps / master:10.0f} steps/s  ({master / steps * 1e6:6.1f} us/step)")
    print(f"  bare fmpy loop:      {steps / bare:10.0f} steps/s  ({bare / steps * 1e6:6.1f} us/step)")
    ratio = master / bare
    print(f"  ratio master/bare:   {ratio:10.2f}x            target <= 3x: {'met' if ratio <= 3 else 'NOT met'}")
    if not args.skip_all:
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "run", "--all", "--quiet", "-o", out],
                           cwd=ROOT, check=True, capture_output=True)
            wall = time.perf_counter() - t0
        print(f"smarobot run --all: {wall:.1f} s (FMUs and calibration cached)   target < 60 s: "
              f"{'met' if wall < 60 else 'NOT met'}")


if __name__ == "__main__":
    main()
