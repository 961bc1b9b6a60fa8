"""The SSP archive writer: a sampled PI around the first-order-lag example, written with write_ssp and run
by both SSP importers (fmpy's simulate_ssp and libcosim's from_ssp_file), which agree to 1e-9; the
parameter sets bound in the archive; the step size libcosim reads; and the refusals."""

import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd, read_ssv
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver

from smarobot.fmu.build import build_fmu
from smarobot.fmu.ssp import NS, OSP, SSC, SSD, Component, SspError, write_ssp
from smarobot.models import Diagram
from smarobot.models.examples.first_order_lag import FirstOrderLag
from smarobot.models.examples.sampled_pi import SampledPI

STOP, STEP = 5.0, 0.05
N = round(STOP / STEP)
LOOP = [("pi", "u", "plant", "u"), ("plant", "y", "pi", "y")]
PARAMS = {"pi": {"pi.Kp": 0.8}, "plant": {"lag.T": 0.3}}      # defaults: Kp 0.5, T 0.5


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """{"pi": the example's SampledPI alone (inputs r, y; output u), "plant": the FirstOrderLag example}."""
    folder = tmp_path_factory.mktemp("ssp_fmus")
    pi = Diagram(name="PI", blocks={"pi": SampledPI()}, inputs={"r": "pi.r", "y": "pi.y"}, outputs={"u": "pi.u"})
    return {"pi": build_fmu(pi.compile(), folder / "PI.fmu"),
            "plant": build_fmu(FirstOrderLag().compile(), folder / "FirstOrderLag.fmu")}


def loop_ssp(fmus, path, params=PARAMS, **kw):
    args = dict(start_time=0.0, stop_time=STOP, step_size=STEP) | kw
    return write_ssp(path, "loop", [Component(n, fmus[n], params.get(n, {})) for n in ("pi", "plant")], LOOP, **args)


def libcosim(path, steps, zero_first=True):
    """{"ns": libcosim's time at the end, "pi.u", "plant.y", "pi.Kp", "lag.T": after each of `steps` steps}
    of libcosim's execution of the archive. zero_first: the connected inputs are 0 in the first step, as in
    fmpy (libcosim would give them the initial outputs: 1.0 for pi.u, its sample at t = 0)."""
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(path))          # the .ssp itself: libcosim unzips it
    slave = {s.name.decode(): s.index for s in ex.slave_infos()}
    vr = {n: {v.name.decode(): v.reference for v in ex.slave_variables(slave_index=i)} for n, i in slave.items()}
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    man = CosimManipulator.create_override()
    ex.add_manipulator(manipulator=man)
    inputs = [(slave[b], vr[b][inp]) for _, _, b, inp in LOOP]
    for i, ref in inputs if zero_first else ():
        man.slave_real_values(slave_index=i, variable_references=[ref], values=[0.0])
    names = [("pi", "u"), ("plant", "y"), ("pi", "pi.Kp"), ("plant", "lag.T")]
    rec = np.empty((steps, len(names)))
    for k in range(steps):
        assert ex.step(step_count=1)
        if k == 0 and zero_first:
            for i, ref in inputs:
                man.reset_variables(slave_index=i, variable_type=CosimVariableType.REAL, variable_references=[ref])
        rec[k] = [obs.last_real_values(slave_index=slave[c], variable_references=[vr[c][v]])[0] for c, v in names]
    out = {"ns": ex.status().current_time}
    return out | {(v if "." in v else f"{c}.{v}"): rec[:, j] for j, (c, v) in enumerate(names)}


def prefixed(path):
    """The archive's .ssv files as the one parameter set fmpy's simulate_ssp takes: names "component.variable"."""
    params = [Parameter(name=f"{c}.{p.name}", type=p.type, value=p.value)
              for c in ("pi", "plant") for p in read_ssv(str(path), resource=f"resources/{c}.ssv").parameters]
    return ParameterSet(name="all", parameters=params)


