"""The estimators are models of the rig, not copies of the plant: the open-loop stiffness estimator
(the controller-side SMA-3 model) carries a documented identification error unless a scenario sets
controller.estimator.mismatch = 0, and the self-sensing reads the measured, noisy R3."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import load
from smarobot.models.soft_robot import ESTIMATOR_MISMATCH, estimator_parameters
from smarobot.models.stiffness import StiffnessHeat, StiffnessPhase

ROOT = Path(__file__).resolve().parents[2]
PULSE = """
title = "a stiffness pulse"
duration = 60.0
dt = 0.05
controllers = ["estimated_force"]
record = ["S_b"]
[reference]
kind = "step"
at = 1.0
value = 30.0
[stiffness]
kind = "open_loop"
pulses = [[5, 25, 0.8]]
[[metrics]]
kind = "rms_error"
window = [5, 60]
"""


def test_default_mismatch_is_5_percent_of_h_and_1_K():
    p = estimator_parameters()
    assert ESTIMATOR_MISMATCH == {"h": 0.05, "T": 1.0}
    for k in ("a1", "a2", "a3", "a4"):
        assert p[f"stiffness_heat.{k}"] == pytest.approx(1.05 * StiffnessHeat.params[k].value, rel=1e-12)
    for k in ("A_s", "A_f", "M_s", "M_f"):
        assert p[f"stiffness_phase.{k}"] == pytest.approx(StiffnessPhase.params[k].value + 1.0, rel=1e-12)
    twin = estimator_parameters(0.0)
    assert all(v == (StiffnessHeat.params[k.split(".")[1]].value if "heat" in k
                     else StiffnessPhase.params[k.split(".")[1]].value) for k, v in twin.items())


@pytest.mark.parametrize("bad", [-0.5, 11.0, True, "1"])
def test_mismatch_out_of_range_is_an_error(bad):
    with pytest.raises(ValueError, match="estimator mismatch: expected a number in \\[0, 10\\]"):
        estimator_parameters(bad)


def test_scenario_mismatch_is_checked_in_one_line(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(PULSE + "\n[controller.estimator]\nmismatch = -1.0\n")
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "run", str(path), "-o", str(tmp_path / "o")],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 1 and len(p.stderr.strip().splitlines()) == 1
    assert "controller.estimator.mismatch: estimator mismatch: expected a number in [0, 10], got -1.0" in p.stderr


def s_b_error(tmp_path, extra=""):
    path = tmp_path / "pulse.toml"
    path.write_text(PULSE + extra)
    (run,) = run_scenario(load(path), progress=False)
    sig = run.result.signals
    return np.asarray(sig["S_b_est"]) - np.asarray(sig["S_b"])


def test_the_open_loop_estimator_is_not_the_plants_twin(tmp_path):
    """A 0.8 A pulse: with the default mismatch the estimate is off by up to about 30e-6 N m^2 (it
    predicts less stiffening, the wires cooling better and transforming 1 K later); with mismatch = 0
    it is the plant's own SMA-3 model, exact to the solver's tolerance."""
    default = s_b_error(tmp_path)
    twin = s_b_error(tmp_path, "\n[controller.estimator]\nmismatch = 0.0\n")
    assert 10e-6 < np.max(np.abs(default)) < 60e-6 and np.min(default) < 0
    assert np.max(np.abs(twin)) < 1e-9
