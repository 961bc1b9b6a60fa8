"""The figures the command line writes: a scenario's runs and an FMU simulation (PNG, written atomically)."""

from __future__ import annotations

from pathlib import Path

from smarobot.cosim.metrics import error as tracking_error, position
from smarobot.cosim.results import pyplot, save_figure


def plot_runs(sc, runs: list, path: Path, batch=None) -> Path:
    """The scenario figure: tracking, error, input, force and stiffness panels, one line per controller."""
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
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(f"{sc.title}" + (f" (cf. paper {sc.figure})" if sc.figure else ""), fontsize=10)
    fig.tight_layout()
    try:
        return save_figure(fig, path, batch=batch)
    finally:
        plt.close(fig)


def plot_simulation(result, units: dict, title: str, path: Path, batch=None) -> Path:
    """`smarobot simulate`: one panel per recorded signal."""
    plt = pyplot()

    signals = [n for n in result.dtype.names if n != "time"]
    fig, axes = plt.subplots(len(signals), 1, sharex=True, figsize=(7, 1.6 + 1.4 * len(signals)), squeeze=False)
    for ax, name in zip(axes[:, 0], signals):
        ax.plot(result["time"], result[name], lw=1.2)
        ax.set_ylabel(f"{name} [{units.get(name) or '1'}]")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    try:
        return save_figure(fig, path, dpi=120, batch=batch)
    finally:
        plt.close(fig)
