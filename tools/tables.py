"""Our metrics printed beside the paper's."""

from __future__ import annotations

import math

from smarobot.cosim.metrics import MEAS, POSITION_KINDS, UNITS


def format_table(sc, runs: list) -> list[str]:
    """Our metrics with the paper's beside them: one row per metric (on the true position x), ours | paper
    per controller, and a row of the same metric on the sensor's reading x_meas, the paper's beside it too."""
    def fmt(v):
        if v is None:
            return "-"
        if isinstance(v, list):
            return "/".join(f"{x:.2f}" for x in v)       # on x the errors are tenths of a mm
        return "never" if v == math.inf else f"{v:.2f}"

    heads = [f"{r.controller} (ours | paper)" for r in runs]
    rows = []                  # (metric label, [(ours, paper) per controller])
    for m in sc.metrics:
        for name in (m.name, m.name + MEAS) if m.kind in POSITION_KINDS else (m.name,):
            rows.append((f"{name} [{UNITS[m.kind]}]",
                         [(fmt(r.metrics.get(name)), fmt(m.paper.get(r.controller))) for r in runs]))
    # every column as wide as its widest cell, and the "|" of a controller's column in one place in
    # every row: a long metric name or value never pushes a row out of line
    label_w = max(len("metric"), *(len(label) for label, _ in rows)) if rows else len("metric")
    ours_w = [max([0] + [len(cells[j][0]) for _, cells in rows]) for j in range(len(runs))]
    paper_w = [max([0] + [len(cells[j][1]) for _, cells in rows]) for j in range(len(runs))]
    for j, head in enumerate(heads):
        ours_w[j] += max(0, len(head) - (ours_w[j] + 3 + paper_w[j]))     # the header fits over the column
    lines = [f"{sc.name}: {sc.title}",
             "metric".ljust(label_w) + "".join(f"  {h:>{o + 3 + p}s}" for h, o, p in zip(heads, ours_w, paper_w))]
    for label, cells in rows:
        lines.append(label.ljust(label_w) + "".join(f"  {ours:>{o}s} | {paper:<{p}s}"
                                                    for (ours, paper), o, p in zip(cells, ours_w, paper_w)))
    return lines
