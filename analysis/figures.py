"""The analysis's figures: the Bode and Nyquist plots of the loop transfer functions and the TDE
stability map, Table 3's B_bar read from the one place the CLI reads it."""

from __future__ import annotations

import math

import control as ct
import numpy as np

from smarobot.controllers import TimeDelayController
from smarobot.cosim.results import pyplot



def frequency_figure(kind: str, systems: dict, dt: float, where: str):
    """The Bode ("bode") or Nyquist ("nyquist") plot of the loop transfer functions {label: L(z)}, with
    a title and the legend beside the axes, never over the curves (the crossovers are at 10-50 rad/s)."""
    plt = pyplot()
    fig = plt.figure(figsize=(11, 6.5))
    labels = list(systems)
    title = f"Loop transfer functions L(z) at {where}, dt = {dt:g} s ({'Bode' if kind == 'bode' else 'Nyquist'})"
    if kind == "bode":
        ct.bode_plot(list(systems.values()), omega_limits=(1e-3, math.pi / dt), label=labels, title=title,
                     legend_loc=False)
    else:
        ct.nyquist_plot(list(systems.values()), omega_limits=(1e-3, math.pi / dt), label=labels, title=title,
                        legend_loc=False, warn_encirclements=False, warn_nyquist=False)
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label() in labels]
    fig.subplots_adjust(right=0.78)
    fig.legend(lines, [ln.get_label() for ln in lines], loc="center left", bbox_to_anchor=(0.79, 0.5),
               fontsize=9, title="controller")
    return fig


def table3_B() -> float:
    """Table 3's B_bar, kept in one place (the TDE's printed gains), for every label that cites it."""
    return TimeDelayController.printed_gains["B"]


def stability_map_figure(smap, B_grid, dt_grid, B_used: float):
    """Stable (green) / unstable (red) over (dt, B_bar), with Table 3's B_bar and the analysed one
    (when they differ) marked and named."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 4.5))
    ax.pcolormesh(np.arange(len(dt_grid) + 1), np.geomspace(B_grid[0], B_grid[-1], len(B_grid) + 1), smap,
                  cmap="RdYlGn", shading="flat", vmin=0, vmax=1)
    ax.set_yscale("log")
    ax.set_xticks(np.arange(len(dt_grid)) + 0.5, [f"{d:g}" for d in dt_grid])
    ax.axhline(table3_B(), color="k", ls="--", lw=1, label=f"Table 3: B = {table3_B():g}")
    if not math.isclose(B_used, table3_B()):
        ax.axhline(B_used, color="k", ls=":", lw=1.2, label=f"this analysis: B = {B_used:g}")
    ax.set_xlabel("sample time dt [s]")
    ax.set_ylabel("B_bar [V s^2/mm]")
    ax.set_title("Linearised TDE loop at the heating point: stable (green) / unstable (red)")
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    fig.tight_layout()
    return fig
