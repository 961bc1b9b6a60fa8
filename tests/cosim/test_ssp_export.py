"""The loop exported as SSP (cosim/ssp.py), one FMU per node, run unchanged by libcosim and by fmpy:
the plant's x against `smarobot run` on a cut of Fig. 9 (the step at 1 s, a 1.2 A pulse from 14 to
20 s) with both of its controllers. Measured on the whole of Fig. 9 (bench/bench_ssp.py): docs/fmu.md,
"The loop as SSP"."""

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from fmpy.ssp.ssd import read_ssd

from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import from_data
from smarobot.cosim.ssp import SspExportError, ssp_loop
from support.ssp import difference, fmpy_ssp, libcosim_ssp

ROOT = Path(__file__).resolve().parents[2]
FIG9 = ROOT / "scenarios" / "fig09_step_stiffness.toml"
SMAROBOT = Path(sys.executable).parent / "smarobot"


def fig09_cut(**changes):
    data = tomllib.loads(FIG9.read_text())
    data |= {"duration": 24.0, "metrics": [], "reference": {"kind": "step", "at": 1.0, "value": 50.0},
             "stiffness": {"kind": "open_loop", "pulses": [[14, 20, 1.2]]}} | changes
    return from_data(data, FIG9)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """{controller: (SSP path, the scenario with that controller alone)}, written by the CLI."""
    folder = tmp_path_factory.mktemp("ssp")
    scenario = folder / "fig09_cut.toml"
    data = tomllib.loads(FIG9.read_text())
    text = FIG9.read_text().split("[[metrics]]")[0]
    text = text.replace("duration = 460.0", "duration = 24.0").replace("at = 10.0", "at = 1.0")
    text = text.replace("pulses = [[100, 120, 1.2], [220, 240, 0.8], [340, 360, 0.6]]", "pulses = [[14, 20, 1.2]]")
    scenario.write_text(text)
    out = {}
    for controller in data["controllers"]:
        path = folder / f"{controller}.ssp"
        done = subprocess.run([str(SMAROBOT), "export", str(scenario), "--controller", controller, "-o", str(path)],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert done.stdout.splitlines()[-1] == str(path)
        out[controller] = (path, fig09_cut().replace(controllers=(controller,)))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["estimated_force", "tde"])
def test_libcosim_and_fmpy_run_the_ssp_as_smarobot_run(exported, controller):
    path, sc = exported[controller]
    run = run_scenario(sc, progress=False)[0]
    x = run.result["x"]
    assert x.max() > 40                                   # the step was taken: the comparison means something
    step = sc.delay / 2
    cosim = libcosim_ssp(path, sc.duration, sc.dt, step, ["x"])["x"]
    fmpy = fmpy_ssp(path, sc.duration, sc.dt, step, ["x"])["x"]
    assert len(cosim) == len(fmpy) == len(x) == sc.steps + 1
    for who, got in (("libcosim", cosim), ("fmpy", fmpy)):
        rms, peak = difference(got, x)
        print(f"{controller}, {who} against smarobot run: RMS {rms:.2e} mm, max {peak:.2e} mm")
        assert rms < 0.5 and peak < 2.0, (who, rms, peak)
    # the same timing, so far closer than the bound: only the integrator's step boundaries differ
    assert difference(cosim, x)[1] < 0.05


def test_the_archive_is_one_fmu_per_node_wired_as_the_loop(exported):
    path, sc = exported["estimated_force"]
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
    nodes = {"plant", "estimator", "reference", "reader", "schedule", "controller"}
    assert {f"resources/{n}.fmu" for n in nodes} <= names
    ssd = read_ssd(str(path), validate=True)            # fmpy checks it against the SSP 1.0 schema
    assert {c.name for c in ssd.system.elements} == nodes
    wires = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert ("controller", "V_sma2", "plant", "V_sma2") in wires
    assert ("reference", "x_ref_held", "controller", "x_ref") in wires         # held at t_k for the controller
    assert ("estimator", "S_b_held", "controller", "S_b_est") in wires
    assert ("schedule", "i_sma3_held", "plant", "i_sma3") in wires           # held at t_k, as the master holds it
    loop = ssp_loop(sc, "estimated_force")
    assert loop.step == pytest.approx(sc.delay / 2) and loop.stop == sc.duration
    offsets = {n: d.blocks[n].param_value("offset") for n, d in loop.diagrams.items()
               if n in d.blocks and "offset" in type(d.blocks[n]).params}
    assert offsets == {"controller": pytest.approx(sc.delay)}


def test_a_loop_without_delay_or_with_a_delay_the_step_cannot_halve_is_refused():
    with pytest.raises(SspExportError, match=r"delay.*expected delay > 0"):
        ssp_loop(fig09_cut(delay=0.0), "tde")
    with pytest.raises(SspExportError, match=r"delay.*must divide dt = 0.05"):
        ssp_loop(fig09_cut(delay=0.015), "tde")


def test_the_cli_refuses_fmi3_for_an_ssp(tmp_path):
    done = subprocess.run([str(SMAROBOT), "export", str(FIG9), "--controller", "tde", "--fmi", "3",
                           "-o", str(tmp_path / "x.ssp")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "FMI 2.0" in done.stderr
    assert not (tmp_path / "x.ssp").exists()


def test_a_loop_with_an_fmus_node_is_refused_naming_the_key():
    fmus = [{"name": "filter", "fmu": "FirstOrderLag", "inputs": {"u": "V_sensor"}, "outputs": {"y": "V_filtered"}}]
    sc = fig09_cut(fmus=fmus, wiring={"reader.V_sensor": "V_filtered"})
    with pytest.raises(SspExportError, match=r"fmus.*SSP builds each node's FMU from its diagram.*FirstOrderLag"):
        ssp_loop(sc, "tde")
