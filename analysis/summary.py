"""The analysis in words: the CLI's summary lines and the Markdown report (analysis/report.py
computes what they say)."""

from __future__ import annotations

import math

from . import figures
from . import loops as an
from .loops import DT_GRID

# The paper's laws as printed, beside the scenario's controllers when their base is one of them
# (loops.VARIANTS): TDE's Eq 32 without its low-pass, the estimated-force controller's SMC part.

def summary_lines(r: dict) -> list:
    """The analysis in a few lines, per controller of the scenario: its verdict on the heating and
    cooling branches, and the largest stable value of its swept gain at the analysis's dt."""
    lines = []
    for name, entry in r["controllers"].items():
        if not entry["linearisable"]:
            lines.append(f"  {name}: {entry['note']}")
            continue
        parts, notes = [], []
        for branch in ("heating", "cooling"):
            x = r["closed_loops"][branch][name]
            parts.append(f"{branch} {x['status']}" + (f" (spectral radius {x['spectral_radius']:.4f}, gain margin "
                                                      f"{number(x['gain_margin_db'])} dB)" if "spectral_radius" in x
                                                      else ""))
            if "note" in x and x["note"] not in notes:
                notes.append(x["note"])
        parts += notes
        m = entry.get("stability_map") or {}
        rng = (m.get("stable_range") or {}).get(str(m.get("at_dt")))
        if "stable" in m:
            top = "at least " if rng and rng[1] == m["values"][-1] else ""
            at = f"at dt = {m['at_dt']:g} s"
            parts.append(f"stable {m['gain']} up to {top}{number(rng[1], 4)} {at} (the scenario's "
                         f"{number(m['value'], 4)})" if rng else f"no stable {m['gain']} on its map {at}")
        lines.append(f"  {name}: " + "; ".join(parts))
    if "B_max_heating" in r:
        lines.append(f"  TDE, Eq 32 as printed: largest stable B_bar at the heating point "
                     f"{number(r['B_max_heating'], 4)}, with its low-pass "
                     f"{number(r['B_max_heating_filtered'], 4)} (the scenario's B_bar: {number(r['tde_B'], 4)}; "
                     f"Table 3: {figures.table3_B():g})")
    return lines


def loop_table(loops) -> list:
    f = number
    lines = ["| branch | controller | closed loop | spectral radius | gain margin [dB] | phase margin [deg] | "
             "delay margin [s] |", "|---|---|---|---|---|---|---|"]
    for b, cs in loops.items():
        for c, x in cs.items():
            if "spectral_radius" not in x:               # open, or not linearised here: say why, no numbers
                why = x["note"] if x["status"] == "open" else f"{x['status']}: {x['note']}"
                lines.append(f"| {b} | {c} | {why} | - | - | - | - |")
                continue
            lines.append(f"| {b} | {c} | {x['status']} | {x['spectral_radius']:.6f} | {f(x['gain_margin_db'])} | "
                         f"{f(x['phase_margin_deg'])} | {f(x['delay_margin_s'])} |")
    return lines


def number(v, d=3) -> str:
    """A number as the report prints it: inf as inf, never nan (shown as '-', no value)."""
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if v is None or isinstance(v, float) and math.isnan(v):
        return "-"
    return f"{v:.{d}g}"


