"""The loop as SSP (cosim/ssp.py) on the whole of a scenario, every registry controller: the plant's
x from libcosim and from fmpy running the exported archive against `smarobot run`'s master, and the
wall times as ratios to the master's.

    python bench/bench_ssp.py [SCENARIO.toml] [--controllers estimated_force,tde,pi]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from support.ssp import difference, fmpy_ssp, libcosim_ssp  # noqa: E402

from smarobot.controllers import REGISTRY  # noqa: E402
from smarobot.cosim.runner import run_scenario  # noqa: E402
from smarobot.cosim.scenario import load  # noqa: E402
from smarobot.cosim.ssp import export_ssp  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "fig09_step_stiffness.toml"))
    ap.add_argument("--controllers", default=",".join(REGISTRY))
    args = ap.parse_args()
    base = load(args.scenario)
    print(f"{base.name}: {base.duration:g} s, dt {base.dt:g} s, delay {base.delay:g} s (SSP step {base.delay / 2:g} s)")
    print(f"{'controller':16} {'importer':9} {'RMS [mm]':>10} {'max [mm]':>10} {'wall [s]':>9} {'/ master':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for controller in args.controllers.split(","):
            sc = base.replace(controllers=(controller,), metrics=())
            t0 = time.perf_counter()
            path, loop = export_ssp(sc, controller, Path(tmp) / f"{controller}.ssp")
            built = time.perf_counter() - t0
            run_scenario(sc, progress=False)                  # the calibration cached: the run below is the loop's
            t0 = time.perf_counter()
            x = run_scenario(sc, progress=False)[0].result["x"]
            master = time.perf_counter() - t0
            print(f"{controller:16} {'master':9} {'':>10} {'':>10} {master:9.2f} {1:9.2f}   (SSP built in {built:.0f} s)")
            for name, runner in (("libcosim", libcosim_ssp), ("fmpy", fmpy_ssp)):
                t0 = time.perf_counter()
                got = runner(path, sc.duration, sc.dt, loop.step, ["x"])["x"]
                wall = time.perf_counter() - t0
                rms, peak = difference(got, x)
                print(f"{controller:16} {name:9} {rms:10.2e} {peak:10.2e} {wall:9.2f} {wall / master:9.2f}", flush=True)


if __name__ == "__main__":
    main()
