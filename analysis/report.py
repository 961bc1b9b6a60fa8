"""`smarobot analyse`: the loop analysis of a scenario as a Markdown report, PNG plots and JSON."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import control as ct
import numpy as np

from smarobot.common.progress import Progress
from smarobot.controllers import TimeDelayController
from smarobot.cosim.cache import fmu_for
from smarobot.cosim.gains import free_gains
from smarobot.cosim.loop import origin
from smarobot.cosim.plant import FmuPlant
from smarobot.cosim.results import atomic_write, pyplot, save_figure, write_json
from smarobot.cosim.scenario import Scenario
from smarobot.models.block import Block
from smarobot.models.sampled import SampledBlock
from smarobot.models.soft_robot import HELD_BRANCH, IDEAL_INSTRUMENTS

from . import loops as an
from .linearize import BRANCHES, linearize, operating_point, second_order

# The paper's laws as printed, beside the scenario's controllers when their base is one of them
# (loops.VARIANTS): TDE's Eq 32 without its low-pass, the estimated-force controller's SMC part.
EXTRA = {"tde": "tde", "estimated_force_smc": "estimated_force"}
GAIN_FACTORS = np.geomspace(1 / 30, 30, 13)    # a controller's stability map: its first free gain times these
PLAIN = "not linearisable (a plain-Python controller)"
DT_GRID = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
L_GRID = (0.001, 0.02, 0.05, 0.1, 0.5, 1.0)
NO_REVERSALS = HELD_BRANCH   # keeps SMA-2 on its branch: the linearisation holds globally


STAGES = 9      # progress steps: Eq 31, 3 operating points, closed loops, stable B, maps, simulations, files


def scenario_controllers(sc: Scenario) -> dict:
    """The scenario's position controllers, {name: class}: its loops' (resolved when it was loaded)."""
    return {ls.name: ls.cls for ls in sc.loops}


def _own_parameters(sc: Scenario, name: str) -> dict:
    return {k: v for k, v in sc.controller_parameters.get(name, {}).items() if k != "period"}


def analyse(sc: Scenario, out_dir: Path, x_op: float = 35.0, dt: float | None = None, progress: bool = False) -> dict:
    bar = Progress(STAGES, enabled=progress)
    with warnings.catch_warnings():      # scipy/python-control notices on the cancelled tiny terms
        warnings.simplefilter("ignore", UserWarning)
        try:
            return _analyse(sc, out_dir, x_op, dt, bar)
        finally:
            bar.close()


def _analyse(sc: Scenario, out_dir: Path, x_op: float, dt: float | None, bar: Progress) -> dict:
    dt = sc.dt if dt is None else dt
    an.check_dt(dt)
    classes = scenario_controllers(sc)
    # the TDE study (stable B_bar, its map, analysis against simulation) when the scenario runs TDE
    tde = next((n for n, c in classes.items() if c is TimeDelayController), None)
    tde_params = {k: v for k, v in sc.controller_parameters.get(tde, {}).items() if k in ("B", "lam", "zeta")}
    tde_ctrl = an.controller_params(TimeDelayController, dt, tde_params)
    report = {"scenario": str(sc.path), "dt": dt, "x_op": x_op}

    # Eq 31
    eq31 = an.error_dynamics(tde_ctrl.lam, tde_ctrl.zeta)
    report["eq31"] = {k: v for k, v in eq31.items() if k != "system"}
    # the discrete TDE loop, on a zero-order-hold double integrator
    report["tde_recursion"] = [an.tde_error_recursion(g) for g in (0.5, 1.0, 1.9, 2.1)]
    report["tde_gamma_range"] = {str(L): _range(an.tde_gamma_range(L, tde_params)) for L in L_GRID}
    bar.update(0, "operating points")

    # the plant, linearised from its FMU
    start = {**sc.plant.parameters, **IDEAL_INSTRUMENTS}      # a continuous driver and sensor: a Jacobian
    plant_path = fmu_for(sc.plant.fmu, sc.key("plant.fmu"))
    points, plants = {}, {}
    with FmuPlant(plant_path) as plant:
        for i, branch in enumerate(BRANCHES):
            op = operating_point(plant, x_op, branch, start=start)
            bar.update(1 + i, f"linearised on the {branch} branch")
            P = linearize(plant, op, start=start)
            red = second_order(P)
            plants[branch] = (op, P)
            points[branch] = {"x_mm": op.x, "V_sma2": op.V, "poles": list(np.asarray(ct.poles(P))),
                              "A": P.A.tolist(), "B": P.B.tolist(), "C": P.C.tolist(), "D": P.D.tolist(),
                              "states": list(P.state_labels), "K_x_mm_per_V": red["K_x"], "tau1_s": red["tau1"],
                              "tau2_s": red["tau2"], "B_eq25": red["B"], "peak_gain_mm_per_V": an.peak_gain(P),
                              "gamma": tde_ctrl.B / red["B"] if np.isfinite(red["B"]) and red["B"] else 0.0}
        report["operating_points"] = points
        # closed loops at dt: every controller of the scenario that is a sampled block, from its
        # declaration with the scenario's parameters, at each branch's (x, V)
        controllers = {name: _describe(cls) for name, cls in classes.items()}
        printed = [v for v, base in EXTRA.items() if base in classes]
        loops, variants, loop_tfs = {}, {}, {}
        for branch, (op, P) in plants.items():
            pd = an.discretize(P, dt)
            gain = points[branch]["peak_gain_mm_per_V"]
            at = {"x_op": op.x, "V_op": op.V, "plant": sc.plant.parameters}
            loops[branch], variants[branch] = {}, {}
            for name, cls in classes.items():
                if controllers[name]["linearisable"] is False:
                    continue
                try:
                    ctrl = an.controller_tf(cls, dt, _own_parameters(sc, name), **at)
                except an.AnalysisError as e:        # e.g. its command saturated at this branch's V
                    loops[branch][name] = {"status": "not linearised", "stable": False, "note": str(e)}
                    continue
                loops[branch][name] = _verdict(pd, ctrl, gain, loop_tfs, (branch, name))
            for v in printed:                      # the variant's own values win over the scenario's
                own = {k: x for k, x in _own_parameters(sc, EXTRA[v]).items() if k not in an.VARIANTS[v][1]}
                try:
                    ctrl = an.controller_tf(v, dt, own, **at)
                except an.AnalysisError as e:
                    variants[branch][v] = {"status": "not linearised", "stable": False, "note": str(e)}
                    continue
                variants[branch][v] = _verdict(pd, ctrl, gain, loop_tfs, (branch, f"{v} (as printed)"))
        report["controllers"] = controllers
        report["variants"] = variants
        report["closed_loops"] = loops
        if not an.plant_has_gain(points["heating"]["peak_gain_mm_per_V"]):
            raise an.AnalysisError(f"the plant has no gain from V on the heating branch at x = {x_op:g} mm: "
                                   f"no loop to analyse there (choose another --x)")
        bar.update(4, "stability maps")
        op, P = plants["heating"]
        for name, cls in classes.items():
            entry = controllers[name]
            if not (entry["linearisable"] and entry["gain"]):
                continue
            here = loops["heating"][name]
            if "spectral_radius" in here:
                _gain_map(sc, name, cls, entry, P, op, dt)
            else:                                  # no loop at the declared gain: nothing to map
                entry["stability_map"] = {"gain": entry["gain"], "note": f"no map: {here['note']}"}
        smap = B_grid = None
        sims = []
        if tde is not None:
            bar.update(5, "TDE: stable B_bar against dt")
            smap, B_grid, sims = _tde_study(report, plant, plants, points, start, dt, tde_params, tde_ctrl)

    report["tde_B"] = tde_ctrl.B
    bar.update(7, "report and plots")
    write_json(out_dir / "analysis.json", report)
    _plots(out_dir, loop_tfs, smap, B_grid, sims, dt, tde_ctrl.B)
    _gain_plots(out_dir, controllers)
    text = _markdown(sc, report).encode()
    atomic_write(out_dir / "analysis.md", lambda f: f.write(text))
    return report


def _tde_study(report, plant, plants, points, start, dt, tde_params, tde_ctrl) -> tuple:
    """The paper's TDE analysis (docs/reading.md section 3): the stable B_bar against dt on each
    branch with a gain, the (B_bar, dt) map, and the prediction against the nonlinear FMU."""
    report["stable_B"] = {b: ({str(d): _range(an.stable_B_range(plants[b][1], d, tde_params)) for d in DT_GRID}
                              if an.plant_has_gain(points[b]["peak_gain_mm_per_V"]) else None)
                          for b in ("heating", "cooling")}
    B_grid = np.geomspace(1e-4, 1e-1, 40)
    smap = an.stability_map(plants["heating"][1], B_grid, DT_GRID, tde_params)
    b_max = an.largest_stable_B(plants["heating"][1], dt, tde_params)
    sims = []
    if math.isfinite(b_max):
        for factor in (0.5, 2.0):
            for label, extra in (("branch held", NO_REVERSALS), ("with hysteresis", {})):
                s = an.simulate_tde(plant, plants["heating"][0], factor * b_max, dt, start={**start, **extra})
                s.update({"predicted_stable": factor < 1, "plant": label})
                sims.append(s)
    report["prediction"] = [{k: v for k, v in s.items() if k not in ("time", "x_meas", "x_ref", "V_sma2")}
                            for s in sims]
    report["B_max_heating"] = b_max if math.isfinite(b_max) else None
    # the same limit for the TDE as it runs (its low-pass on x_meas: the declaration's tau_f)
    filtered = {**tde_params, "tau_f": tde_ctrl.tau_f, "filter_u": tde_ctrl.filter_u}
    b_filtered = an.largest_stable_B(plants["heating"][1], dt, filtered)
    report["B_max_heating_filtered"] = b_filtered if math.isfinite(b_filtered) else None
    return smap, B_grid, sims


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
                                                      f"{_number(x['gain_margin_db'])} dB)" if "spectral_radius" in x
                                                      else ""))
            if "note" in x and x["note"] not in notes:
                notes.append(x["note"])
        parts += notes
        m = entry.get("stability_map") or {}
        rng = (m.get("stable_range") or {}).get(str(m.get("at_dt")))
        if "stable" in m:
            top = "at least " if rng and rng[1] == m["values"][-1] else ""
            at = f"at dt = {m['at_dt']:g} s"
            parts.append(f"stable {m['gain']} up to {top}{_number(rng[1], 4)} {at} (the scenario's "
                         f"{_number(m['value'], 4)})" if rng else f"no stable {m['gain']} on its map {at}")
        lines.append(f"  {name}: " + "; ".join(parts))
    if "B_max_heating" in r:
        lines.append(f"  TDE, Eq 32 as printed: largest stable B_bar at the heating point "
                     f"{_number(r['B_max_heating'], 4)}, with its low-pass "
                     f"{_number(r['B_max_heating_filtered'], 4)} (the scenario's B_bar: {_number(r['tde_B'], 4)}; "
                     f"Table 3: {an.table3_B():g})")
    return lines


def _describe(cls) -> dict:
    """What the analysis can do with a controller class: a sampled block is linearised from its
    declaration (the map sweeps its first free gain, cosim/gains.py); anything else is listed."""
    entry = {"class": cls.__name__, "origin": origin(cls), "linearisable": True, "note": None,
             "gain": (free_gains(cls) or (None,))[0]}
    if not (isinstance(cls, type) and issubclass(cls, Block)):
        entry.update(linearisable=False, note=PLAIN, gain=None)
    elif not issubclass(cls, SampledBlock):
        entry.update(linearisable=False, note="not linearisable (a block that is not a sampled block)", gain=None)
    return entry


def _verdict(pd, ctrl, plant_gain, loop_tfs, key) -> dict:
    r = an.loop_verdict(pd, ctrl, plant_gain)
    loop = r.pop("loop", None)
    if loop is not None:
        loop_tfs[key] = loop
    return r


def _range(r) -> list | None:
    """A (lo, hi) range of stable values, None where there is none (never nan)."""
    return None if r is None or not all(math.isfinite(v) for v in r) else [float(r[0]), float(r[1])]


def _gain_map(sc, name, cls, entry, P, op, dt) -> dict:
    """The controller's stability map at the heating point over its first free gain and dt."""
    gain = entry["gain"]
    params = _own_parameters(sc, name)
    if not (isinstance(gain, str) and gain in cls.params):
        entry["stability_map"] = {"gain": str(gain), "note": f"no map: its first declared gain {gain!r} is not one "
                                                             f"of its parameters"}
        return entry["stability_map"]
    value = params.get(gain, cls.params[gain].value)
    value = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    if not (math.isfinite(value) and value > 0):
        entry["stability_map"] = {"gain": gain, "note": f"no map: {gain} is not a positive number to scale"}
        return entry["stability_map"]
    values = [value * f for f in GAIN_FACTORS]
    stable = an.gain_stability_map(cls, gain, values, DT_GRID, P, params, x_op=op.x, V_op=op.V,
                                   plant=sc.plant.parameters)
    entry["stability_map"] = {"gain": gain, "value": value, "values": values, "dt": list(DT_GRID), "stable": stable,
                              "stable_range": {str(d): _range(an.stable_range(values, [row[j] for row in stable]))
                                               for j, d in enumerate(DT_GRID)}, "at_dt": dt}
    return entry["stability_map"]


