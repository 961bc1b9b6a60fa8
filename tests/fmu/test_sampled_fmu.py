"""Sampled blocks in the FMU: time events in CoSimulation (exact instants inside fmi2DoStep)
and ModelExchange (nextEventTime), run by fmpy CS, fmpy ME with its own solver and libcosim,
against the reference simulator of the same flat model."""

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from support.cosim import run_libcosim
from support.fmi import Instance, rejected
from support.sampled_models import Dump, FunctionsSampled, Mixed, Simultaneous, TwoClocks

from smarobot.fmu.build import build_fmu
from smarobot.models.examples import SampledPILoop
from smarobot.models.reference import ReferenceSimulator

CS_TIGHT = {"solver.rtol": 1e-10, "solver.atol": 1e-12}
DIAGRAMS = {"TwoClocks": TwoClocks, "Simultaneous": Simultaneous, "Mixed": Mixed, "SampledPILoop": SampledPILoop,
            "FunctionsSampled": FunctionsSampled, "Dump": Dump}
INPUT = {"Mixed": {"r": 0.7}, "SampledPILoop": {"r": 1.0}}
STEP = 0.03          # not a multiple of any period here


@pytest.fixture(scope="module")
def built(fmu_dir):
    out = {}
    for name, cls in DIAGRAMS.items():
        model = cls().compile()
        out[name] = (model, build_fmu(model, fmu_dir / f"{name}.fmu"))
    return out


def reference(model, stop, step=STEP, **inputs):
    return ReferenceSimulator(model, rtol=1e-11, atol=1e-13).simulate(stop, step, inputs=inputs)


def recorded(model):
    """Every output and memory: the counters, the held values, the continuous part."""
    return [v.name for v in model.outputs + model.memories]


def assert_agrees(res, ref, names, tol=1e-9):
    for n in names:
        scale = max(np.max(np.abs(ref[n])), 1.0)
        assert np.max(np.abs(res[n] - ref[n])) <= tol * scale, n


@pytest.mark.parametrize("name", list(DIAGRAMS))
def test_validates(built, name):
    assert validate_fmu(str(built[name][1])) == []


@pytest.mark.parametrize("name", list(DIAGRAMS))
def test_fmpy_cs_hits_every_instant_with_steps_that_are_not_a_multiple(built, name):
    model, path = built[name]
    stop = 1.02
    res = simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=stop, output_interval=STEP,
                       start_values={**CS_TIGHT, **INPUT.get(name, {})}, output=recorded(model))
    ref = reference(model, stop, **INPUT.get(name, {}))
    assert np.allclose(res["time"], ref["time"], atol=1e-12)
    assert_agrees(res, ref, recorded(model))
    if name == "Dump":          # z restarts from 0 at every instant; peak is z just before it
        assert np.allclose(res["z"], ref["time"] - 0.05 * np.floor(ref["time"] / 0.05 + 1e-9), atol=1e-12)
        assert np.allclose(res["dump.peak"][2:], 0.05, atol=1e-12)
    if name == "TwoClocks":     # floor(t / period) + 1 samples by time t, the one at t included
        assert np.array_equal(res["fast"], np.floor(ref["time"] / 0.05 + 1e-9) + 1)
        assert res["slow"][-1] == 13


@pytest.mark.parametrize("name", ["Mixed", "SampledPILoop", "TwoClocks", "Dump"])
def test_fmpy_me_with_its_own_solver_stops_at_next_event_time(built, name):
    model, path = built[name]
    stop = 1.02
    res = simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=stop, output_interval=STEP,
                       relative_tolerance=1e-10, start_values=INPUT.get(name, {}), output=recorded(model),
                       record_events=False)
    ref = reference(model, stop, **INPUT.get(name, {}))
    idx = np.searchsorted(res["time"], ref["time"] - 1e-9)
    assert np.allclose(res["time"][idx], ref["time"], atol=1e-9)
    assert_agrees({n: res[n][idx] for n in recorded(model)}, ref, recorded(model), tol=1e-7)
    counter = model.clocks[0].counter
    assert np.array_equal(res[counter][idx], ref[counter])


@pytest.mark.parametrize("name", ["Mixed", "TwoClocks"])
def test_libcosim_agrees_with_reference(built, name):
    model, path = built[name]
    stop = 1.02
    names = recorded(model)
    res = run_libcosim(path, stop, STEP, names, start={**CS_TIGHT, **INPUT.get(name, {})})
    ref = reference(model, stop, **INPUT.get(name, {}))
    assert_agrees(res, {n: ref[n][1:] for n in names}, names)


def test_simultaneous_swap_in_the_fmu(built):
    model, path = built["Simultaneous"]
    inst = Instance(path, "cs").initialize()
    seen = [inst.get("swap.a", "swap.b", "follow.m")]
    for k in range(5):
        inst.fmu.doStep(k * 0.05, 0.05)
        seen.append(inst.get("swap.a", "swap.b", "follow.m"))
    inst.free()
    # after an odd number of samples a, b = 2, 1; the follower holds swap.a from before the instant
    assert [tuple(s) for s in seen] == [(2, 1, 1), (1, 2, 2), (2, 1, 1), (1, 2, 2), (2, 1, 1), (1, 2, 2)]


