"""Figures of the plant alone, beside the paper's statements (never instead of our numbers).

stiffness: Fig. 3, on-off heating of SMA-3 (on 10-30 s, off to 115 s) at 0.4-1.2 A:
           temperature, martensite fraction, S_b and F_d = beta S_b/(L d) at 30, 60, 90 deg.
actuator:  Fig. 5, the quasi-static V-F_d loop of SMA-2 with the fitted Eq 14.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from smarobot.cosim.plant import FmuPlant

from smarobot.controllers import EstimatedForceController, FlexSensorReader
from smarobot.cosim.calibration import calibrate_actuator, eq14, eq14_constants, fit_offset
from smarobot.cosim.metrics import stiffness_bounds
from smarobot.cosim.results import prepare_folder, pyplot, save_figure
from smarobot.models.sensors import PWM_FULL_SCALE, PwmDriver

CURRENTS = (0.4, 0.5, 0.6, 0.7, 0.8, 1.0, 1.2)
ANGLES_DEG = (30, 60, 90)
# The paper's statements about Fig. 3 (section 2), printed beside ours.
PAPER_CLASS = {0.4: "minor", 0.5: "minor", 0.6: "minor", 0.7: "minor", 0.8: "minor", 1.0: "major", 1.2: "major"}


def on_off_heating(plant: FmuPlant, current: float, on=(10.0, 30.0), stop=115.0, dt=0.05) -> dict:
    plant.reset()
    names = ["T3", "xi3", "S_b", "R3", "E3"]
    n = int(round(stop / dt))
    rec = np.empty((n + 1, len(names)))
    rec[0] = plant.get(names)
    for k in range(n):
        t = k * dt
        plant.set({"i_sma3": current if on[0] <= t < on[1] else 0.0})
        plant.step(dt)
        rec[k + 1] = plant.get(names)
    return {"time": dt * np.arange(n + 1), **{name: rec[:, j] for j, name in enumerate(names)}}


def bending_force(S_b, beta_deg, L=0.1, d=8e-3):
    """F_d = beta S_b / (L d), Eq 10."""
    return math.radians(beta_deg) * np.asarray(S_b) / (L * d)


def stiffness(plant: FmuPlant, out_dir: Path) -> list[str]:
    plt = pyplot()

    runs = {i: on_off_heating(plant, i) for i in CURRENTS}
    L, d = (float(v) for v in plant.get(["bend.L", "tendon.d"]))
    fig, ax = plt.subplots(2, 3, figsize=(13, 7))
    for i, r in runs.items():
        ax[0, 0].plot(r["time"], r["T3"], label=f"{i} A")
        ax[0, 1].plot(r["time"], r["xi3"])
        ax[0, 2].plot(r["time"], r["S_b"] * 1e6)
        for k, beta in enumerate(ANGLES_DEG):
            ax[1, k].plot(r["time"], bending_force(r["S_b"], beta, L, d))
    titles = ["(a) SMA-3 temperature [degC]", "(b) martensite fraction xi3", "S_b [1e-6 N m2]",
              "(c) F_d at beta = 30 deg [N]", "(d) F_d at beta = 60 deg [N]", "(e) F_d at beta = 90 deg [N]"]
    for a, title in zip(ax.flat, titles):
        a.set_title(title, fontsize=10)
        a.set_xlabel("time [s]")
        a.grid(alpha=0.3)
    ax[0, 0].legend(fontsize=8)
    fig.suptitle("On-off heating of SMA-3 (10-30 s on), cf. paper Fig. 3")
    fig.tight_layout()
    path = save_figure(fig, prepare_folder(out_dir) / "fig03_stiffness.png")
    plt.close(fig)

    lines = [f"{'i [A]':>6} {'T_max [degC]':>12} {'xi_min':>7} {'S_b max':>8} {'class':>6} {'paper':>6}  "
             + "  ".join(f"F_d({b} deg) [N]" for b in ANGLES_DEG)]
    for i, r in runs.items():
        cls = "major" if r["xi3"].min() < 1e-6 else "minor"
        forces = "  ".join(f"{bending_force(r['S_b'].min(), b, L, d):.3f}-{bending_force(r['S_b'].max(), b, L, d):.3f}"
                           for b in ANGLES_DEG)
        lines.append(f"{i:6.1f} {r['T3'].max():12.2f} {r['xi3'].min():7.3f} {r['S_b'].max() * 1e6:8.1f} "
                     f"{cls:>6} {PAPER_CLASS[i]:>6}  {forces}")
    # The paper's 662-895 are Eq 10 at xi = 1 and 0 with Table 1's constants, which the plant holds
    # (docs/model.md): computed from the FMU, truncated as the paper prints them.
    s_min, s_max = stiffness_bounds(plant)
    lines.append(f"S_b range (paper: {int(s_min * 1e6)}-{int(s_max * 1e6)} e-6 N m2): "
                 f"{min(r['S_b'].min() for r in runs.values()) * 1e6:.1f}-"
                 f"{max(r['S_b'].max() for r in runs.values()) * 1e6:.1f} e-6 N m2")
    return lines + [str(path)]


def heating_span(loop, lo=10.0, hi=60.0) -> tuple:
    """((V, F_d) at x = lo, (V, F_d) at x = hi) where the tip first reaches them on the heating branch."""
    up = loop["rising"]
    at = [int(np.argmax(loop["x"][up] >= level)) for level in (lo, hi)]
    return tuple((float(loop["V"][up][k]), float(loop["F_d"][up][k])) for k in at)


def actuator(plant: FmuPlant, out_dir: Path) -> list[str]:
    """Fig. 5: the plant's slow V-F_d loop, Eq 14 fitted to it both ways, and Table 3's Eq 14 (its
    printed n1, n2, m1, m2 with the n3, m3 the paper omits fitted to this plant) beside it."""
    plt = pyplot()

    c = calibrate_actuator(plant)
    loop = c["loop"]
    up = loop["rising"]
    every = eq14_constants(loop, plateaus=True)
    table3 = {k: EstimatedForceController.params[k].value for k in ("n1", "n2", "m1", "m2")}   # Table 3's Eq 14
    table3["n3"] = fit_offset(loop["V"][up], loop["F_d"][up], table3["n1"], table3["n2"])
    table3["m3"] = fit_offset(loop["V"][~up], loop["F_d"][~up], table3["m1"], table3["m2"])
    (v10, f10), (v60, f60) = heating_span(loop)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    ax[0].plot(loop["F_d"][up], loop["V"][up], "r", label="plant, heating")
    ax[0].plot(loop["F_d"][~up], loop["V"][~up], "k", label="plant, cooling")
    F = np.linspace(0, c["F_max"], 200)
    ax[0].plot(F, eq14(F, c["n1"], c["n2"], c["n3"]), "r--", lw=0.8, label="Eq 14 fitted (transformation)")
    ax[0].plot(F, eq14(F, c["m1"], c["m2"], c["m3"]), "k--", lw=0.8)
    ax[0].plot(F, eq14(F, table3["n1"], table3["n2"], table3["n3"]), "r:", lw=1.4,
               label="Table 3's Eq 14 (n3, m3 fitted)")
    ax[0].plot(F, eq14(F, table3["m1"], table3["m2"], table3["m3"]), "k:", lw=1.4)
    ax[0].set_ylim(0, 7)
    ax[0].set_xlabel("F_d [N]")
    ax[0].set_ylabel("V_SMA-2 [V]")
    ax[0].legend(fontsize=8, loc="lower right")
    ax[1].plot(loop["V"][up], loop["x"][up], "r", loop["V"][~up], loop["x"][~up], "k")
    ax[1].set_xlabel("V_SMA-2 [V]")
    ax[1].set_ylabel("x [mm]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle("Quasi-static loop of SMA-2 (0-6-0 V in 1200 s), cf. paper Fig. 5")
    fig.tight_layout()
    # The table first: a failure in it must not leave a figure without its numbers behind.
    reader = {k: FlexSensorReader.params[k].value for k in ("N1", "N2", "x_s")}
    x_max = reader["x_s"] * math.atan(reader["N1"]) / reader["N2"]   # Eq 34 at V_nor = 1: the paper's ~70 mm
    count = 50.0 / (v60 - v10) * PwmDriver.params["V_supply"].value / PWM_FULL_SCALE
    lines = [f"{'Eq 14':8s} {'fit: transformation':>20s} {'every sample':>13s} {'Table 3':>9s}"]
    for k, unit in (("n1", "V"), ("n2", "V/N3"), ("n3", "N"), ("m1", "V"), ("m2", "V/N3"), ("m3", "N")):
        printed = f"{table3[k]:9.3f}" + ("" if k[1] != "3" else " (fitted: not in the paper)")
        lines.append(f"{k + ' [' + unit + ']':11s} {c[k]:17.3f} {every[k]:13.3f} {printed}")
    lines += [f"heating branch, x = 10 -> 60 mm: {v10:.2f} -> {v60:.2f} V ({v60 - v10:.2f} V; Table 3's Eq 14: "
              f"{eq14(f10, table3['n1'], table3['n2'], table3['n3']):.2f} -> "
              f"{eq14(f60, table3['n1'], table3['n2'], table3['n3']):.2f} V), {count:.2f} mm per PWM count",
              f"{'x_max':8s} {c['x_max']:.1f} mm (paper: ~{x_max:.0f} mm)"]
    path = save_figure(fig, prepare_folder(out_dir) / "fig05_actuator.png")
    plt.close(fig)
    return lines + [str(path)]


FIGURES = {"stiffness": stiffness, "actuator": actuator}
