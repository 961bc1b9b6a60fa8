"""The studies' loop-FMU runs (cosim/loop_run.py): one FMU per loop structure with each
configuration's values set at instantiation gives what an FMU compiled for that configuration
gives; the study engine's fast path agrees with the master; loops that cannot be one FMU run on
the master. Real FMUs compiled by cc, short scenarios (6-24 s)."""

import shutil

import numpy as np
import pytest
import sympy as sp

from smarobot.controllers.references import position_reference
from smarobot.cosim.assembly import open_loops
from smarobot.cosim.cache import fmu_for
from smarobot.cosim.loop_fmu import export_loop
from smarobot.cosim.loop_run import (_run, lift_numbers, run_scenario_fast, start_values, structure_key,
                                     translated, value_shaped)
from smarobot.cosim.plant import FmuPlant
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import load
from smarobot.models.block import Block, Param, Port
from smarobot.models.diagram import block_equations
from smarobot.study.claims import summarise
from smarobot.study.engine import Task, run_task
from smarobot.study.overrides import read_data

SHORT = """
title = "short step"
duration = 6.0
dt = 0.05
seed = 3
controllers = ["tde"]

[plant]
parameters = { "flex.adc_bits" = 12 }

[reference]
kind = "step"
at = 1.0
value = 40.0

[[metrics]]
kind = "rms_error"
window = [3, 6]
name = "e_RMS 3-6 s"
"""

# two configurations: plant parameters, the controller's gains and the reference level all differ
CONFIGS = ({}, {"plant.parameters.tendon_phase.A_s": 70.0, "plant.parameters.flex.noise_std": 0.002,
                "controller.tde.B": 0.02, "reference.value": 55.0})


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = tmp_path_factory.mktemp("fast") / "short.toml"
    path.write_text(SHORT)
    return path


@pytest.mark.slow
def test_a_cached_fmu_with_a_configurations_values_is_the_fmu_compiled_for_it(short, tmp_path):
    """Configuration 2 run on the FMU compiled for configuration 1 (its values set as start values)
    equals, bit for bit at every point, configuration 2 on an FMU compiled fresh from its own loop."""
    scs = [Task(str(short), read_data(short), c).scenario() for c in CONFIGS]
    keys, cached = [], []
    for sc in scs:
        with open_loops(sc) as loops:
            ld, key = translated(sc, "tde", loops)
        keys.append(key)
        cached.append(run_scenario_fast(sc)[0])
    assert keys[0] == keys[1] and cached[0].fmu == cached[1].fmu          # one FMU for both
    path, ld, _ = export_loop(scs[1], "tde", tmp_path / "fresh.fmu")
    with FmuPlant(path, instance_name="fresh") as fresh:
        own = _run(fresh, dict(ld.start), list(cached[1].result.signals), scs[1].dt, scs[1].duration, False)
    for s in ("x_meas", "x", "V_sma2", "x_ref"):
        assert np.array_equal(own[s], cached[1].result[s]), s
    # and the configurations really differ (the values reached the cached FMU)
    assert np.max(np.abs(cached[0].result["x_ref"] - cached[1].result["x_ref"])) == pytest.approx(15.0)
    assert np.max(np.abs(cached[0].result["x"] - cached[1].result["x"])) > 1.0


@pytest.mark.slow
def test_run_task_on_the_loop_fmu_agrees_with_the_master(short):
    """The same metrics, ties and health within 1e-4 mm (the loop FMU integrates the plant with one
    step sequence for plant and estimator: integrator-tolerance differences, far below the 0.1 mm
    tie floor)."""
    data = read_data(short)
    data["controllers"] = ["estimated_force", "tde"]
    for overrides in CONFIGS:
        fast = run_task(Task(str(short), data, overrides, fast=True), summarise)
        master = run_task(Task(str(short), data, overrides, fast=False), summarise)
        assert set(fast["runs"]) == set(master["runs"]) == {"estimated_force", "tde"}, (fast, master)
        for c, m in master["runs"].items():
            f = fast["runs"][c]
            assert f["health"]["healthy"] == m["health"]["healthy"]
            assert f["ties"] == pytest.approx(m["ties"], abs=1e-9)
            for name, v in m["metrics"].items():
                assert f["metrics"][name] == pytest.approx(v, abs=1e-4), (c, name)


