"""The loop is described once: a scenario's controllers are resolved when it is loaded, each loop
is assembled once and its FMUs opened once for the check and the run of `smarobot run`, and a
user's controller file runs once. Counted on the real path (real FMUs, the real CLI)."""

import collections
import functools

import pytest

from smarobot.controllers.nodes import CONTROLLER, ESTIMATOR, NODES
from smarobot.cosim import assembly, loop
from smarobot.cosim import plant as plant_module
from smarobot.cosim.scenario import load
from smarobot.cosim.spec import SECTIONS
from smarobot.tools import cli

CONTROLLER_FILE = '''
from pathlib import Path

Path(__file__).with_suffix(".runs").open("a").write("ran\\n")     # one line each time the file runs

from smarobot.controllers.pi import IncrementalPI


class Mine(IncrementalPI):
    """The incremental PI under another name: a user's file."""
'''

SCENARIO = '''
title = "two controllers, one of them a user's file"
duration = 2.0
dt = 0.05
controllers = ["estimated_force", "mine.py:Mine"]

[reference]
kind = "step"
at = 0.5
value = 30.0

[stiffness]
kind = "open_loop"
pulses = [[1.0, 1.5, 1.2]]
'''


@pytest.fixture
def counted(monkeypatch):
    counts = collections.Counter()

    def count(module, name):
        f = getattr(module, name)

        @functools.wraps(f)
        def wrapper(*args, **kwargs):
            counts[name] += 1
            return f(*args, **kwargs)
        monkeypatch.setattr(module, name, wrapper)

    count(loop, "resolve")
    count(assembly, "assemble")
    count(assembly, "plant_start_values")
    opened = plant_module.FmuPlant.__init__

    def opening(self, path, instance_name="plant"):
        counts[f"open {instance_name}"] += 1
        opened(self, path, instance_name)
    monkeypatch.setattr(plant_module.FmuPlant, "__init__", opening)
    return counts


def test_a_run_resolves_assembles_and_opens_once(tmp_path, counted):
    (tmp_path / "mine.py").write_text(CONTROLLER_FILE)
    (tmp_path / "s.toml").write_text(SCENARIO)
    assert cli.main(["run", str(tmp_path / "s.toml"), "-o", str(tmp_path / "out"), "--quiet"]) == 0
    assert counted["resolve"] == 2                   # each controller, when the scenario is loaded
    assert counted["assemble"] == 2                  # each loop, for its check and its run
    assert counted["open plant"] == 1 and counted[f"open {ESTIMATOR}"] == 1
    assert counted["plant_start_values"] == 3        # the calibration's, and each loop's
    assert (tmp_path / "mine.runs").read_text() == "ran\n"
    assert (tmp_path / "out" / "s_Mine.csv").is_file()


def test_the_loop_spec_names_each_node_once(tmp_path):
    (tmp_path / "mine.py").write_text(CONTROLLER_FILE)
    (tmp_path / "s.toml").write_text(SCENARIO.replace("[stiffness]\nkind = \"open_loop\"\npulses = [[1.0, 1.5, 1.2]]",
                                                      "[stiffness]\nkind = \"closed_loop\"\n"
                                                      "segments = [[0.5, 2.0, \"700\"]]\n"
                                                      "[controller.stiffness_controller]\nc1 = 2.0"))
    sc = load(tmp_path / "s.toml")
    ls = sc.loop("Mine")
    assert sc.loop("mine.py:Mine") is ls and ls.name == "Mine" and ls.cls.__name__ == "Mine"
    names = [n.name for n in ls.nodes]
    assert names == ["reference", "reader", "stiffness_reference", "self_sensing", "stiffness_controller", CONTROLLER]
    assert set(names) <= set(NODES) and len(set(names)) == len(names)
    # the [controller.stiffness_controller] table belongs to the node of the same name, and to no other
    assert ls.node("stiffness_controller").table == {"c1": 2.0}
    assert ls.node("stiffness_controller").cls is SECTIONS["stiffness_controller"]
    assert not ls.estimator and ls.closed_loop
    assert not sc.loop("estimated_force").estimator          # closed loop: S_b_est is the self-sensing's S_a
    with pytest.raises(KeyError):
        sc.loop("tde")


def test_prepare_computes_the_calibration_a_sweep_warms(tmp_path, monkeypatch):
    """Loops calibrate on first use; a sweep's warm-up (runner.prepare) must still compute it."""
    from smarobot.cosim import runner

    calls = []
    real = assembly.plant_calibration
    monkeypatch.setattr(assembly, "plant_calibration", lambda sc, plant: calls.append(sc) or real(sc, plant))
    (tmp_path / "mine.py").write_text(CONTROLLER_FILE)
    (tmp_path / "s.toml").write_text(SCENARIO)
    runner.prepare(load(tmp_path / "s.toml"))
    assert len(calls) == 1