def markdown(sc, r) -> str:
    f = number
    e = r["eq31"]
    lines = [f"# Loop analysis: {sc.name}", "", f"{sc.title}. Sample time dt = {r['dt']:g} s; operating points at "
             f"x = {r['x_op']:g} mm.", "",
             "## Eq 31: the error dynamics TDE aims at", "",
             f"e'' + {e['K_D']:g} e' + {e['K_P']:g} e = 0 (lambda = {e['lambda']:g}, zeta = {e['zeta']:g}): poles "
             f"{', '.join(f(p.real) for p in e['poles'])}; natural frequency {f(e['natural_frequency'])} rad/s, damping "
             f"ratio {f(e['damping_ratio'])}; settling time {f(e['settling_time_5pct'])} s (5 %), "
             f"{f(e['settling_time_2pct'])} s (2 %).", "",
             "## The discrete TDE loop", "",
             "TDE error recursion: eps_k = (1 - gamma) eps_{k-1} + ..., gamma = B_bar/B; bounded iff 0 < gamma < 2.", "",
             "| gamma | 1 - gamma | bounded |", "|---|---|---|"]
    lines += [f"| {x['gamma']:g} | {x['factor']:g} | {x['bounded']} |" for x in r["tde_recursion"]]
    lines += ["", "Sampled-data check on a zero-order-hold double integrator x'' = u/B: stable gamma range of "
              "z(z-1)^3 + (gamma/2)(z+1)[(z-1)^2 + K_D L z(z-1) + K_P L^2 z^2] = 0:", "",
              "| L [s] | gamma min | gamma max |", "|---|---|---|"]
    lines += [f"| {L} | {f(g[0])} | {f(g[1])} |" if g else f"| {L} | none stable | |"
              for L, g in r["tde_gamma_range"].items()]
    lines += ["", "## The plant linearised from the FMU", "",
              "From V_SMA-2 to the measured position x_meas (the sensor's lagged state flex.x_f), with the "
              "hysteresis memories frozen. Eq 25 view: x/V = K_x/((tau1 s + 1)(tau2 s + 1)), B = tau1 tau2/K_x.", "",
              "| branch | x [mm] | V [V] | K_x [mm/V] | tau1 [s] | tau2 [s] | B [V s^2/mm] | gamma = B_bar/B |",
              "|---|---|---|---|---|---|---|---|"]
    for b, p in r["operating_points"].items():
        gain = an.plant_has_gain(p["peak_gain_mm_per_V"])
        K_x = f(p["K_x_mm_per_V"]) if gain else "0 (no gain)"
        lines.append(f"| {b} | {p['x_mm']:.2f} | {p['V_sma2']:.4f} | {K_x} | "
                     f"{f(p['tau1_s'])} | {f(p['tau2_s'])} | {f(p['B_eq25'])} | {f(p['gamma']) if gain else '-'} |")
    open_branches = [b for b, p in r["operating_points"].items() if not an.plant_has_gain(p["peak_gain_mm_per_V"])]
    if open_branches:
        lines += ["", f"On the {' and '.join(open_branches)} branch{'es' if len(open_branches) > 1 else ''} the plant "
                  f"has no gain from V to x (the branch held: a flat or elastic stretch, or inside a minor loop): the "
                  f"loop is open there, and no closed-loop verdict is given."]
    lines += ["", f"## The scenario's controllers at dt = {r['dt']:g} s", "",
              "Each controller of the scenario that is a sampled block, linearised from its declaration with the "
              "scenario's [controller.NAME] parameters at each branch's operating point, in the loop with the "
              "linearised plant (the controller's command held over the step: ZOH).", ""]
    lines += loop_table(r["closed_loops"])
    unlisted = [(c, e["note"]) for c, e in r["controllers"].items() if not e["linearisable"]]
    if unlisted:
        lines += [""] + [f"* {c} ({r['controllers'][c]['origin']}): {note}" for c, note in unlisted]
    if any(r["variants"].values()):
        lines += ["", "The paper's laws as printed, beside them: `tde` is Eq 32 without the low-pass on x_meas "
                  "(tau_f = 0, the law the TDE analysis below is about), `estimated_force_smc` the estimated-force "
                  "controller's sliding-mode part (alpha = 0: no RBF learning).", ""]
        lines += loop_table(r["variants"])
    for c, e in r["controllers"].items():
        m = e.get("stability_map")
        if not m:
            continue
        lines += ["", f"### Stability map of {c}: its gain {m['gain']} against dt", ""]
        if "stable" not in m:
            lines.append(m["note"][:1].upper() + m["note"][1:] + ".")
            continue
        lines += [f"At the heating point, {m['gain']} from {f(m['values'][0])} to {f(m['values'][-1])} "
                  f"({len(m['values'])} values around the scenario's {f(m['value'])}); the stable values on that grid:",
                  "", f"| dt [s] | stable {m['gain']} |", "|---|---|"]
        for j, (d, rng) in enumerate(m["stable_range"].items()):
            column = [row[j] for row in m["stable"]]
            ends = (f"{f(rng[0])}{' (the lowest tried)' if rng[0] == m['values'][0] else ''} - {f(rng[1])}"
                    f"{' (the highest tried)' if rng[1] == m['values'][-1] else ''}") if rng else "none"
            lines.append(f"| {d} | {ends}"
                         f"{'' if None not in column else f' ({column.count(None)} values not linearisable)'} |")
        lines += ["", f"![stability map of {c}](stability_map_{c}.png)"]
    if "stable_B" not in r:
        lines += ["", "(No TDE in the scenario: no TDE stability study.)", "", "Loop transfer functions at the "
                  "heating point: ![bode](bode.png) ![nyquist](nyquist.png)", ""]
        return "\n".join(lines)
    lines += ["", "## Stable B_bar against the sample time (TDE)", "",
              "| dt [s] | heating: B_bar range | cooling: B_bar range |", "|---|---|---|"]
    for d in DT_GRID:
        cells = []
        for b in ("heating", "cooling"):
            ranges = r["stable_B"][b]
            rng = None if ranges is None else ranges[str(d)]
            cells.append("open loop (no gain from V)" if ranges is None else
                         f"{f(rng[0])} - {f(rng[1])}" if rng else "none stable in [1e-05, 1]")
        lines.append(f"| {d} | {cells[0]} | {cells[1]} |")
    lines += ["", f"With the TDE's low-pass on x_meas (its declaration's tau_f) the largest stable B_bar at the "
              f"heating point is {f(r['B_max_heating_filtered'])} (Eq 32 as printed: {f(r['B_max_heating'])}).",
              "", "![stability map](stability_map.png)", "", "## Analysis against simulation", "",
              f"The TDE loop closed around the nonlinear FMU at the heating point, a 2 mm reference step, an "
              f"ideal sensor; B_bar at 0.5 and 2 times the largest stable value {f(r['B_max_heating'])}. "
              "\"branch held\" keeps SMA-2 on its heating branch (no reversals), where the linearisation holds; "
              "\"with hysteresis\" is the plant as it is: a reversal enters a minor loop, where the gain is near "
              "zero, which is how the nonlinear loop survives gains the branch analysis calls unstable.", "",
              "| B_bar | predicted | plant | error RMS, last 30 s [mm] | x peak-to-peak [mm] | V peak-to-peak [V] |",
              "|---|---|---|---|---|---|"]
    for s in r["prediction"]:
        lines.append(f"| {s['B']:.4g} | {'stable' if s['predicted_stable'] else 'unstable'} | {s['plant']} | "
                     f"{s['tail_rms_error']:.3f} | {s['tail_peak_to_peak']:.3f} | {s['tail_voltage_peak_to_peak']:.3f} |")
    lines += ["", "![prediction](prediction.png)", "", "Loop transfer functions at the heating point: "
              "![bode](bode.png) ![nyquist](nyquist.png)", ""]
    return "\n".join(lines)
