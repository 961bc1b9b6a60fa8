"""FMI 3.0 from the same declaration: the SoftRobot plant exported as an FMI 3.0 FMU validates in
fmpy, simulates in ModelExchange and CoSimulation, and equals the FMI 2.0 FMU of the same model
(same inputs, same parameters) to 1e-9 relative; misuse of the FMI 3 API returns fmi3Error with a
log message, never a crash.

Agreement metric: for each output, max |fmi3 - fmi2| / max |fmi2| over every recorded point.
"""

import ctypes
import json
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3Error
from fmpy.validation import validate_fmu

from smarobot.fmu.build import BuildError, build_fmu
from smarobot.fmu.codegen import generate
from smarobot.models import examples
from smarobot.models.soft_robot import SoftRobot

# Heated into the SMA-2 transformation and cooled back, with an SMA-3 pulse: events on both wires.
STOP = 30.0
SWITCHES = {"V_sma2": [(0.0, 3.5), (2.0, 4.3), (20.0, 3.5)], "i_sma3": [(0.0, 0.0), (5.0, 1.0), (15.0, 0.0)]}
SETTINGS = {"flex.noise_std": 1e-3, "tendon_heat.h": 60.0}    # a non-default parameter on each side


def _input_signal() -> np.ndarray:
    """Piecewise-constant inputs as fmpy input rows, each switch a repeated time."""
    times = sorted({0.0, STOP} | {t for steps in SWITCHES.values() for t, _ in steps})
    rows = []

    def value(name, t, before):
        v = None
        for ts, x in SWITCHES[name]:
            if ts < t or (ts == t and not before):
                v = x
        return v if v is not None else SWITCHES[name][0][1]

    for t in times:
        if t > 0.0:
            rows.append((t, *(value(n, t, True) for n in SWITCHES)))
        rows.append((t, *(value(n, t, False) for n in SWITCHES)))
    return np.array(rows, dtype=[("time", np.float64)] + [(n, np.float64) for n in SWITCHES])


@pytest.fixture(scope="module")
def plants(tmp_path_factory):
    """{2: path, 3: path}: the SoftRobot plant as FMI 2.0 and FMI 3.0 FMUs of one compiled model."""
    folder = tmp_path_factory.mktemp("fmi3")
    model = SoftRobot().compile()
    return {v: build_fmu(model, folder / f"SoftRobot{v}.fmu", fmi_version=v) for v in (2, 3)}


def _run(path, kind):
    return simulate_fmu(str(path), fmi_type=kind, stop_time=STOP, output_interval=0.05, input=_input_signal(),
                        start_values=SETTINGS, relative_tolerance=1e-8)


def test_fmi3_plant_validates(plants):
    assert validate_fmu(str(plants[3])) == []
    md = read_model_description(str(plants[3]))
    assert md.fmiVersion == "3.0"
    assert md.guid == read_model_description(str(plants[2])).guid      # instantiationToken = the FMI 2 guid
    assert md.modelExchange is not None and md.coSimulation is not None
    assert {v.type for v in md.modelVariables} == {"Float64"}
    assert [v.name for v in md.modelVariables if v.causality == "independent"] == ["time"]
    assert len(md.eventIndicators) == len(SoftRobot().compile().events) == 9
    by_vr = {v.valueReference: v for v in md.modelVariables}
    for der in md.derivatives:                                  # ModelStructure by value reference
        assert der.variable.name == f"der({der.variable.derivative.name})"
        assert by_vr[der.variable.valueReference] is der.variable
    with zipfile.ZipFile(plants[3]) as z:
        names = set(z.namelist())
    assert {"sources/buildDescription.xml", "sources/fmi3_api.c", "binaries/x86_64-linux/SoftRobot.so"} <= names
    assert "sources/fmi2_api.c" not in names


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_fmi3_equals_fmi2_on_the_plant(plants, kind):
    r2, r3 = _run(plants[2], kind), _run(plants[3], kind)
    assert len(r2) == len(r3) and r3["time"][-1] == pytest.approx(STOP)
    outputs = [n for n in r2.dtype.names if n != "time"]
    assert "x" in outputs and "T2" in outputs
    worst = max(np.max(np.abs(r3[n] - r2[n])) / max(np.max(np.abs(r2[n])), 1e-300) for n in outputs)
    assert worst <= 1e-9
    assert np.max(r2["x"]) > 5.0          # the run moved the tip: not a comparison of two resting plants


