"""Every example FMU validates and runs in fmpy (CS and ME) and in libcosim, and all three
agree with the Python reference simulation of the same flat model.

Agreement metric: for each continuous state, max |fmu - reference| / max |reference| over
every communication point of the run; the bound is 1e-6.
"""

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from support.cosim import run_libcosim
from support.fmi import Instance

from smarobot.models.reference import ReferenceSimulator

NAMES = ["FirstOrderLag", "VanDerPol", "BouncingBall", "Thermostat", "Functions"]
TOL = 1e-6
# Inputs that change during the run, so zero-order hold and events at communication points are exercised.
INPUTS = {
    "FirstOrderLag": {"u": lambda t: 1.0 if t < 1.0 else -0.5},
    "VanDerPol": {"u": lambda t: 0.5 * np.sin(t)},
    "Thermostat": {"T_amb": lambda t: 5.0 if t < 300 else 15.0},
    "Functions": {"u": lambda t: 0.3 if t < 2.5 else -0.8},
}
CS_TIGHT = {"solver.rtol": 1e-10, "solver.atol": 1e-12}


@pytest.fixture(scope="module")
def references(example_fmus):
    refs = {}
    for name in NAMES:
        _, model, _ = example_fmus[name]
        exp = model.experiment
        sim = ReferenceSimulator(model, rtol=1e-11, atol=1e-12)
        refs[name] = sim.simulate(exp["stop_time"], exp["step_size"], inputs=INPUTS.get(name))
    return refs


def fmpy_input(name, model):
    """A structured input table for fmpy with the same zero-order hold as the reference."""
    if name not in INPUTS:
        return None
    exp = model.experiment
    t = np.arange(0.0, exp["stop_time"] + exp["step_size"] / 2, exp["step_size"])
    fields = [("time", np.float64)] + [(n, np.float64) for n in INPUTS[name]]
    # repeat each sample at the next instant: fmpy treats equal time stamps as a step (no interpolation)
    tt = np.repeat(t, 2)[1:]
    table = np.zeros(len(tt), dtype=fields)
    table["time"] = tt
    for n, f in INPUTS[name].items():
        table[n] = np.repeat([f(x) for x in t], 2)[:-1]
    return table


def relative_error(actual, expected):
    return np.max(np.abs(actual - expected)) / max(np.max(np.abs(expected)), 1e-300)


@pytest.mark.parametrize("name", NAMES)
def test_validates_without_problems(example_fmus, name):
    assert validate_fmu(str(example_fmus[name][2])) == []


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_fmpy_agrees_with_reference(example_fmus, references, name, fmi_type):
    _, model, path = example_fmus[name]
    exp, ref = model.experiment, references[name]
    states = [v.name for v in model.states]
    res = simulate_fmu(str(path), fmi_type=fmi_type, stop_time=exp["stop_time"], output_interval=exp["step_size"],
                       relative_tolerance=1e-10, start_values=CS_TIGHT if fmi_type == "CoSimulation" else {},
                       input=fmpy_input(name, model), output=states, record_events=False)
    # fmpy's ME result may hold extra samples at input events; compare on the communication grid
    idx = np.searchsorted(res["time"], ref["time"], side="right") - 1
    assert np.allclose(res["time"][idx], ref["time"], atol=1e-9)
    for s in states:
        assert relative_error(res[s][idx], ref[s]) < TOL, s


@pytest.mark.parametrize("name", NAMES)
def test_libcosim_agrees_with_reference(example_fmus, references, name):
    _, model, path = example_fmus[name]
    exp, ref = model.experiment, references[name]
    states = [v.name for v in model.states]
    res = run_libcosim(path, exp["stop_time"], exp["step_size"], states, start=CS_TIGHT, inputs=INPUTS.get(name))
    for s in states:
        assert relative_error(res[s], ref[s][1:]) < TOL, s


@pytest.mark.parametrize("name", ["VanDerPol", "BouncingBall", "Thermostat"])
def test_result_does_not_depend_on_the_communication_step(example_fmus, name):
    """Stepping by 1x, 10x and 100x the default interval gives the same states at common points."""
    _, model, path = example_fmus[name]
    stop, h = model.experiment["stop_time"], model.experiment["step_size"]
    finals = []
    for factor in (1, 10, 100):
        inst = Instance(path, "cs").initialize({"solver.rtol": 1e-8, "solver.atol": 1e-10})
        n = int(round(stop / (h * factor)))
        for k in range(n):
            inst.fmu.doStep(k * h * factor, h * factor)
        finals.append(np.array(inst.get(*[v.name for v in model.states]), ndmin=1))
        inst.free()
    scale = np.maximum(np.abs(finals[0]), 1e-3)
    for other in finals[1:]:
        assert np.max(np.abs(other - finals[0]) / scale) < 1e-5


def test_chattering_events_are_an_fmi_error(fmu_dir):
    from support.models import ChatterDiagram

    from smarobot.fmu.build import build_fmu

    path = build_fmu(ChatterDiagram(), fmu_dir / "Chatter.fmu")
    inst = Instance(path, "cs").initialize()
    with pytest.raises(FMICallException, match="fmi2DoStep failed with status 3"):
        inst.fmu.doStep(0.0, 2.0)
    assert "event iteration did not converge after 100 iterations at t=1" in inst.last_error()
