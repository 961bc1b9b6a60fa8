"""The figures the command line writes: a scenario's runs and an FMU simulation (PNG, written atomically)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smarobot.cosim.results import pyplot, save_figure


ERROR_KINDS = ("rms_error", "max_min_error")     # the metrics whose windows hold the errors a figure is about
ERROR_MARGIN = 1.25                               # the error axis spans this times the largest error that matters


def error_range(time, errors: list, windows: list) -> tuple:
    """(half-range, fraction of samples outside it) of a symmetric error axis scaled to the errors
    that matter: those inside the scenario's error-metric windows (Fig. 9: the stiffness pulses),
    not the transient of the first step, which is tens of mm where the pulses' errors are about one.
    None for the half-range when the full range shows them well enough (no window, or clipping
    would hide less than a third of the span)."""
    time = np.asarray(time)
    inside = np.zeros(time.shape, bool)
    for lo, hi in windows:
        inside |= (time >= lo) & (time <= hi)
    if not windows or not inside.any():
        return None, 0.0
    e = np.concatenate([np.abs(np.asarray(x)) for x in errors])
    mask = np.tile(inside, len(errors))
    finite = np.isfinite(e)
    if not (finite & mask).any():
        return None, 0.0
    half = ERROR_MARGIN * float(np.max(e[finite & mask]))
    full = float(np.max(e[finite])) if finite.any() else 0.0
    if half <= 0 or full <= 1.5 * half:
        return None, 0.0
    return half, float(np.mean(e[finite] > half))


def runs_figure(sc, runs: list):
    """The scenario figure: tracking, error, input, force and stiffness panels, one line per controller."""
    from smarobot.cosim.metrics import error as tracking_error, position    # deferred: sympy, not for `simulate`

    plt = pyplot()

    panels = ["tracking", "error", "input"]
    if any("force" in (r.plots or {}) for r in runs):
        panels.append("force")
    if any("S_d" in r.result.signals for r in runs) or sc.stiffness.kind == "open_loop":
        panels.append("stiffness")
    fig, axes = plt.subplots(len(panels), 1, sharex=True, figsize=(9, 2.2 * len(panels) + 0.6), squeeze=False)
    ax = dict(zip(panels, axes[:, 0]))
    first = runs[0].result
    ax["tracking"].plot(first.time, first["x_ref"], "k--", lw=1, label="x_d")
    for r in runs:
        res = r.result
        ax["tracking"].plot(res.time, position(res), lw=1, label=r.controller)      # what the metrics score
        ax["error"].plot(res.time, tracking_error(res), lw=1, label=r.controller)
        declared = r.plots or {}                  # what the controller declares (cosim/loop.py plots)
        for panel in ("input", "force"):
            if panel in declared and panel in ax:
                signal, scale, label = declared[panel]
                scale = scale(sc.plant.parameters) if callable(scale) else scale
                ax[panel].plot(res.time, res[signal] * scale, lw=0.8 if panel == "input" else 1,
                               label=f"{r.controller} {label}")
        if "force" in ax:
            ax["force"].plot(res.time, res["F_d"], lw=0.8, alpha=0.7, label=f"{r.controller} measured F_d")
        if "stiffness" in ax:
            ax["stiffness"].plot(res.time, res["S_b"] * 1e6, lw=1, label=f"{r.controller} S_b")
    if "stiffness" in ax and "S_d" in first.signals:
        ax["stiffness"].plot(first.time, first["S_d"] * 1e6, "k--", lw=1, label="S_d")
    labels = {"tracking": "x [mm]", "error": "x - x_d [mm]", "input": "input [V]", "force": "F_d [N]",
              "stiffness": "S_b [1e-6 N m2]"}
    for name, a in ax.items():
        a.set_ylabel(labels[name])
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="best")
    half, clipped = error_range(first.time, [tracking_error(r.result) for r in runs],
                                [m.window for m in sc.metrics if m.kind in ERROR_KINDS])
    if half is not None:
        ax["error"].set_ylim(-half, half)
        ax["error"].text(0.99, 0.04, f"scaled to the errors in the metric windows: {100 * clipped:.1f}% of the samples "
                         f"(outside them) beyond +-{half:.2g} mm, clipped",
                         transform=ax["error"].transAxes, ha="right", va="bottom", fontsize=7, color="0.3")
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(f"{sc.title}" + (f" (cf. paper {sc.figure})" if sc.figure else ""), fontsize=10)
    fig.tight_layout()
    return fig


def plot_runs(sc, runs: list, path: Path, batch=None) -> Path:
    """`runs_figure` written as a PNG."""
    plt = pyplot()
    fig = runs_figure(sc, runs)
    try:
        return save_figure(fig, path, batch=batch)
    finally:
        plt.close(fig)


def by_unit(names: list, units: dict) -> dict:
    """{unit: [names]} in the order the units first appear; a variable without a unit is "1"."""
    panels: dict = {}
    for name in names:
        panels.setdefault(units.get(name) or "1", []).append(name)
    return panels


MAX_LEGEND = 12         # curves named in one panel's legend; beyond, the first ones and a count


def simulation_figure(result, units: dict, title: str):
    """`smarobot simulate`'s figure: one panel per unit, every recorded signal of that unit in it."""
    plt = pyplot()

    panels = by_unit([n for n in result.dtype.names if n != "time"], units)
    n = max(1, len(panels))
    height = min(1.2 + 1.9 * n, 24)
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(10, height), squeeze=False)
    for ax, (unit, names) in zip(axes[:, 0], panels.items()):
        for name in names:
            ax.plot(result["time"], result[name], lw=1.1, label=name)
        ax.set_ylabel(f"[{unit}]")
        ax.grid(alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        if len(names) > MAX_LEGEND:
            handles, labels = handles[:MAX_LEGEND], labels[:MAX_LEGEND - 1] + [f"... ({len(names)} in all)"]
        ax.legend(handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(title)
    # fixed margins (legends in the right one): tight_layout measured every label, a third of the plot's time
    fig.subplots_adjust(left=0.09, right=0.84, top=1 - 0.45 / height, bottom=0.55 / height, hspace=0.3)
    return fig


def plot_simulation(result, units: dict, title: str, path: Path, batch=None) -> Path:
    """`smarobot simulate`: `simulation_figure` written as a PNG."""
    plt = pyplot()
    fig = simulation_figure(result, units, title)
    try:
        return save_figure(fig, path, dpi=110, batch=batch)
    finally:
        plt.close(fig)