def test_fmi3_parameter_reaches_the_run(plants):
    """A start value set through FMI 3 changes the result as it does through FMI 2 (not both ignored)."""
    base = simulate_fmu(str(plants[3]), stop_time=5.0, output_interval=0.05, input=_input_signal())
    hotter = simulate_fmu(str(plants[3]), stop_time=5.0, output_interval=0.05, input=_input_signal(),
                          start_values={"tendon_heat.h": 30.0})     # less convection: a hotter wire
    assert hotter["T2"][-1] > base["T2"][-1] + 1.0


# --- misuse: fmi3Error with a message, never a crash --------------------------------------------
class Fmi3:
    """A low-level FMI 3 instance of a built FMU with its log captured."""

    def __init__(self, path, kind="cs", **instantiate):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = []
        cls = FMU3Slave if kind == "cs" else FMU3Model
        ident = (self.md.coSimulation if kind == "cs" else self.md.modelExchange).modelIdentifier
        self.fmu = cls(guid=self.md.guid, unzipDirectory=extract(str(path)), modelIdentifier=ident,
                       instanceName="fmi3")
        self.fmu.instantiate(logMessage=self._log, **instantiate)

    def _log(self, env, status, category, message):
        self.messages.append((status, message.decode()))

    def rejected(self, call, *args) -> str:
        before = len(self.messages)
        with pytest.raises(FMICallException) as e:
            call(*args)
        assert e.value.status == fmi3Error
        errors = [m for s, m in self.messages[before:] if s == fmi3Error]
        assert len(errors) == 1
        return errors[0]


@pytest.fixture(scope="module")
def thermostat3(tmp_path_factory):
    return build_fmu(examples.Thermostat(), tmp_path_factory.mktemp("thermostat3") / "Thermostat.fmu",
                     fmi_version=3)


def test_fmi3_misuse_is_an_error(thermostat3):
    inst = Fmi3(thermostat3)
    n = len(inst.md.modelVariables)
    assert inst.rejected(inst.fmu.doStep, 0.0, 0.1) == \
        "fmi3DoStep: illegal call sequence: not allowed in state Instantiated"
    assert inst.rejected(inst.fmu.getFloat64, [0]) == \
        "fmi3GetFloat64: illegal call sequence: not allowed in state Instantiated"
    inst.fmu.enterInitializationMode(startTime=0.0)
    inst.fmu.exitInitializationMode()
    assert inst.rejected(inst.fmu.getFloat64, [n + 7]) == \
        f"fmi3GetFloat64: unknown value reference {n + 7} (this FMU has {n} Float64 variables)"
    param = next(v for v in inst.md.modelVariables if v.causality == "parameter" and v.variability == "fixed")
    assert inst.rejected(inst.fmu.setFloat64, [param.valueReference], [1.0]).startswith(
        f"fmi3SetFloat64: {param.name} is a parameter; it can only be set before fmi3ExitInitializationMode")
    time_vr = inst.vr["time"]
    assert inst.rejected(inst.fmu.setFloat64, [time_vr], [1.0]) == \
        f"fmi3SetFloat64: {time_vr} is time, the independent variable, and cannot be set"
    assert inst.rejected(inst.fmu.doStep, 1.0, 0.1).startswith(
        "fmi3DoStep: currentCommunicationPoint 1 does not match the FMU time 0")
    inst.fmu.doStep(0.0, 0.5)
    assert inst.fmu.getFloat64([time_vr]) == [0.5]
    inst.fmu.terminate()
    inst.fmu.freeInstance()


