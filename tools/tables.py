"""Our metrics printed beside the paper's."""

from __future__ import annotations

import math

from smarobot.cosim.metrics import MEAS, POSITION_KINDS


def format_table(sc, runs: list) -> list[str]:
    """Our metrics with the paper's beside them: one row per metric (on the true position x), ours | paper
    per controller, and a row of the same metric on the sensor's reading x_meas, the paper's beside it too."""
    unit = {"rms_error": "mm", "max_min_error": "mm", "settling_time": "s", "stiffness_error": "1e-6 N m2"}

    def fmt(v):
        if v is None:
            return "-"
        if isinstance(v, list):
            return "/".join(f"{x:.2f}" for x in v)       # on x the errors are tenths of a mm
        return "never" if v == math.inf else f"{v:.2f}"

    width = max([34] + [len(m.name) + len(MEAS) + 5 for m in sc.metrics])
    head = f"{'metric':{width}s}" + "".join(f" {r.controller + ' (ours | paper)':>32s}" for r in runs)
    lines = [f"{sc.name}: {sc.title}", head]
    for m in sc.metrics:
        for name in (m.name, m.name + MEAS) if m.kind in POSITION_KINDS else (m.name,):
            row = f"{name + ' [' + unit[m.kind] + ']':{width}s}"
            for r in runs:
                row += f" {fmt(r.metrics.get(name)) + ' | ' + fmt(m.paper.get(r.controller)):>32s}"
            lines.append(row)
    return lines