def _gain_plots(out, controllers):
    plt = pyplot()
    for name, entry in controllers.items():
        m = entry.get("stability_map") or {}
        if "stable" not in m:
            continue
        grid = np.array([[np.nan if v is None else float(v) for v in row] for row in m["stable"]])
        fig, ax = plt.subplots(figsize=(7, 4.5))
        edges = np.geomspace(m["values"][0] / GAIN_FACTORS[1] ** 0.5 * GAIN_FACTORS[0] ** 0.5,
                             m["values"][-1] * (GAIN_FACTORS[1] / GAIN_FACTORS[0]) ** 0.5, len(m["values"]) + 1)
        ax.pcolormesh(np.arange(len(m["dt"]) + 1), edges, grid, cmap="RdYlGn", shading="flat", vmin=0, vmax=1)
        ax.set_yscale("log")
        ax.set_xticks(np.arange(len(m["dt"])) + 0.5, [f"{d:g}" for d in m["dt"]])
        ax.axhline(m["value"], color="k", ls="--", lw=1, label=f"the scenario's {m['gain']} = {m['value']:g}")
        ax.set_xlabel("sample time dt [s]")
        ax.set_ylabel(m["gain"])
        ax.set_title(f"{name} linearised at the heating point: stable (green) / unstable (red)")
        ax.legend()
        fig.tight_layout()
        save_figure(fig, out / f"stability_map_{name}.png", dpi=100)
        plt.close(fig)