def test_fmi3_event_indicators_are_variables(tmp_path):
    """BouncingBall's indicator (the height) is readable by value reference, and matches ME's array."""
    path = build_fmu(examples.BouncingBall(), tmp_path / "BouncingBall.fmu", fmi_version=3)
    inst = Fmi3(path, kind="me")
    md = inst.md
    (indicator,) = md.eventIndicators
    inst.fmu.enterInitializationMode(startTime=0.0)
    inst.fmu.exitInitializationMode()
    z_var = inst.fmu.getFloat64([indicator.variable.valueReference])[0]
    z = (ctypes.c_double * 1)()
    inst.fmu.getEventIndicators(z, 1)
    z_arr = z[0]
    assert z_var == pytest.approx(z_arr, abs=2e-9)      # the array is shifted off zero by 1e-9
    assert z_var != 0.0
    inst.fmu.freeInstance()


def test_fmi3_refuses_what_it_does_not_provide(thermostat3):
    with pytest.raises(Exception, match="Failed to instantiate"):
        Fmi3(thermostat3, eventModeUsed=True)
    inst = Fmi3(thermostat3)
    inst.fmu.enterInitializationMode(startTime=0.0)
    assert inst.rejected(inst.fmu.getFloat64, [0], 2) == \
        "fmi3GetFloat64: nValues = 2 for 1 scalar variables (expected equal)"
    inst.fmu.freeInstance()


def test_fmi_version_is_checked(tmp_path):
    with pytest.raises(BuildError, match=r"fmi_version: expected 2 or 3, got 4"):
        build_fmu(examples.FirstOrderLag(), tmp_path / "x.fmu", fmi_version=4)


def test_fmi2_and_fmi3_share_the_model_c():
    model = examples.Thermostat().compile()
    g2, g3 = generate(model, 2), generate(model, 3)
    assert g2.files["model.c"] == g3.files["model.c"] and g2.files["config.h"] == g3.files["config.h"]
    assert g2.guid == g3.guid
    assert "buildDescription.xml" in g3.files and "buildDescription.xml" not in g2.files


