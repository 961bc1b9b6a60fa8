"""Run an exported loop SSP (cosim/ssp.py) with libcosim and with fmpy, unchanged, and read a plant
output at the scenario's sample instants t_k = k dt, k = 0 .. steps, as `smarobot run` records it."""

import numpy as np
from fmpy.ssp.simulation import simulate_ssp
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver


def libcosim_ssp(path, duration: float, dt: float, step: float, names, component: str = "plant") -> dict:
    """libcosim from the archive alone (step and start from its DefaultExperiment)."""
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(path))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    index = {s.name.decode(): s.index for s in ex.slave_infos()}[component]
    vr = {v.name.decode(): v.reference for v in ex.slave_variables(slave_index=index)}
    refs = [vr[n] for n in names]
    per, steps = int(round(dt / step)), int(round(duration / dt))
    assert ex.step(step_count=1)                  # the pre-roll, -h -> 0
    rows = [obs.last_real_values(slave_index=index, variable_references=refs)]
    for _ in range(steps):
        assert ex.step(step_count=per)
        rows.append(obs.last_real_values(slave_index=index, variable_references=refs))
    rows = np.array(rows)
    return {n: rows[:, j] for j, n in enumerate(names)}


def fmpy_ssp(path, duration: float, dt: float, step: float, names, component: str = "plant") -> dict:
    """fmpy's simulate_ssp from -step (it reads no DefaultExperiment); its row of time t holds the
    values after the step that starts at t, and its time is a running sum."""
    res = simulate_ssp(str(path), start_time=-step, stop_time=duration, step_size=step)
    t_end = res["time"] + step
    k = np.rint(t_end / dt).astype(int)
    at = (np.abs(t_end - k * dt) < 1e-6) & (k >= 0) & (k <= int(round(duration / dt)))
    order = np.argsort(k[at])
    return {n: res[f"{component}.{n}"][at][order] for n in names}


def difference(a, b) -> tuple:
    """(RMS, max |a - b|)."""
    e = np.asarray(a) - np.asarray(b)
    return float(np.sqrt(np.mean(e ** 2))), float(np.abs(e).max())
