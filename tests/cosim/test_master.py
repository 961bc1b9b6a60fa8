"""The co-simulation master: wiring by name, ordering, several FMUs, reproducibility."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from smarobot.controllers.base import Controller
from smarobot.cosim.plant import FmuPlant
from smarobot.cosim.master import CoSimulation, WiringError, block_node, fmu_node
from smarobot.cosim.results import prepare_folder, write_runs
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import load

ROOT = Path(__file__).resolve().parents[2]


@dataclasses.dataclass
class Scale(Controller):
    inputs = ("y",)
    outputs = ("u",)
    k: float = 2.0

    def step(self, t, u):
        return {"u": self.k * u["y"]}


@dataclasses.dataclass
class Source(Controller):
    inputs = ()
    outputs = ("u",)

    def step(self, t, u):
        return {"u": 1.0 if t >= 0.5 else 0.0}


def test_blocks_see_the_fmu_outputs_of_the_same_instant(fmu_path):
    """u(t_k) = -0.5 y(t_k) on every row; the lag then integrates u held over the step."""
    with FmuPlant(fmu_path("FirstOrderLag")) as lag:
        cosim = CoSimulation(0.1, [fmu_node("lag", lag, start={"lag.y": 1.0})],
                             [block_node("scale", Scale(dt=0.1, k=-0.5))])
        r = cosim.run(2.0, progress=False)
    assert np.array_equal(r["u"], -0.5 * r["y"])
    # y' = (k_gain u - y)/T with u held: y(t+h) = u_k k + (y_k - u_k k) exp(-h/T), k = 2, T = 0.5
    y = [1.0]
    for _ in range(20):
        uk = -0.5 * y[-1]
        y.append(2 * uk + (y[-1] - 2 * uk) * np.exp(-0.1 / 0.5))
    np.testing.assert_allclose(r["y"], y, rtol=1e-5)


def test_two_fmus_in_one_loop(fmu_path):
    """A source drives one lag, whose output drives a second lag: Jacobi stepping, one step of delay."""
    with FmuPlant(fmu_path("FirstOrderLag"), "first") as a, FmuPlant(fmu_path("FirstOrderLag"), "second") as b:
        cosim = CoSimulation(0.05, [fmu_node("a", a, inputs={"u": "u"}, outputs={"y": "y1"}),
                                    fmu_node("b", b, inputs={"u": "y1"}, outputs={"y": "y2"})],
                             [block_node("source", Source(dt=0.05))])
        r = cosim.run(3.0, progress=False)
    assert r["y1"][10] == 0.0 and r["y1"][12] > 0.0          # the source switches at 0.5 s
    assert r["y2"][11] == 0.0 and r["y2"][13] > 0.0          # the second lag sees y1 one step later
    assert r["y2"][-1] == pytest.approx(4 * (1 - np.exp(-5)), rel=0.05)


def test_wiring_errors_name_the_signal(fmu_path):
    with FmuPlant(fmu_path("FirstOrderLag")) as lag:
        with pytest.raises(WiringError, match="block 'scale' input 'y' reads signal 'nope', which nothing produces"):
            CoSimulation(0.1, [fmu_node("lag", lag)], [block_node("scale", Scale(), {"y": "nope"})])
        with pytest.raises(WiringError, match="signal 'y' is produced twice: by FMU 'lag' and by block 'scale'"):
            CoSimulation(0.1, [fmu_node("lag", lag)], [block_node("scale", Scale(), {"u": "y", "y": "y"})])
        with pytest.raises(WiringError, match="the Python blocks form a loop without an FMU in it"):
            CoSimulation(0.1, [], [block_node("a", Scale(), {"y": "p", "u": "q"}), block_node("b", Scale(), {"y": "q", "u": "p"})])
        with pytest.raises(WiringError, match="block 'scale' has no port z"):
            block_node("scale", Scale(), {"z": "w"})
        with pytest.raises(KeyError, match="has no variable 'w'"):
            fmu_node("lag", lag, inputs={"w": "u"})


EXTRA = """
title = "A filter FMU between the flex sensor and the controller"
duration = 60.0
dt = 0.05
controllers = ["estimated_force"]
record = ["tendon_heat.T"]
[reference]
kind = "step"
at = 5.0
value = 40.0
[[fmus]]
name = "filter"
fmu = "FirstOrderLag"
inputs = { u = "V_sensor" }
outputs = { y = "V_filtered" }
parameters = { "gain.k" = 1.0, "lag.T" = 0.05, "lag.y" = 2.66 }
[wiring]
"reader.V_sensor" = "V_filtered"
[[metrics]]
kind = "rms_error"
window = [30, 60]
"""


def test_scenario_with_an_extra_fmu_in_the_loop(tmp_path):
    path = tmp_path / "extra.toml"
    path.write_text(EXTRA)
    sc = load(path)
    run, = run_scenario(sc, progress=False)
    write_runs(sc, [run], prepare_folder(tmp_path / "out"))
    r = run.result
    assert "V_filtered" in r.signals and "tendon_heat.T" in r.signals
    # the filter is a first-order lag of 0.05 s of the sensor voltage held over each step
    u, y = r["V_sensor"], [2.66]
    for k in range(len(u) - 1):
        y.append(u[k] + (y[-1] - u[k]) * np.exp(-0.05 / 0.05))
    np.testing.assert_allclose(r["V_filtered"], y, rtol=1e-6)
    assert np.max(np.abs(r["V_filtered"] - r["V_sensor"])) > 1e-3
    assert run.metrics["rms_error 30-60 s"] < 3.0                 # and the loop still tracks
    assert (tmp_path / "out" / "extra_estimated_force.csv").is_file()


def test_the_same_scenario_twice_gives_identical_csvs(tmp_path):
    text = (ROOT / "scenarios" / "fig09_step_stiffness.toml").read_text().replace("duration = 460.0", "duration = 130.0")
    text = text.replace("[340, 460]", "[100, 130]").replace("[220, 340]", "[100, 130]").replace("[100, 220]", "[100, 130]")
    text = text.replace('"flex.adc_bits" = 12', '"flex.adc_bits" = 12, "flex.noise_std" = 0.0005')
    path = tmp_path / "twice.toml"
    path.write_text(text)
    outputs = []
    for k in range(2):
        sc = load(path)
        write_runs(sc, run_scenario(sc, progress=False), prepare_folder(tmp_path / f"run{k}"))
        outputs.append({f.name: f.read_bytes() for f in sorted((tmp_path / f"run{k}").glob("*.csv"))})
    assert outputs[0].keys() == {"twice_estimated_force.csv", "twice_tde.csv"}
    assert outputs[0] == outputs[1]


def test_a_command_reaches_the_fmu_delay_after_its_sample_a_source_at_once(fmu_path):
    """The loop's timing (docs/fmu.md): u_k = -0.5 y(t_k) acts from t_k + delay, the plant holding
    u_k-1 (at first its start value 0) before; with the same delay a source's output acts from t_k."""
    delay, dt, k, T = 0.03, 0.1, 2.0, 0.5
    with FmuPlant(fmu_path("FirstOrderLag")) as lag:
        cosim = CoSimulation(dt, [fmu_node("lag", lag, start={"lag.y": 1.0, "u": 0.0})],
                             [block_node("scale", Scale(dt=dt, k=-0.5))], delay=delay)
        r = cosim.run(2.0, progress=False)
    y, u_prev = [1.0], 0.0
    for _ in range(20):
        uk = -0.5 * y[-1]
        mid = k * u_prev + (y[-1] - k * u_prev) * np.exp(-delay / T)        # u_k-1 over [t_k, t_k + delay]
        y.append(k * uk + (mid - k * uk) * np.exp(-(dt - delay) / T))      # u_k over the rest of the step
        u_prev = uk
    np.testing.assert_allclose(r["y"], y, rtol=1e-5)
    with FmuPlant(fmu_path("FirstOrderLag")) as lag:                         # a source: no delay
        src = CoSimulation(0.05, [fmu_node("lag", lag)], [block_node("source", Source(dt=0.05))], delay=0.02)
        r = src.run(1.0, progress=False)
    assert r["y"][10] == 0.0 and r["y"][11] == pytest.approx(2.0 * (1 - np.exp(-0.05 / 0.5)), rel=1e-5)


@pytest.mark.parametrize("delay", [-0.01, 0.2, float("nan")])
def test_a_delay_outside_zero_to_dt_is_refused(fmu_path, delay):
    with FmuPlant(fmu_path("FirstOrderLag")) as lag, pytest.raises(WiringError, match="delay"):
        CoSimulation(0.1, [fmu_node("lag", lag)], [block_node("scale", Scale(dt=0.1))], delay=delay)
