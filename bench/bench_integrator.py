"""The plant's integrator before and after its step-size control (docs/fmu.md, "Integrator"):
the SoftRobot FMU built twice, as it is and with -DSMAROBOT_SOLVER_LEGACY_STEP (the plain
err^-0.2 controller of earlier versions), each run as the plant of the Python master on a
scenario (default: Fig. 9 with the estimated-force controller; the same controller, estimator
and calibration for both). Prints, per build: the wall time of the run (the fastest of
--repeat, the builds interleaved), the plant's accepted and rejected internal steps and its
events (its own count, logged at fmi2Terminate), and the ratios legacy/new. Asserts nothing.

    python bench/bench_integrator.py [--scenario FILE] [--controller NAME] [--duration S] [--repeat N]
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

from smarobot.cosim.loop_fmu import assembled
from smarobot.cosim.plant import FmuPlant
from smarobot.cosim.scenario import load
from smarobot.fmu.build import build_fmu
from smarobot.models.catalog import resolve

ROOT = Path(__file__).resolve().parents[1]
LEGACY = "-DSMAROBOT_SOLVER_LEGACY_STEP"
SUMMARY = re.compile(r"after (\d+) steps \((\d+) rejected\), (\d+) events")


class CountingPlant(FmuPlant):
    """An FmuPlant that keeps the integrator's summary line of fmi2Terminate (logEvents)."""

    summary = None

    def _log(self, status, category, message, instance_name):
        found = SUMMARY.search(message)
        if found:
            self.summary = tuple(int(g) for g in found.groups())
        super()._log(status, category, message, instance_name)


def counts(cosim, plant: CountingPlant, duration: float) -> tuple:
    """(accepted, rejected, events) of the plant over one run of the master."""
    node = cosim.fmus[0]
    node.plant = plant
    cosim.run(duration, progress=False)
    plant.fmu.setDebugLogging(True, ["logEvents"])
    plant.fmu.terminate()
    return plant.summary


def timed(cosim, plant: CountingPlant, duration: float) -> float:
    cosim.fmus[0].plant = plant
    t0 = time.perf_counter()
    cosim.run(duration, progress=False)
    return time.perf_counter() - t0


def build_both(folder: Path, name: str) -> dict:
    """{"new": path, "legacy": path}: the plant's catalog diagram built with and without the switch."""
    model = resolve(name).compile()
    return {"new": build_fmu(model, folder / "new" / f"{name}.fmu"),
            "legacy": build_fmu(model, folder / "legacy" / f"{name}.fmu", extra_flags=(LEGACY,))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "fig09_step_stiffness.toml"))
    ap.add_argument("--controller", default="estimated_force")
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs of each build; the fastest counts")
    args = ap.parse_args(argv)
    sc = load(args.scenario)
    duration = args.duration or sc.duration
    with tempfile.TemporaryDirectory() as tmp, assembled(sc, args.controller) as cosim:
        original = cosim.fmus[0].plant
        paths = build_both(Path(tmp), original.md.modelName)
        plants = {k: CountingPlant(p) for k, p in paths.items()}
        try:
            found = {k: counts(cosim, plant, duration) for k, plant in plants.items()}
            for plant in plants.values():
                plant.close()
            plants = {k: CountingPlant(p) for k, p in paths.items()}          # fresh instances to time
            walls = {k: float("inf") for k in plants}
            for _ in range(args.repeat):
                for k, plant in plants.items():
                    walls[k] = min(walls[k], timed(cosim, plant, duration))
        finally:
            for plant in plants.values():
                plant.close()
            cosim.fmus[0].plant = original
    steps = int(round(duration / sc.dt))
    print(f"{sc.name}, {args.controller}: {duration:g} s in {steps} steps of {sc.dt * 1e3:.0f} ms, the plant's "
          f"integrator at its defaults (Python master, best of {args.repeat})")
    print(f"{'build':8s} {'wall [s]':>9s} {'accepted':>9s} {'rejected':>9s} {'rejected %':>11s} {'attempts':>9s} "
          f"{'events':>7s}")
    for k in ("legacy", "new"):
        a, r, e = found[k]
        print(f"{k:8s} {walls[k]:9.3f} {a:9d} {r:9d} {100 * r / (a + r):10.1f}% {a + r:9d} {e:7d}")
    (a0, r0, _), (a1, r1, _) = found["legacy"], found["new"]
    print(f"ratio legacy/new: wall {walls['legacy'] / walls['new']:.2f}x, rejected steps {r0 / max(r1, 1):.2f}x, "
          f"attempts {(a0 + r0) / (a1 + r1):.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
