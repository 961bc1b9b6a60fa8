"""The paper's controllers exported alone (smarobot export NAME: one block wrapped into a diagram),
run by fmpy (CS) and libcosim, against the master's native adapter (cosim/blocks.py) on the same
input sequence.

Instants: the FMU takes a sample at t_k when a communication step ends there, with the inputs set
before that step. So the importer sets the input of t_k, then steps to t_k (the first sample, at
t_0, is taken at initialisation with the inputs set there): the FMU's outputs at t_k are then the
native block's step(t_k, u_k). An importer that sets u_k at t_k and then steps to t_{k+1} (the
Python master's order for a plant) has every sample see the previous step's inputs: one step later
(docs/fmu.md, "A block exported alone")."""

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from support.cosim import run_libcosim
from support.fmi import Instance

from smarobot.controllers import EstimatedForceController, TimeDelayController
from smarobot.cosim.blocks import native
from smarobot.fmu.build import build_fmu
from smarobot.controllers.exportable import diagram as resolve
from smarobot.controllers.nodes import BLOCKS

DT, N = 0.05, 400


def _inputs(cls, seed=3) -> list:
    """N input rows: a reference stepping 30 -> 45 mm with its derivatives (a ramp between), a measured
    position that follows it with noise, a stiffness estimate that steps (estimated force)."""
    rng = np.random.default_rng(seed)
    t = DT * np.arange(N)
    x_ref = np.where(t < 2.0, 30.0, np.minimum(45.0, 30.0 + 5.0 * (t - 2.0)))
    x_ref_dot = np.where((t >= 2.0) & (x_ref < 45.0), 5.0, 0.0)
    x_meas = 30.0 + np.cumsum(rng.normal(0.0, 0.3, N)) * 0.2 + 0.8 * (x_ref - 30.0)
    S_b = np.where(t < 10.0, 662.7e-6, 750e-6)
    table = {"x_ref": x_ref, "x_ref_dot": x_ref_dot, "x_ref_ddot": np.zeros(N), "x_meas": x_meas, "S_b_est": S_b}
    return [{n: float(table[n][k]) for n in cls.inputs} for k in range(N)]


def _native(cls, rows) -> dict:
    c = native(cls, DT)
    out = [c.step(k * DT, u) for k, u in enumerate(rows)]
    return {n: np.array([y[n] for y in out]) for n in cls.outputs}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("controllers")
    return {cls: build_fmu(resolve(cls.__name__).compile(), folder / f"{cls.__name__}.fmu")
            for cls in (TimeDelayController, EstimatedForceController)}


CLASSES = [TimeDelayController, EstimatedForceController]


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_validates_with_the_block_as_the_fmu(fmus, cls):
    assert validate_fmu(str(fmus[cls])) == []
    inst = Instance(fmus[cls])
    names = {v.name: v.causality for v in inst.md.modelVariables}
    assert all(names[p] == "input" for p in cls.inputs) and all(names[p] == "output" for p in cls.outputs)
    assert names["controller.period"] == "parameter" and inst.md.defaultExperiment.stepSize == "0.05"
    inst.free()


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_fmpy_cs_equals_the_native_adapter(fmus, cls):
    rows = _inputs(cls)
    expected = _native(cls, rows)
    inst = Instance(fmus[cls])
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.set(rows[0])                                   # the inputs of the first sample, at t = 0
    inst.fmu.exitInitializationMode()
    got = {n: np.empty(N) for n in cls.outputs}
    for k in range(N):
        if k:
            inst.set(rows[k])                           # the inputs of t_k, then the step that ends at t_k
            inst.fmu.doStep(currentCommunicationPoint=(k - 1) * DT, communicationStepSize=DT)
        for n in cls.outputs:
            got[n][k] = inst.get(n)
    assert inst.get("controller.n_samples") == N
    inst.free()
    for n in cls.outputs:
        np.testing.assert_allclose(got[n], expected[n], rtol=1e-12, atol=1e-12 * np.max(np.abs(expected[n])),
                                   err_msg=n)
    assert np.ptp(expected[list(cls.outputs)[0]]) > 0.5          # the command moves (the test can fail)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_libcosim_equals_the_native_adapter(fmus, cls):
    rows = _inputs(cls)
    expected = _native(cls, rows)
    # libcosim applies the values given before step k (t_k -> t_k+1): the inputs of t_k+1
    inputs = {n: (lambda t, n=n: rows[min(N - 1, int(round(t / DT)) + 1)][n]) for n in cls.inputs}
    res = run_libcosim(fmus[cls], (N - 1) * DT, DT, list(cls.outputs), start=rows[0], inputs=inputs)
    for n in cls.outputs:
        np.testing.assert_allclose(res[n], expected[n][1:], rtol=1e-12, atol=1e-12 * np.max(np.abs(expected[n])),
                                   err_msg=n)


def test_a_master_order_importer_sees_the_inputs_one_step_late(fmus):
    """Set u_k at t_k, then step to t_k+1 (a plant master's order): the sample at t_k+1 sees u_k."""
    cls = TimeDelayController
    rows = _inputs(cls)
    inst = Instance(fmus[cls])
    inst.initialize(start=rows[0])
    got = [inst.get("V_sma2")]
    for k in range(1, 60):
        inst.set(rows[k - 1])
        inst.fmu.doStep(currentCommunicationPoint=(k - 1) * DT, communicationStepSize=DT)
        got.append(inst.get("V_sma2"))
    inst.free()
    shifted = _native(cls, [rows[0]] + rows[:59])["V_sma2"]    # the native block fed u_k-1 at t_k
    np.testing.assert_allclose(got, shifted, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(np.array(got) - _native(cls, rows[:60])["V_sma2"])) > 1e-3


def test_catalog_and_cli_names():
    d = resolve("EstimatedForceController")
    assert list(d.blocks) == ["controller"] and d.inputs["x_meas"] == "controller.x_meas"
    assert d.experiment == {"stop_time": 10.0, "step_size": 0.05}
    assert list(resolve("FlexSensorReader").blocks) == ["reader"]


def test_cli_exports_a_controller_by_its_registry_name(tmp_path):
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "export", "pi", "-o", str(tmp_path / "pi.fmu")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[0].startswith("compiled IncrementalPI: 0 states, 3 inputs, 1 outputs")
    assert p.stdout.strip().splitlines()[-1] == str(tmp_path / "pi.fmu") and validate_fmu(str(tmp_path / "pi.fmu")) == []


@pytest.mark.parametrize("name", list(BLOCKS))
def test_every_block_exports_with_descriptions_and_units(name):
    """Each block of the loop compiles alone; every FMU variable has a description and a unit
    (parameters: docs/controllers.md)."""
    from smarobot.fmu.codegen import FmuLayout

    d = resolve(name)
    layout = FmuLayout(d.compile())
    assert [v.name for v in layout.variables if not (v.description and v.unit)] == []
    (instance, blk), = d.blocks.items()
    if "period" in blk.params:                              # a sampled block: its period is a parameter
        assert layout.by_name[f"{instance}.period"].kind == "parameter"
        assert d.experiment["step_size"] == blk.param_value("period")
