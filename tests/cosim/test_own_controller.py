"""Bring your own controller: a scenario names 'file.py:Class', a sampled block or a plain Python
class with the step() protocol, and the runner puts it in the loop from its declarations alone."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smarobot.cosim.results import prepare_folder, write_runs
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import ScenarioError, load
from smarobot.models.sensors import PwmDriver

ROOT = Path(__file__).resolve().parents[2]

CONTROLLERS = '''
import sympy as sp

from smarobot.models import Memory, Param, Port, SampledBlock


class Bang(SampledBlock):
    """V_SMA-2 = V_on while x_d > x, else 0 (a sampled block)."""
    params = {"period": Param(0.05, "s", "sample period"), "V_on": Param(4.0, "V", "voltage when below x_d")}
    inputs = {"x_ref": Port("mm", "desired position"), "x_meas": Port("mm", "measured position")}
    outputs = {"V_sma2": Port("V", "SMA-2 voltage command")}
    memories = {"v": Memory(0.0, "V", "command of the last sample")}
    plots = {"input": ("V_sma2", 1.0, "V_SMA-2")}

    def update(self, k, x, u, p):
        return {"v": sp.Piecewise((p.V_on, u.x_ref > u.x_meas), (0, True))}

    def output(self, t, x, u, p):
        return {"V_sma2": x.v}


class Constant:
    """A constant PWM count (a plain class with the step() protocol)."""
    inputs = ("x_meas",)
    outputs = ("PWM_sma2",)
    plant_settings = {"driver.mode": 1.0}
    plots = {"input": ("PWM_sma2", 6.0 / 255, "PWM")}

    def __init__(self, dt, pwm=100.0):
        self.dt, self.pwm = dt, pwm

    def reset(self):
        self.calls = 0

    def step(self, t, u):
        self.calls += 1
        return {"PWM_sma2": self.pwm}
'''

SCENARIO = '''
title = "own controllers"
duration = 4.0
dt = 0.05
controllers = ["my/ctrl.py:Bang", "my/ctrl.py:Constant", "tde"]
record = ["driver.V"]
[plant]
parameters = { "driver.pwm_levels" = 0 }     # an unquantised driver: the command arrives exactly
[reference]
kind = "step"
at = 1.0
value = 20.0
[controller.Bang]
V_on = 5.0
[controller.Constant]
pwm = 127.5
[[metrics]]
kind = "rms_error"
window = [1, 4]
paper = { Bang = 1.0 }
'''


@pytest.fixture
def scenario(tmp_path):
    (tmp_path / "my").mkdir()
    (tmp_path / "my" / "ctrl.py").write_text(CONTROLLERS)
    path = tmp_path / "own.toml"                 # the file path is relative to the scenario's folder
    path.write_text(SCENARIO)
    return path


def test_own_controllers_run_in_the_loop(scenario, tmp_path):
    sc = load(scenario)
    runs = run_scenario(sc, progress=False)
    assert [r.controller for r in runs] == ["Bang", "Constant", "tde"]
    bang, const, tde = (r.result for r in runs)
    # the sampled block: 5 V (its parameter from the scenario) exactly where x_d > x at that sample
    expected = np.where(bang["x_ref"] > bang["x_meas"], 5.0, 0.0)
    assert np.array_equal(bang["V_sma2"], expected) and expected.any()
    # the plant gets it (voltage mode), read back one step later (the co-simulation delay)
    assert np.array_equal(bang["driver.V"][1:], bang["V_sma2"][:-1])
    # the plain class: its declared plant setting put the driver in PWM mode
    v_supply = PwmDriver.params["V_supply"].value
    assert np.all(const["PWM_sma2"] == 127.5)
    assert const["driver.V"][1:] == pytest.approx(v_supply * 127.5 / 255, rel=1e-12)
    assert runs[1].plots["input"] == ("PWM_sma2", 6.0 / 255, "PWM")
    assert np.all(tde["driver.V"] <= 6.0)                               # and the registry's still runs
    write_runs(sc, runs, prepare_folder(tmp_path / "out"))
    assert {f.name for f in (tmp_path / "out").glob("*.csv")} == {"own_Bang.csv", "own_Constant.csv", "own_tde.csv"}


def test_own_controller_through_the_command_line(scenario, tmp_path):
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "run", str(scenario), "-o", str(tmp_path / "o"),
                        "--quiet"], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert "Bang (ours | paper)" in p.stdout and (tmp_path / "o" / "own.png").stat().st_size > 1000


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("my/ctrl.py:Bang", "my/ctrl.py:Nope"), "controllers[0]: my/ctrl.py has no controller 'Nope'"),
    (lambda s: s.replace("my/ctrl.py:Bang", "my/none.py:Bang"), "controllers[0]: controller file "),
    (lambda s: s.replace("my/ctrl.py:Bang", "my/ctrl.py:sp"), "controllers[0]: controller 'my/ctrl.py:sp' is not "
                                                              "a class (it is module)"),
    (lambda s: s.replace("my/ctrl.py:Bang", "my/ctrl.py:Memory"), "controllers[0]: controller 'my/ctrl.py:Memory' is "
                                                                  "neither a block nor a class with the step() protocol"),
    (lambda s: s.replace("V_on = 5.0", "V_off = 5.0"), "controller.Bang: Bang has no parameter 'V_off'"),
    (lambda s: s.replace("pwm = 127.5", "duty = 0.5"), "controller.Constant: Constant(...) rejected the parameters"),
])
def test_own_controller_errors_are_one_line(scenario, edit, message):
    scenario.write_text(edit(SCENARIO))
    with pytest.raises(ScenarioError) as e:
        sc = load(scenario)
        run_scenario(sc, progress=False)
    text = str(e.value)
    assert text.startswith(f"{scenario}: ") and message in text and "\n" not in text, text