def _plots(out, loop_tfs, smap, B_grid, sims, dt, B_used):
    plt = pyplot()

    systems = {c: L for (branch, c), L in loop_tfs.items() if branch == "heating"}
    for kind in ("bode", "nyquist"):
        save_figure(an.frequency_figure(kind, systems, dt, "the heating point"), out / f"{kind}.png", dpi=100)
        plt.close("all")
    if smap is None:                          # no TDE in the scenario: no TDE map or prediction
        return
    fig = an.stability_map_figure(smap, B_grid, DT_GRID, B_used)
    save_figure(fig, out / "stability_map.png", dpi=100)
    plt.close(fig)
    if not sims:
        return
    fig, ax = plt.subplots(len(sims), 1, sharex=True, figsize=(8, 1.8 * len(sims) + 0.8))
    for a, s in zip(ax, sims):
        a.plot(s["time"], s["x_ref"], "k--", lw=0.8)
        a.plot(s["time"], s["x_meas"], lw=1)
        a.set_ylabel("x [mm]")
        a.set_title(f"B_bar = {s['B']:.4f} ({'predicted stable' if s['predicted_stable'] else 'predicted unstable'}, "
                    f"{s['plant']})", fontsize=9)
    ax[-1].set_xlabel("time [s]")
    fig.tight_layout()
    save_figure(fig, out / "prediction.png", dpi=100)
    plt.close(fig)


def _loop_table(loops) -> list:
    f = _number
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


def _number(v, d=3) -> str:
    """A number as the report prints it: inf as inf, never nan (shown as '-', no value)."""
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if v is None or isinstance(v, float) and math.isnan(v):
        return "-"
    return f"{v:.{d}g}"


def _markdown(sc, r) -> str:
    f = _number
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
    lines += _loop_table(r["closed_loops"])
    unlisted = [(c, e["note"]) for c, e in r["controllers"].items() if not e["linearisable"]]
    if unlisted:
        lines += [""] + [f"* {c} ({r['controllers'][c]['origin']}): {note}" for c, note in unlisted]
    if any(r["variants"].values()):
        lines += ["", "The paper's laws as printed, beside them: `tde` is Eq 32 without the low-pass on x_meas "
                  "(tau_f = 0, the law the TDE analysis below is about), `estimated_force_smc` the estimated-force "
                  "controller's sliding-mode part (alpha = 0: no RBF learning).", ""]
        lines += _loop_table(r["variants"])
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
