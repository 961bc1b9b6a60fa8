"""The Python master and the whole-loop FMU on the same communication grid: both step from
t_k = k dt to t_k+1 with the step t_k+1 - t_k (exact, so the FMU ends it exactly on t_k+1, as
fmpy's simulate_fmu does), and the plant's held noises draw the sample floor(t rate + 1e-6)
(models/sensors.py NOISE_EPS), so a communication point on a noise-sample boundary (the default
1 kHz on the 50 ms grid) reads the same sample in both. Measured on the whole of Fig. 9 (460 s):
x_meas equal bit for bit at all 9201 points with the estimated-force controller and with TDE;
V_sma2 to 3.9e-11 V and 3.9e-14 V; the tip x to 8.5e-5 and 4.7e-5 mm (docs/fmu.md, "Against the
master"). Here a 6 s cut of it, the step at 1 s and a 1.2 A pulse from 3 to 5 s."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from smarobot.cosim.loop_fmu import export_loop
from smarobot.cosim.master import CoSimulation, fmu_node
from smarobot.cosim.plant import FmuPlant
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import load
from smarobot.models.sensors import white_noise

ROOT = Path(__file__).resolve().parents[2]


def test_the_noise_index_does_not_depend_on_the_last_bit_of_t():
    """At t = k dt on a 10 ms grid the 1 kHz noise draws sample 10 k at every k: k * 0.01 rounds
    below 10 k / 1000 at 97 of these 20000 points, where floor(t rate) alone drew sample 10 k - 1."""
    t, rate, seed = sp.symbols("t rate seed")
    index = sp.lambdify((t, rate), white_noise(seed, rate, t).args[1], "math")
    k = np.arange(20000)
    assert [index(float(j) * 0.01, 1000.0) for j in k] == list(10 * k)
    assert sum(math.floor(float(j) * 0.01 * 1000.0) != 10 * j for j in k) == 97      # the plain floor's misses


def test_the_master_steps_on_k_dt(fmu_path):
    """After n steps of 10 ms the master's FMU is at n dt exactly, not at the sum of n steps
    (0.01 summed 10000 times is 100.00000000001425)."""
    plant = FmuPlant(fmu_path("FirstOrderLag"))
    try:
        CoSimulation(0.01, [fmu_node("lag", plant)], []).run(100.0, progress=False)
        assert plant.time == 10000 * 0.01 == 100.0
        summed = 0.0
        for _ in range(10000):
            summed += 0.01
        assert summed != 100.0
    finally:
        plant.close()


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """Fig. 9 cut to 6 s: the step at 1 s, one 1.2 A pulse from 3 to 5 s, no metrics."""
    folder = tmp_path_factory.mktemp("agree")
    text = (ROOT / "scenarios" / "fig09_step_stiffness.toml").read_text().split("[[metrics]]")[0]
    edits = [("duration = 460.0", "duration = 6.0"), ("at = 10.0", "at = 1.0"),
             ("pulses = [[100, 120, 1.2], [220, 240, 0.8], [340, 360, 0.6]]", "pulses = [[3, 5, 1.2]]")]
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    (folder / "fig09_cut.toml").write_text(text)
    return folder, load(folder / "fig09_cut.toml")


def _loop_fmu_run(path: Path, outputs: list, start: dict, dt: float, steps: int) -> dict:
    """The loop FMU stepped as the master steps: doStep(k dt, (k + 1) dt - k dt)."""
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="loop")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    if start:
        fmu.setReal([vr[n] for n in start], list(start.values()))
    fmu.exitInitializationMode()
    refs = [vr[n] for n in outputs]
    rec = np.empty((steps + 1, len(refs)))
    rec[0] = fmu.getReal(refs)
    for k in range(steps):
        fmu.doStep(k * dt, (k + 1) * dt - k * dt)
        rec[k + 1] = fmu.getReal(refs)
    fmu.terminate()
    fmu.freeInstance()
    return {n: rec[:, j] for j, n in enumerate(outputs)}


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["estimated_force", "tde"])
def test_master_and_loop_fmu_agree(short, controller):
    """x_meas bit for bit at every communication point, at the default 1 kHz noise on the grid;
    V_sma2 to 1e-9 of its range (the controller's expression in C against its Python printing:
    rounding); the tip x to 1e-3 mm (the loop FMU integrates plant and estimator with one step
    sequence, the master each FMU with its own: differences at the integrator's tolerance)."""
    folder, sc = short
    sc = dataclasses.replace(sc, controllers=(controller,))
    master = run_scenario(sc, progress=False)[0].result
    path, loop, _ = export_loop(sc, controller, folder / f"{controller}.fmu")
    steps = int(round(sc.duration / sc.dt))
    fmu = _loop_fmu_run(path, loop.outputs, loop.start, sc.dt, steps)
    assert np.array_equal(fmu["x_meas"], master["x_meas"])
    assert np.ptp(master["x_meas"]) > 10.0 and np.ptp(master["V_sma2"]) > 1.0          # the loop moved
    assert np.max(np.abs(fmu["V_sma2"] - master["V_sma2"])) <= 1e-9 * np.ptp(master["V_sma2"])
    assert np.max(np.abs(fmu["x"] - master["x"])) <= 1e-3