def test_a_plant_that_is_not_a_catalog_build_runs_on_the_master(short, tmp_path):
    """A copy of the plant FMU is not a diagram the loop FMU can compile: the master runs it, no error."""
    shutil.copy(fmu_for("SoftRobot", "the test"), tmp_path / "Plant.fmu")
    text = short.read_text().replace('parameters = { "flex.adc_bits" = 12 }',
                                     f'fmu = "{tmp_path / "Plant.fmu"}"\nparameters = {{ "flex.adc_bits" = 12 }}')
    (tmp_path / "own.toml").write_text(text)
    sc = load(tmp_path / "own.toml")
    fast, master = run_scenario_fast(sc)[0], run_scenario(sc, progress=False)[0]
    assert fast.fmu == master.fmu == tmp_path / "Plant.fmu"
    assert fast.metrics == master.metrics and np.array_equal(fast.result["x"], master.result["x"])


def test_an_expr_references_numbers_are_parameters():
    """Two formulas that differ only in their numbers give one block class (one structure), and
    the lifted block's outputs are the formula's."""
    time = sp.Symbol("time", real=True)
    blocks = [position_reference("expr", expr=f"{o} + {a}*sin(0.01*pi*(t - 10))", start=10.0, initial=o)
              for o, a in ((45, 15), (41.5, 12.25))]
    lifted = [lift_numbers(b) for b in blocks]
    assert type(lifted[0]) is type(lifted[1]) and type(lifted[0]) is not type(blocks[0])
    def outputs(blk, at):
        eq = block_equations(blk, "reference")
        values = {sym: blk.param_value(name) for name, sym in eq["p"].items()} | {time: at}
        return {port: float(e.xreplace(values)) for port, e in eq["out"].items()}

    for b, lb in zip(blocks, lifted):
        for at in (3.0, 47.3, 120.0):
            want, got = outputs(b, at), outputs(lb, at)
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12), at
            assert want["x_ref_dot"] != 0.0 or at < 10.0


class _Shaped(Block):
    """A block that reads its parameter as a Python number: its equations change with the value."""
    params = {"k": Param(2.0, "1", "a gain read at generation time")}
    outputs = {"y": Port("1", "k as a literal")}

    def output(self, t, x, u, p):
        return {"y": sp.Float(self.param_value("k"))}


def test_value_shaped_classes_are_found():
    """A block whose equations read a value as a number is shaped (its values go into the key);
    the reference blocks, whose values are symbols, are not."""
    assert value_shaped(_Shaped)
    assert not value_shaped(type(position_reference("step", at=1.0, value=40.0)))
    assert not value_shaped(type(position_reference("square", segments=[[0, 10, 40.0], [10, 20, 50.0]])))


@pytest.mark.slow
def test_no_class_of_a_loop_is_value_shaped(short):
    """No block of the loop (plant, controller, references, holds) reads a value as a Python
    number, so the structure key holds no values; and start_values covers every parameter."""
    sc = Task(str(short), read_data(short), {}).scenario()
    with open_loops(sc) as loops:
        ld, key = translated(sc, "tde", loops)
    assert [n for n, b in ld.diagram.blocks.items() if value_shaped(type(b))] == []
    start = start_values(ld)
    assert start["controller.B"] == ld.diagram.blocks["controller"].param_value("B")
    assert all(f"{n}.{k}" in start for n, b in ld.diagram.blocks.items() for k in b.params)
    assert len(key) == 20 and structure_key(ld) == key