def test_cli_exports_fmi3(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "pi3.fmu"
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "export", "pi", "--fmi", "3", "-o", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == str(out)
    assert read_model_description(str(out)).fmiVersion == "3.0" and validate_fmu(str(out)) == []
    bad = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "export", "pi", "--fmi", "4"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "--fmi: invalid choice: 4 (choose from 2, 3)" in bad.stderr


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_sampled_blocks_are_time_events_in_fmi3(tmp_path, kind):
    """A sampled PI loop: the FMI 3 FMU takes the samples as time events, as the FMI 2 FMU does."""
    from smarobot.models.catalog import resolve

    model = resolve("SampledPILoop").compile()
    paths = {v: build_fmu(model, tmp_path / f"loop{v}.fmu", fmi_version=v) for v in (2, 3)}
    assert validate_fmu(str(paths[3])) == []
    r2, r3 = (simulate_fmu(str(paths[v]), fmi_type=kind, start_values={"r": 1.0}, output_interval=0.01)
              for v in (2, 3))
    assert np.array_equal(r2["u"], r3["u"]) and np.max(np.abs(r3["y"] - r2["y"])) <= 1e-9 * np.max(np.abs(r2["y"]))
    held = np.diff(r3["u"][r3["time"] < 1.0])
    assert 0 < np.count_nonzero(held) <= 21       # u changes only at the samples (period 0.05 s), held between


def test_fmi3_state_round_trip_and_step_failure_message(thermostat3):
    inst = Fmi3(thermostat3)
    inst.fmu.enterInitializationMode(startTime=0.0)
    inst.fmu.exitInitializationMode()
    inst.fmu.doStep(0.0, 1.0)
    state = inst.fmu.getFMUState()
    blob = inst.fmu.serializeFMUState(state)
    values = inst.fmu.getFloat64(list(range(len(inst.md.modelVariables))))
    inst.fmu.doStep(1.0, 1.0)
    assert inst.fmu.getFloat64(list(range(len(inst.md.modelVariables)))) != values
    inst.fmu.setFMUState(inst.fmu.deserializeFMUState(blob))
    assert inst.fmu.getFloat64(list(range(len(inst.md.modelVariables)))) == values
    assert inst.rejected(inst.fmu.deserializeFMUState, bytes(8)) == \
        "fmi3DeserializeFMUState: 8 bytes are not a serialized smarobot FMU state"
    inst.fmu.freeFMUState(state)
    inst.fmu.freeInstance()

    inst = Fmi3(thermostat3)
    inst.fmu.enterInitializationMode(startTime=0.0)
    inst.fmu.setFloat64([inst.vr["solver.max_step"]], [1e-300])
    inst.fmu.exitInitializationMode()
    assert inst.rejected(inst.fmu.doStep, 0.0, 1.0) == \
        "fmi3DoStep: solver.max_step = 1e-300 s is below the time resolution at t=1"
    inst.fmu.freeInstance()


def test_cli_exports_a_scenario_loop_as_fmi3(tmp_path):
    """A scenario's whole loop (plant, controller, reference, sampled blocks) as one FMI 3 FMU."""
    import subprocess
    import sys
    from pathlib import Path

    scenario = Path(__file__).resolve().parents[2] / "scenarios" / "fig13_14_closed_loop_step.toml"
    out = tmp_path / "loop3.fmu"
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "export", str(scenario), "--fmi", "3",
                        "-o", str(out)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == str(out)
    assert validate_fmu(str(out)) == []
    md = read_model_description(str(out))
    assert md.fmiVersion == "3.0" and float(md.defaultExperiment.stepSize) == 0.05
    r = simulate_fmu(str(out), stop_time=2.0)
    assert r["time"][-1] == pytest.approx(2.0) and all(np.all(np.isfinite(r[n])) for n in r.dtype.names)


# --- misuse under AddressSanitizer and UBSan: every call is fmi3Error, no report -------------------
ASAN = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g"]

MISUSE_CHILD = """
import ctypes, json, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave
path = sys.argv[1]
md = read_model_description(path)
unzipped = extract(path)
n = len(md.modelVariables)
out = {}

def status(name, call):
    try:
        call()
        out[name] = 0
    except FMICallException as e:
        out[name] = e.status

def make(cls, ident):
    fmu = cls(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=ident, instanceName="m")
    fmu.instantiate(logMessage=lambda *a: None)
    return fmu

cs = make(FMU3Slave, md.coSimulation.modelIdentifier)
c, N = cs.component, None
vr = (ctypes.c_uint32 * 2)(0, 10 ** 6)
vals = (ctypes.c_double * 2)()
status("step before init", lambda: cs.doStep(0.0, 0.1))
status("get before init", lambda: cs.getFloat64([0]))
cs.enterInitializationMode(startTime=0.0)
status("enter init twice", lambda: cs.enterInitializationMode(startTime=0.0))
status("set NaN", lambda: cs.setFloat64([md.modelVariables[1].valueReference], [float("nan")]))
cs.exitInitializationMode()
status("get huge vr", lambda: cs.fmi3GetFloat64(c, vr, 2, vals, 2))
status("get NULL values", lambda: cs.fmi3GetFloat64(c, vr, 1, N, 1))
status("get NULL vrs", lambda: cs.fmi3GetFloat64(c, N, 1, vals, 1))
status("get nValues mismatch", lambda: cs.fmi3GetFloat64(c, vr, 1, vals, 2))
status("set NULL values", lambda: cs.fmi3SetFloat64(c, vr, 1, N, 1))
status("set indicator", lambda: cs.setFloat64([n - 2], [1.0]))
status("set time", lambda: cs.setFloat64([n - 1], [1.0]))
status("get int", lambda: cs.fmi3GetInt32(c, vr, 1, (ctypes.c_int32 * 1)(), 1))
status("get clock", lambda: cs.fmi3GetClock(c, vr, 1, (ctypes.c_bool * 1)()))
status("step NULL outputs", lambda: cs.fmi3DoStep(c, 0.0, 0.1, True, N, N, N, N))
status("step negative", lambda: cs.doStep(0.0, -1.0))
status("step not contiguous", lambda: cs.doStep(5.0, 0.1))
status("ME call on CS", lambda: cs.fmi3GetContinuousStates(c, vals, 2))
status("state NULL", lambda: cs.fmi3GetFMUState(c, N))
status("set made-up state", lambda: cs.fmi3SetFMUState(c, ctypes.c_void_p(ctypes.addressof(vals))))
status("deserialize garbage", lambda: cs.deserializeFMUState(bytes(64)))
status("directional NULL", lambda: cs.fmi3GetDirectionalDerivative(c, vr, 1, vr, 1, N, 1, N, 1))
status("adjoint", lambda: cs.fmi3GetAdjointDerivative(c, vr, 1, vr, 1, vals, 1, vals, 1))
status("debug logging bad category", lambda: cs.fmi3SetDebugLogging(c, True, 1, (ctypes.c_char_p * 1)(b"nope")))
status("own step after all that", lambda: cs.doStep(0.0, 0.1))
me = make(FMU3Model, md.modelExchange.modelIdentifier)
m = me.component
me.enterInitializationMode(startTime=0.0)
me.exitInitializationMode()
status("update NULL", lambda: me.fmi3UpdateDiscreteStates(m, N, N, N, N, N, N))
big = (ctypes.c_double * 64)()
status("indicators wrong size", lambda: me.fmi3GetEventIndicators(m, big, len(md.eventIndicators) + 1))
status("states NULL", lambda: me.fmi3GetContinuousStates(m, N, 1))
status("set time in event mode NaN", lambda: me.fmi3SetTime(m, float("nan")))
status("CS call on ME", lambda: me.doStep(0.0, 0.1) if hasattr(me, "doStep") else me.fmi3DoStep(
    m, 0.0, 0.1, True, ctypes.byref(ctypes.c_bool()), ctypes.byref(ctypes.c_bool()), ctypes.byref(ctypes.c_bool()),
    ctypes.byref(ctypes.c_double())))
print(json.dumps(out))
"""


def test_fmi3_misuse_under_address_sanitizer(tmp_path):
    import os
    import shutil
    import subprocess
    import sys

    if not shutil.which("gcc"):
        pytest.skip("needs gcc with AddressSanitizer")
    libasan = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isabs(libasan) or not os.path.exists(libasan):
        pytest.skip("no libasan.so")
    path = build_fmu(examples.Thermostat(), tmp_path / "Thermostat.fmu", extra_flags=ASAN, fmi_version=3)
    env = {**os.environ, "LD_PRELOAD": libasan, "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1"}
    res = subprocess.run([sys.executable, "-c", MISUSE_CHILD, str(path)], capture_output=True, text=True,
                         timeout=300, env=env)
    assert "AddressSanitizer" not in res.stderr and "runtime error" not in res.stderr, res.stderr[-3000:]
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.splitlines()[-1])
    hostile = {k: v for k, v in out.items() if not k.startswith("own")}
    assert len(hostile) == 28 and {k for k, v in hostile.items() if v != fmi3Error} == set(), out
    assert out["own step after all that"] == 0


def test_fmi3_binary_exports_exactly_the_fmi3_functions(thermostat3, tmp_path):
    """Every function fmi3Functions.h declares, and nothing else (the runtime and model are hidden)."""
    import re
    import subprocess

    from smarobot.fmu.runtime import FOLDER

    with zipfile.ZipFile(thermostat3) as z:
        so = tmp_path / "Thermostat.so"
        so.write_bytes(z.read("binaries/x86_64-linux/Thermostat.so"))
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines() if line.split()[1:2] == ["T"]}
    declared = set(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+);",
                              (FOLDER / "fmi3Functions.h").read_text()))
    assert len(declared) == 75 and exported == declared
