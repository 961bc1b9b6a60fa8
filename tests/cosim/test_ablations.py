"""Ablations as first-class runs (cosim/ablations.py): each is a run of its own, and each takes
away exactly what it says."""

from pathlib import Path

import numpy as np
import pytest

from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import ScenarioError, load

ROOT = Path(__file__).resolve().parents[2]


def short_fig09(tmp_path, ablations):
    s = (ROOT / "scenarios" / "fig09_step_stiffness.toml").read_text()
    s = s.replace("duration = 460.0", "duration = 130.0").replace("[340, 460]", "[100, 130]")
    s = s.replace("[220, 340]", "[100, 130]").replace("[100, 220]", "[100, 130]")
    s = s.replace("pulses = [[100, 120, 1.2], [220, 240, 0.8], [340, 360, 0.6]]", "pulses = [[100, 120, 1.2]]")
    s = s.replace('controllers = ["estimated_force", "tde"]',
                  f'controllers = ["estimated_force", "tde"]\nablations = {ablations!r}'.replace("'", '"'))
    path = tmp_path / "abl.toml"
    path.write_text(s)
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    path = short_fig09(tmp_path_factory.mktemp("abl"), ["frozen_stiffness", "ideal_sensor", "no_mismatch"])
    return {r.controller: r.result for r in run_scenario(load(path), progress=False)}


def test_each_ablation_is_a_run_where_it_applies(runs):
    assert list(runs) == ["estimated_force", "tde", "estimated_force+frozen_stiffness",
                          "estimated_force+ideal_sensor", "tde+ideal_sensor", "estimated_force+no_mismatch"]


def test_frozen_stiffness_holds_the_estimate_at_rest(runs):
    base, frozen = runs["estimated_force"]["S_b_est"], runs["estimated_force+frozen_stiffness"]["S_b_est"]
    assert np.ptp(frozen) == 0.0 and frozen[0] == pytest.approx(base[0])
    assert np.ptp(base) > 100e-6                        # the estimate itself follows the 1.2 A pulse


def test_ideal_sensor_reads_without_noise_and_steps(runs):
    def jitter(r):                                  # sample-to-sample scatter of the reading at rest (60-100 s)
        quiet = (r.time >= 60) & (r.time < 100)
        return np.std(np.diff(r["x_meas"][quiet]))
    assert jitter(runs["estimated_force+ideal_sensor"]) < 0.1 * jitter(runs["estimated_force"])


def test_no_mismatch_makes_the_estimate_the_plants_stiffness(runs):
    exact = runs["estimated_force+no_mismatch"]
    base = runs["estimated_force"]
    assert np.max(np.abs(exact["S_b_est"] - exact["S_b"])) < 0.1 * np.max(np.abs(base["S_b_est"] - base["S_b"]))


def test_an_unknown_ablation_is_a_one_line_error(tmp_path):
    path = short_fig09(tmp_path, ["frozen"])
    with pytest.raises(ScenarioError, match=r"abl.toml: ablations\[0\]: expected one of frozen_stiffness, "
                                            r"ideal_sensor, no_mismatch, got 'frozen'"):
        load(path)
