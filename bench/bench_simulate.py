"""`smarobot simulate` against `fmpy simulate` on the plant FMU, each as a fresh command (start-up
included), at fmpy's default output interval and at the FMU's step (0.05 s: smarobot's default).
Target: `smarobot simulate --no-plot` within 2x `fmpy simulate` at the same settings; the plot
is reported apart. Prints the median of a few runs and the ratios; asserts nothing.

    python bench/bench_simulate.py [--repeat N]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from smarobot.cosim import cache

BIN = Path(sys.executable).parent


def wall(cmd: list, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    fmu = str(cache.fmu_for("SoftRobot", "bench"))
    with tempfile.TemporaryDirectory() as tmp:
        csv = str(Path(tmp) / "fmpy.csv")
        fmpy = [str(BIN / "fmpy"), "simulate", fmu, "--output-file", csv]
        ours = [str(BIN / "smarobot"), "simulate", fmu, "-o", tmp]
        rows = {
            "fmpy simulate (its default interval, 0.8 s)": wall(fmpy, args.repeat),
            "fmpy simulate --output-interval 0.05": wall(fmpy + ["--output-interval", "0.05"], args.repeat),
            "smarobot simulate --step 0.8 --no-plot": wall(ours + ["--step", "0.8", "--no-plot"], args.repeat),
            "smarobot simulate --no-plot (0.05 s)": wall(ours + ["--no-plot"], args.repeat),
            "smarobot simulate (0.05 s, with the plot)": wall(ours, args.repeat),
        }
    for name, t in rows.items():
        print(f"{name:45s} {t:6.2f} s")
    names = list(rows)
    print(f"ratio at 0.8 s, no plot:  {rows[names[2]] / rows[names[0]]:.2f}x fmpy")
    print(f"ratio at 0.05 s, no plot: {rows[names[3]] / rows[names[1]]:.2f}x fmpy")
    print(f"ratio at 0.05 s, plot:    {rows[names[4]] / rows[names[1]]:.2f}x fmpy (the PNG: "
          f"{rows[names[4]] - rows[names[3]]:.2f} s)")


if __name__ == "__main__":
    main()
