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

from . import figures
from . import loops as an
from . import tde as tde_loop
from .linearize import BRANCHES, linearize, operating_point, second_order
from .loops import DT_GRID, L_GRID
from .summary import markdown

# The paper's laws as printed, beside the scenario's controllers when their base is one of them
# (loops.VARIANTS): TDE's Eq 32 without its low-pass, the estimated-force controller's SMC part.
EXTRA = {"tde": "tde", "estimated_force_smc": "estimated_force"}
GAIN_FACTORS = np.geomspace(1 / 30, 30, 13)    # a controller's stability map: its first free gain times these
PLAIN = "not linearisable (a plain-Python controller)"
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
    report["tde_recursion"] = [tde_loop.tde_error_recursion(g) for g in (0.5, 1.0, 1.9, 2.1)]
    report["tde_gamma_range"] = {str(L): _range(tde_loop.tde_gamma_range(L, tde_params)) for L in L_GRID}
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
    text = markdown(sc, report).encode()
    atomic_write(out_dir / "analysis.md", lambda f: f.write(text))
    return report


def _tde_study(report, plant, plants, points, start, dt, tde_params, tde_ctrl) -> tuple:
    """The paper's TDE analysis (docs/reading.md section 3): the stable B_bar against dt on each
    branch with a gain, the (B_bar, dt) map, and the prediction against the nonlinear FMU."""
    report["stable_B"] = {b: ({str(d): _range(tde_loop.stable_B_range(plants[b][1], d, tde_params)) for d in DT_GRID}
                              if an.plant_has_gain(points[b]["peak_gain_mm_per_V"]) else None)
                          for b in ("heating", "cooling")}
    B_grid = np.geomspace(1e-4, 1e-1, 40)
    smap = tde_loop.stability_map(plants["heating"][1], B_grid, DT_GRID, tde_params)
    b_max = tde_loop.largest_stable_B(plants["heating"][1], dt, tde_params)
    sims = []
    if math.isfinite(b_max):
        for factor in (0.5, 2.0):
            for label, extra in (("branch held", NO_REVERSALS), ("with hysteresis", {})):
                s = tde_loop.simulate_tde(plant, plants["heating"][0], factor * b_max, dt, start={**start, **extra})
                s.update({"predicted_stable": factor < 1, "plant": label})
                sims.append(s)
    report["prediction"] = [{k: v for k, v in s.items() if k not in ("time", "x_meas", "x_ref", "V_sma2")}
                            for s in sims]
    report["B_max_heating"] = b_max if math.isfinite(b_max) else None
    # the same limit for the TDE as it runs (its low-pass on x_meas: the declaration's tau_f)
    filtered = {**tde_params, "tau_f": tde_ctrl.tau_f, "filter_u": tde_ctrl.filter_u}
    b_filtered = tde_loop.largest_stable_B(plants["heating"][1], dt, filtered)
    report["B_max_heating_filtered"] = b_filtered if math.isfinite(b_filtered) else None
    return smap, B_grid, sims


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
        save_figure(figures.frequency_figure(kind, systems, dt, "the heating point"), out / f"{kind}.png", dpi=100)
        plt.close("all")
    if smap is None:                          # no TDE in the scenario: no TDE map or prediction
        return
    fig = figures.stability_map_figure(smap, B_grid, DT_GRID, B_used)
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
