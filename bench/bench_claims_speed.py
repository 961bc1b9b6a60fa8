"""`smarobot claims` on the Python master against each loop as its loop FMU (cosim/loop_run.py),
in the same run on the same machine: the wall time of a small sample (the nominal configuration
and --samples drawn ones) each way, their ratio, the projection to the default 200
configurations, and how far the two agree (every claim's outcome per configuration, the largest
metric difference, and the largest in units of the metric's tie band). The loop FMUs are built
(or found in build/loops/) first and timed apart: they are built once per loop structure and
kept. Prints the load average beside every timing; asserts nothing.

    python bench/bench_claims_speed.py [--samples 4] [--workers 2]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

from smarobot.study.claims import CLAIMS, evaluate
from smarobot.study.claims_study import DEFAULT_SAMPLES, run_claims

ROOT = Path(__file__).resolve().parents[1]


def load() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def _pairs(a, b, path=()):
    """(path, value a, value b) of every number of two nested summaries."""
    if isinstance(a, dict):
        for k in a:
            yield from _pairs(a[k], b.get(k) if isinstance(b, dict) else None, path + (k,))
    elif isinstance(a, (list, tuple)):
        for i, x in enumerate(a):
            yield from _pairs(x, b[i] if isinstance(b, (list, tuple)) and i < len(b) else None, path + (i,))
    elif isinstance(a, float):
        yield path, a, b


def agreement(master, fast) -> dict:
    """Outcomes and metrics of two ClaimsStudy runs of the same sample."""
    outcomes = same = 0
    differ = []
    for c in CLAIMS:
        for rm, rf in zip([master.nominal] + master.results, [fast.nominal] + fast.results):
            om, of = evaluate(c, rm[c.study])["outcome"], evaluate(c, rf[c.study])["outcome"]
            outcomes += 1
            same += om == of
            if om != of:
                differ.append((c.id, om, of))
    worst, worst_band = (0.0, None), (0.0, None)
    for rm, rf in zip([master.nominal] + master.results, [fast.nominal] + fast.results):
        for study, tm in rm.items():
            tf = rf[study]
            if "runs" not in tm or "runs" not in tf:
                continue
            for controller, sm in tm["runs"].items():
                sf = tf["runs"][controller]
                for path, a, b in _pairs(sm["metrics"], sf["metrics"]):
                    if b is None or (math.isinf(a) and a == b) or (math.isnan(a) and math.isnan(b)):
                        continue
                    d = abs(a - b)
                    where = f"{study} {controller} {'/'.join(map(str, path))}"
                    if not d <= worst[0]:
                        worst = (d, f"{where}: master {a:.9g}, loop FMU {b:.9g}")
                    band = sm.get("ties", {}).get(path[0])
                    band = band[path[1]] if isinstance(band, list) and len(path) > 1 else band
                    band = band.get("band") if isinstance(band, dict) else band
                    if isinstance(band, float) and band > 0 and not d / band <= worst_band[0]:
                        worst_band = (d / band, where)
    errors = sum("error" in t for st in (master, fast) for r in [st.nominal] + st.results for t in r.values())
    return {"outcomes": outcomes, "same": same, "differ": differ, "worst": worst, "worst_band": worst_band,
            "errors": errors}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=4, help="drawn configurations (default 4)")
    ap.add_argument("--workers", type=int, default=None, help="Dask workers (default: the cores)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    os.chdir(ROOT)                                  # build/ and scenarios/ of the repository
    kw = dict(samples=args.samples, seed=args.seed, workers=args.workers, progress=False)
    print(f"smarobot claims --samples {args.samples}: {args.samples + 1} configurations x 6 studies")
    t0 = time.perf_counter()
    first = run_claims(fast=True, **kw)             # builds the loop FMUs that build/loops/ lacks
    cold = time.perf_counter() - t0
    print(f"  loop FMU, first run (builds included): {cold:7.1f} s  ({load()})")
    t0 = time.perf_counter()
    master = run_claims(fast=False, **kw)
    wall_master = time.perf_counter() - t0
    print(f"  Python master:                         {wall_master:7.1f} s  ({load()})")
    t0 = time.perf_counter()
    fast = run_claims(fast=True, **kw)
    wall_fast = time.perf_counter() - t0
    print(f"  loop FMU (built):                      {wall_fast:7.1f} s  ({load()})")
    print(f"  ratio master / loop FMU:               {wall_master / wall_fast:7.2f}x   on {master.workers} workers")
    per = {k: w / (args.samples + 1) for k, w in (("master", wall_master), ("fast", wall_fast))}
    print(f"  projected to --samples {DEFAULT_SAMPLES} ({DEFAULT_SAMPLES + 1} configurations, linear): "
          f"master {per['master'] * (DEFAULT_SAMPLES + 1):.0f} s, loop FMU {per['fast'] * (DEFAULT_SAMPLES + 1):.0f} s")
    a = agreement(master, fast)
    print(f"  claims' outcomes equal in {a['same']} of {a['outcomes']} (claim, configuration) pairs"
          + (f"; differ: {a['differ']}" if a["differ"] else ""))
    print(f"  largest metric difference: {a['worst'][0]:.3g} ({a['worst'][1]})")
    print(f"  largest in tie bands:      {a['worst_band'][0]:.3g} of a band ({a['worst_band'][1]})")
    print(f"  task errors: {a['errors']}; the first loop-FMU run equal to the second: "
          f"{first.results == fast.results and first.nominal == fast.nominal}")


if __name__ == "__main__":
    main()