def test_archive_holds_the_system(fmus, tmp_path):
    path = loop_ssp(fmus, tmp_path / "loop.ssp")
    z = zipfile.ZipFile(path)
    assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/pi.fmu", "resources/pi.ssv",
                                    "resources/plant.fmu", "resources/plant.ssv"]
    assert z.read("resources/pi.fmu") == fmus["pi"].read_bytes()
    ssd = read_ssd(str(path), validate=True)              # the SSD and both .ssv against fmpy's SSP 1.0 schema
    pi, plant = ssd.system.elements
    assert [(c.name, c.kind) for c in pi.connectors] == [("y", "input"), ("u", "output")]   # r: not connected
    assert [(c.name, c.kind) for c in plant.connectors] == [("u", "input"), ("y", "output")]
    assert [b.source for b in plant.parameterBindings] == ["resources/plant.ssv"]
    bound = plant.parameterBindings[0].parameterValues[0].parameters
    assert [(p.name, float(p.value)) for p in bound] == [("lag.T", 0.3)]
    assert [(u.name, u.kg, u.m, u.s, u.A) for u in ssd.units] == [("V", 1, 2, -3, -1)]
    root = ET.fromstring(z.read("SystemStructure.ssd"))
    assert root.find(f"{{{SSD}}}System//{{{SSD}}}Connector/{{{SSC}}}Real").get("unit") == "V"
    exp = root.find(f"{{{SSD}}}DefaultExperiment")
    assert (exp.get("startTime"), exp.get("stopTime")) == ("0.0", "5.0")
    assert exp.find(f".//{{{OSP}}}FixedStepAlgorithm").get("baseStepSize") == "0.05"


def test_fmpy_and_libcosim_agree(fmus, tmp_path):
    path = loop_ssp(fmus, tmp_path / "loop.ssp")
    lc = libcosim(path, N)
    fm = simulate_ssp(str(path), stop_time=STOP, step_size=STEP, parameter_set=prefixed(path))
    # fmpy adds up its time and takes one more step than 5.0 / 0.05; its row t holds the values at t + step
    assert len(fm) == N + 1 and np.allclose(fm["time"][:N], STEP * np.arange(N), atol=1e-9)
    for name in ("pi.u", "plant.y"):
        assert np.max(np.abs(fm[name][:N] - lc[name])) < 1e-9, name
    assert lc["ns"] == STOP * NS and np.ptp(lc["plant.y"]) > 0.5          # a run that moved, to the end


def test_parameter_sets_take_effect_in_libcosim_and_in_fmpy_only_when_passed(fmus, tmp_path):
    bound = libcosim(loop_ssp(fmus, tmp_path / "bound.ssp"), N)
    assert (bound["pi.Kp"] == 0.8).all() and (bound["lag.T"] == 0.3).all()
    plain = libcosim(loop_ssp(fmus, tmp_path / "plain.ssp", params={}), N)
    assert (plain["pi.Kp"] == 0.5).all() and (plain["lag.T"] == 0.5).all()
    assert np.max(np.abs(bound["plant.y"] - plain["plant.y"])) > 0.05
    # fmpy's simulate_ssp does not apply the archive's ParameterBindings by itself: the default trajectory
    ignored = simulate_ssp(str(tmp_path / "bound.ssp"), stop_time=STOP, step_size=STEP)
    assert np.max(np.abs(ignored["plant.y"][:N] - plain["plant.y"])) < 1e-9


def test_libcosim_takes_the_step_and_start_from_the_annotation(fmus, tmp_path):
    """0.0157 s: libcosim truncates 0.0157 * 1e9 to 15699999 ns; the archive says what lands on 15700000."""
    assert math.trunc(0.0157 * NS) == 15_699_999
    path = loop_ssp(fmus, tmp_path / "odd.ssp", start_time=0.0157, stop_time=0.0157 * 21, step_size=0.0157)
    lc = libcosim(path, 20, zero_first=False)
    assert lc["ns"] == 21 * 15_700_000