def test_one_long_step_over_many_instants(built):
    model, path = built["Mixed"]
    inst = Instance(path, "cs").initialize({**CS_TIGHT, "r": 0.7})
    inst.fmu.doStep(0.0, 1.0)
    n, w, y = inst.get("integ.n_samples", "w", "y")
    inst.free()
    ref = reference(model, 1.0, 1.0, r=0.7)
    assert n == 21 and w == pytest.approx(0.7 * 0.05 * 21, rel=1e-12)
    assert y == pytest.approx(ref["y"][-1], abs=1e-9)


def test_fmu_state_keeps_the_sample_counter(built):
    model, path = built["Mixed"]
    inst = Instance(path, "cs").initialize({**CS_TIGHT, "r": 0.7})
    names = ("integ.n_samples", "w", "y", "integ.high")
    t = 0.0
    for _ in range(17):
        inst.fmu.doStep(t, STEP)
        t += STEP
    saved, at_save, t_save = inst.fmu.getFMUstate(), inst.get(*names), t
    first = []
    for _ in range(16):
        inst.fmu.doStep(t, STEP)
        t += STEP
        first.append(inst.get(*names))
    inst.fmu.setFMUstate(saved)
    assert inst.get(*names) == at_save and at_save[0] == 11       # samples 0 .. 0.5 at t = 0.51
    again, t = [], t_save
    for _ in range(16):
        inst.fmu.doStep(t, STEP)
        t += STEP
        again.append(inst.get(*names))
    inst.fmu.freeFMUstate(saved)
    inst.free()
    assert again == first and first[-1][0] == 20


def test_period_is_tunable_and_a_zero_period_is_an_error(built):
    _, path = built["TwoClocks"]
    inst = Instance(path, "cs").initialize({"fast.period": 0.1})
    inst.fmu.doStep(0.0, 0.95)
    assert inst.get("fast.count") == 10
    inst.free()
    inst = Instance(path, "cs")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.set({"slow.period": 0.0})
    msg = rejected(inst, inst.fmu.exitInitializationMode)
    assert msg == "sampled block slow: the sample period 0 must be positive and finite, the offset 0.01 finite"
    inst.free()


def test_me_reports_the_next_sample_instant(built):
    _, path = built["TwoClocks"]
    inst = Instance(path, "me").initialize()
    assert inst.get("fast.count", "slow.count") == [1.0, 0.0]      # the sample at t = 0, taken at initialisation
    info = inst.fmu.newDiscreteStates()
    assert not info[0]
    assert info[4] and info[5] == 0.01                         # the slow clock's first instant
    inst.fmu.enterContinuousTimeMode()
    inst.fmu.setTime(0.01)
    assert inst.fmu.completedIntegratorStep()[0]               # the importer is told to handle it
    inst.fmu.enterEventMode()
    info = inst.fmu.newDiscreteStates()
    assert inst.get("slow.count") == 1 and info[5] == 0.05
    inst.free()


def test_me_importer_that_passed_instants_gets_them_late_with_a_warning(built):
    _, path = built["TwoClocks"]
    inst = Instance(path, "me", logging=True).initialize()
    inst.fmu.newDiscreteStates()
    inst.fmu.enterContinuousTimeMode()
    inst.fmu.setTime(0.17)
    inst.fmu.enterEventMode()
    calls = 0
    while True:
        calls += 1
        info = inst.fmu.newDiscreteStates()
        if not info[0]:
            break
    assert inst.get("fast.count") == 4 and inst.get("slow.count") == 3      # 0.05, 0.1, 0.15; 0.01, 0.09, 0.17
    assert calls == 3 and info[5] == pytest.approx(0.2)
    warnings = [text for status, _, text in inst.messages if status == 1]
    assert warnings and "was passed (time is 0.17" in warnings[0]
    inst.free()


def test_sample_log_messages(built):
    _, path = built["TwoClocks"]
    inst = Instance(path, "cs", logging=True).initialize()
    inst.fmu.doStep(0.0, 0.06)
    inst.free()
    samples = [text for _, cat, text in inst.messages if cat == "logEvents" and text.startswith("sample")]
    assert samples == ["sample 0 of fast at t=0", "sample 0 of slow at t=0.01",
                       "sample 1 of fast at t=0.050000000000000003"]


def test_a_later_start_time_begins_with_the_next_instant(built):
    _, path = built["TwoClocks"]
    inst = Instance(path, "cs").initialize(start_time=0.12)
    assert inst.get("fast.n_samples", "fast.count") == [3.0, 0.0]
    inst.fmu.doStep(0.12, 0.03)
    assert inst.get("fast.count", "fast.stamp") == [1.0, pytest.approx(0.15)]
    inst.free()
