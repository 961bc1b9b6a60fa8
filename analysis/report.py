"""`smarobot analyse`: the loop analysis of a scenario as a Markdown report, PNG plots and JSON."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import control as ct
import numpy as np

from smarobot.controllers import TimeDelayController
from smarobot.cosim.plant import FmuPlant

from smarobot.cosim.cache import fmu_for
from smarobot.cosim.master import Progress
from smarobot.cosim.results import atomic_write, pyplot, save_figure, write_json
from smarobot.cosim.scenario import Scenario
from smarobot.models.soft_robot import HELD_BRANCH, IDEAL_INSTRUMENTS

from . import loops as an
from .linearize import BRANCHES, linearize, operating_point, second_order

CONTROLLERS = ("tde", "tde_filtered", "estimated_force", "estimated_force_smc", "pi")   # loops.VARIANTS
DT_GRID = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
L_GRID = (0.001, 0.02, 0.05, 0.1, 0.5, 1.0)
NO_REVERSALS = HELD_BRANCH   # keeps SMA-2 on its branch: the linearisation holds globally


STAGES = 9      # progress steps: Eq 31, 3 operating points, closed loops, stable B, map, simulations, files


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
    an._check_dt(dt)
    tde_params = {k: v for k, v in sc.controller_parameters.get("tde", {}).items() if k in ("B", "lam", "zeta")}
    tde_ctrl = an.controller_params(TimeDelayController, dt, tde_params)
    report = {"scenario": str(sc.path), "dt": dt, "x_op": x_op}

    # Eq 31
    eq31 = an.error_dynamics(tde_ctrl.lam, tde_ctrl.zeta)
    report["eq31"] = {k: v for k, v in eq31.items() if k != "system"}
    # the discrete TDE loop, on a zero-order-hold double integrator
    report["tde_recursion"] = [an.tde_error_recursion(g) for g in (0.5, 1.0, 1.9, 2.1)]
    report["tde_gamma_range"] = {str(L): an.tde_gamma_range(L, tde_params) for L in L_GRID}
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
                              "tau2_s": red["tau2"], "B_eq25": red["B"],
                              "gamma": tde_ctrl.B / red["B"] if np.isfinite(red["B"]) and red["B"] else 0.0}
        report["operating_points"] = points
        # closed loops at dt
        loops, loop_tfs = {}, {}
        for branch, (op, P) in plants.items():
            pd = an.discretize(P, dt)
            loops[branch] = {}
            for c in CONTROLLERS:     # each linearised from its declaration at this branch's (x, V)
                own = tde_params if c in ("tde", "tde_filtered") else None
                ctrl = an.controller_tf(c, dt, own, x_op=op.x, V_op=op.V, plant=sc.plant.parameters)
                r = an.closed_loop(pd, ctrl)
                loop_tfs[(branch, c)] = r.pop("loop")
                loops[branch][c] = r
        report["closed_loops"] = loops
        bar.update(4, "stable B_bar against dt")
        # stable B_bar against dt
        report["stable_B"] = {b: {str(d): an.stable_B_range(plants[b][1], d, tde_params) for d in DT_GRID}
                              for b in ("heating", "cooling")}
        bar.update(5, "stability map")
        B_grid = np.geomspace(1e-4, 1e-1, 40)
        smap = an.stability_map(plants["heating"][1], B_grid, DT_GRID, tde_params)
        # analysis against simulation, at the heating point
        bar.update(6, "analysis against simulation")
        b_max = an.largest_stable_B(plants["heating"][1], dt, tde_params)
        sims = []
        for factor in (0.5, 2.0):
            for label, extra in (("branch held", NO_REVERSALS), ("with hysteresis", {})):
                s = an.simulate_tde(plant, plants["heating"][0], factor * b_max, dt, start={**start, **extra})
                s.update({"predicted_stable": factor < 1, "plant": label})
                sims.append(s)
        report["prediction"] = [{k: v for k, v in s.items() if k not in ("time", "x_meas", "x_ref", "V_sma2")}
                                for s in sims]
        report["B_max_heating"] = b_max
        # the same limit for the TDE as it runs (its low-pass on x_meas: the declaration's tau_f)
        filtered = {**tde_params, "tau_f": tde_ctrl.tau_f, "filter_u": tde_ctrl.filter_u}
        report["B_max_heating_filtered"] = an.largest_stable_B(plants["heating"][1], dt, filtered)

    bar.update(7, "report and plots")
    write_json(out_dir / "analysis.json", report)
    _plots(out_dir, loop_tfs, smap, B_grid, sims, dt, tde_ctrl.B)
    text = _markdown(sc, report).encode()
    atomic_write(out_dir / "analysis.md", lambda f: f.write(text))
    return report


def _plots(out, loop_tfs, smap, B_grid, sims, dt, B_used):
    plt = pyplot()

    systems = {c: loop_tfs[("heating", c)] for c in CONTROLLERS}
    for kind in ("bode", "nyquist"):
        save_figure(an.frequency_figure(kind, systems, dt, "the heating point"), out / f"{kind}.png", dpi=100)
        plt.close("all")
    fig = an.stability_map_figure(smap, B_grid, DT_GRID, B_used)
    save_figure(fig, out / "stability_map.png", dpi=100)
    plt.close(fig)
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


def _markdown(sc, r) -> str:
    f = lambda v, d=3: ("inf" if isinstance(v, float) and math.isinf(v) else "nan" if isinstance(v, float) and  # noqa: E731
                        math.isnan(v) else f"{v:.{d}g}")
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
    lines += [f"| {L} | {f(g[0])} | {f(g[1])} |" for L, g in r["tde_gamma_range"].items()]
    lines += ["", "## The plant linearised from the FMU", "",
              "From V_SMA-2 to the measured position x_meas (the sensor's lagged state flex.x_f), with the "
              "hysteresis memories frozen. Eq 25 view: x/V = K_x/((tau1 s + 1)(tau2 s + 1)), B = tau1 tau2/K_x.", "",
              "| branch | x [mm] | V [V] | K_x [mm/V] | tau1 [s] | tau2 [s] | B [V s^2/mm] | gamma = B_bar/B |",
              "|---|---|---|---|---|---|---|---|"]
    for b, p in r["operating_points"].items():
        lines.append(f"| {b} | {p['x_mm']:.2f} | {p['V_sma2']:.4f} | {f(p['K_x_mm_per_V'])} | {f(p['tau1_s'])} | "
                     f"{f(p['tau2_s'])} | {f(p['B_eq25'])} | {f(p['gamma'])} |")
    lines += ["", "Inside the minor loop the cooling branch is flat: the plant has no gain from V to x there.", "",
              f"## The closed loops at dt = {r['dt']:g} s", "",
              "| branch | controller | closed loop | spectral radius | gain margin [dB] | phase margin [deg] | "
              "delay margin [s] |", "|---|---|---|---|---|---|---|"]
    for b, cs in r["closed_loops"].items():
        for c, x in cs.items():
            lines.append(f"| {b} | {c} | {x['status']} | {x['spectral_radius']:.6f} | {f(x['gain_margin_db'])} | "
                         f"{f(x['phase_margin_deg'])} | {f(x['delay_margin_s'])} |")
    lines += ["", "Marginal inside the minor loop: the controller's integrator with no plant gain to act on.", "", "## Stable B_bar against the sample time (TDE)", "",
              "| dt [s] | heating: B_bar range | cooling: B_bar range |", "|---|---|---|"]
    for d in r["stable_B"]["heating"]:
        h, c = r["stable_B"]["heating"][d], r["stable_B"]["cooling"][d]
        lines.append(f"| {d} | {f(h[0])} - {f(h[1])} | {f(c[0])} - {f(c[1])} |")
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
