"""What a looser integration tolerance would buy the studies: the Fig. 9 loop FMU (estimated
force, 460 s, 9200 steps of 50 ms) run at the plant's default tolerances (solver.rtol 1e-6,
solver.atol 1e-9) and at looser pairs up to the loosest the FMU accepts (atol 1e-6: above it the
SMA-2 reversal state, resolved to its 1 mK width, fires spurious reversals; fmu/layout.py), every
run interleaved with the others, the fastest of each counting. For each pair: the wall time and
its ratio to the default's, the integrator's attempts (accepted + rejected) and events from its
own count, and how far the closed loop's tip x moves from the default run (RMS and largest, mm).
With --seeds N each pair also runs with the loop's noise seeds shifted by 1 .. N-1 (untimed), and
the range of its events over the N seeds is printed: what the noise draw alone does to them.

The closed loop with its ADC and PWM quantisers is not a measure of the integration error (any
change of the integration moves it as a new noise draw does; docs/fmu.md, "What a looser
tolerance would buy"); bench/bench_accuracy.py measures that error on the plant alone. Asserts
nothing.

    python bench/bench_tolerance.py [--repeat 3] [--seeds 1]
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from smarobot.cosim.loop_fmu import export_loop

from bench_loop_fmu import _fmu_loop, loop_arguments

PAIRS = [(1e-6, 1e-9), (1e-6, 1e-8), (1e-6, 1e-7), (1e-5, 1e-8), (1e-4, 1e-7), (1e-3, 1e-7), (1e-3, 1e-6)]


def main(argv=None):
    args, sc, steps = loop_arguments(__doc__, argv, seeds=1)
    with tempfile.TemporaryDirectory() as tmp:
        path, loop, _ = export_loop(sc, args.controller, Path(tmp) / "loop.fmu")
        ix = loop.outputs.index("x")
        seeds = {v.name: float(v.start) for v in read_model_description(str(path)).modelVariables
                 if v.name.endswith(".seed")}                       # the sensors' noise seeds
        best, counts, x, events = {}, {}, {}, {}
        for _ in range(args.repeat):
            for rtol, atol in PAIRS:
                start = dict(loop.start, **{"solver.rtol": rtol, "solver.atol": atol})
                t, rec, n = _fmu_loop(path, loop.outputs, start, sc.dt, steps, 1)
                best[rtol, atol] = min(best.get((rtol, atol), np.inf), t)
                counts[rtol, atol], x[rtol, atol] = n, rec[:, ix]
        for pair in PAIRS:
            events[pair] = [counts[pair][2]]
            for shift in range(1, args.seeds):
                start = dict(loop.start, **{k: v + shift for k, v in seeds.items()},
                             **{"solver.rtol": pair[0], "solver.atol": pair[1]})
                events[pair].append(_fmu_loop(path, loop.outputs, start, sc.dt, steps, 1)[2][2])
    ref = PAIRS[0]
    print(f"{sc.name}, {args.controller}: {steps} steps of {sc.dt * 1e3:.0f} ms, best of {args.repeat} interleaved"
          + (f"; events over {args.seeds} noise seeds ({', '.join(seeds)} shifted by 0-{args.seeds - 1})"
             if args.seeds > 1 else ""))
    print("  rtol   atol   |  wall [s]  speed-up | attempts  events | tip x from the default: RMS, largest [mm]")
    for pair in PAIRS:
        accepted, rejected, n_events = counts[pair]
        d = x[pair] - x[ref]
        over = f" | over the seeds {min(events[pair])}-{max(events[pair])}" if args.seeds > 1 else ""
        print(f"  {pair[0]:5.0e}  {pair[1]:5.0e} | {best[pair]:8.3f}  {best[ref] / best[pair]:7.2f}x | "
              f"{accepted + rejected:8d}  {n_events:6d} | {np.sqrt(np.mean(d ** 2)):.3g}, {np.max(np.abs(d)):.3g}{over}")


if __name__ == "__main__":
    main()