def test_unconnected_input_keeps_its_start_value(fmus, tmp_path):
    """pi.r (start 1.0) is not listed, so neither importer touches it (fmpy would wire it to a stale output)."""
    path = loop_ssp(fmus, tmp_path / "loop.ssp", params={})
    fm = simulate_ssp(str(path), stop_time=STOP, step_size=STEP)
    assert "pi.r" not in fm.dtype.names
    assert fm["plant.y"][N - 1] == pytest.approx(1.0, abs=0.02)         # y settles on r = 1


def _case(fmus, **change):
    comps = [Component("pi", fmus["pi"], {}), Component("plant", fmus["plant"], {})]
    args = dict(name="loop", components=comps, connections=list(LOOP), start_time=0.0, stop_time=STOP, step_size=STEP)
    for key, value in change.items():
        args[key] = value(comps, fmus) if callable(value) else value
    return args


REFUSALS = {
    "path traversal": (dict(components=lambda c, f: [Component("../x", f["pi"], {}), c[1]]), "'../x'"),
    "space in name": (dict(components=lambda c, f: [Component("a b", f["pi"], {}), c[1]]), "'a b'"),
    "empty name": (dict(components=lambda c, f: [Component("", f["pi"], {}), c[1]]), "''"),
    "duplicate name": (dict(components=lambda c, f: [c[0], Component("pi", f["plant"], {})]), "'pi'"),
    "unknown component": (dict(connections=[("pi", "u", "lag", "u")]), "'lag'"),
    "unknown variable": (dict(connections=[("pi", "v", "plant", "u")]), "'v'"),
    "output to output": (dict(connections=[("pi", "u", "plant", "y")]), "plant.y is output"),
    "input to input": (dict(connections=[("pi", "y", "plant", "u")]), "pi.y is input"),
    "duplicate input": (dict(connections=LOOP + [("pi", "u", "plant", "u")]), "plant.u is already connected"),
    "unknown parameter": (dict(components=lambda c, f: [Component("pi", f["pi"], {"pi.Kd": 1.0}), c[1]]), "'pi.Kd'"),
    "input as parameter": (dict(components=lambda c, f: [Component("pi", f["pi"], {"r": 1.0}), c[1]]), "'r'"),
    "nan parameter": (dict(components=lambda c, f: [Component("pi", f["pi"], {"pi.Kp": math.nan}), c[1]]), "'pi.Kp'"),
    "step not dividing": (dict(step_size=0.03), "step_size 0.03"),
    "zero step": (dict(step_size=0.0), "step_size 0.0"),
    "infinite start": (dict(start_time=-math.inf), "start_time"),
    "stop before start": (dict(start_time=6.0), "stop_time 5.0"),
    "not an FMU": (dict(components=lambda c, f: [Component("pi", f["pi"].with_suffix(".xml"), {}), c[1]]), "'pi'"),
}


@pytest.mark.parametrize("case", REFUSALS)
def test_refusals_name_the_culprit_and_leave_no_file(fmus, tmp_path, case):
    change, named = REFUSALS[case]
    with pytest.raises(SspError) as err:
        write_ssp(tmp_path / "bad.ssp", **_case(fmus, **change))
    message = str(err.value)
    assert named in message and "\n" not in message, message
    assert list(tmp_path.iterdir()) == []


def test_path_must_end_in_ssp(fmus, tmp_path):
    with pytest.raises(SspError, match="expected a file name ending in .ssp"):
        write_ssp(tmp_path / "loop.zip", **_case(fmus))
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_the_old_archive(fmus, tmp_path, monkeypatch):
    path = loop_ssp(fmus, tmp_path / "loop.ssp")
    before = path.read_bytes()

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(zipfile.ZipFile, "write", full_disk)
    with pytest.raises(OSError):
        loop_ssp(fmus, path, params={})
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["loop.ssp"]
