"""The whole loop as one FMU (cosim/loop_fmu.py, `smarobot export SCENARIO.toml --controller NAME`),
run by fmpy CS with the scenario's dt as communication step, against `smarobot run`'s Python
master on a shortened Fig. 9 (the step, then a 1.2 A stiffness pulse from 30 to 45 s), for every
position controller; the sampled-block chaining it relies on; its errors."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from fmpy import simulate_fmu

from smarobot.cosim.blocks import native
from smarobot.cosim.loop_fmu import LoopFmuError, export_loop, loop_diagram, with_next
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import load
from smarobot.models import Block, Diagram, Memory, Param, Port, SampledBlock
from smarobot.models.reference import ReferenceSimulator

ROOT = Path(__file__).resolve().parents[2]
CONTROLLERS = ("estimated_force", "tde", "pi")
# The plant's held noises draw a sample every 1/noise_rate s; at the default 1 kHz every 50 ms
# sample instant sits exactly on a noise boundary, where the value depends on the last bits of t
# (test_noise_on_the_grid_depends_on_the_last_bit). Here the boundaries are off the grid.
OFF_GRID = 1000.0 * math.sqrt(2.0)


def _scenario(folder: Path, parameters: str) -> Path:
    text = (ROOT / "scenarios" / "fig09_step_stiffness.toml").read_text()
    head = text.split("[[metrics]]")[0]
    head = head.replace("duration = 460.0", "duration = 50.0")
    head = head.replace('parameters = { "flex.adc_bits" = 12 }', f"parameters = {{ {parameters} }}")
    head = head.replace("pulses = [[100, 120, 1.2], [220, 240, 0.8], [340, 360, 0.6]]", "pulses = [[30, 45, 1.2]]")
    head = head.replace('controllers = ["estimated_force", "tde"]', f"controllers = {list(CONTROLLERS)!r}".replace("'", '"'))
    assert "duration = 50.0" in head and "[[30, 45, 1.2]]" in head and '"pi"' in head
    path = folder / "fig09_short.toml"
    path.write_text(head + '[[metrics]]\nkind = "max_min_error"\nwindow = [30, 50]\nname = "pulse"\n')
    return path


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    folder = tmp_path_factory.mktemp("loop")
    path = _scenario(folder, f'"flex.adc_bits" = 12, "flex.noise_rate" = {OFF_GRID!r}, '
                             f'"r3_meter.noise_rate" = {OFF_GRID!r}')
    return folder, load(path)


@pytest.fixture(scope="module")
def master(short):
    return {r.controller: r.result for r in run_scenario(short[1], progress=False)}


@pytest.fixture(scope="module")
def fmus(short):
    """The loop FMU of each controller, the last one through the command line."""
    folder, sc = short
    out = {}
    for c in CONTROLLERS[:-1]:
        path, loop, _ = export_loop(sc, c, folder / f"{c}.fmu")
        out[c] = (path, loop)
    c = CONTROLLERS[-1]
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "export", str(sc.path), "--controller", c,
                        "-o", str(folder / f"{c}.fmu")], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == str(folder / f"{c}.fmu")          # the path, last
    assert "the loop of fig09_short with pi" in p.stdout
    out[c] = (folder / f"{c}.fmu", loop_diagram(sc, c))
    return out


def _run(path, loop, sc):
    return simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=sc.duration, output_interval=sc.dt,
                        output=loop.outputs, start_values=loop.start)


@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_the_loop_fmu_reproduces_the_master(short, master, fmus, controller):
    """x_meas and the command equal the master's at every communication point: the measured position
    bit for bit (the same 12-bit readings), the command to rounding; the tip itself to 1e-3 mm (one
    integrator for plant and estimator instead of one per FMU)."""
    sc = short[1]
    path, loop = fmus[controller]
    res, ref = _run(path, loop, sc), master[controller]
    assert len(res) == len(ref.time) and np.allclose(res["time"], ref.time, rtol=0, atol=1e-9)
    assert np.max(np.abs(res["x_meas"] - ref["x_meas"])) <= 1e-6
    command = "PWM_sma2" if controller == "pi" else "V_sma2"
    assert np.max(np.abs(res[command] - ref[command])) <= 1e-9 * np.max(np.abs(ref[command]))
    assert np.max(np.abs(res["x"] - ref["x"])) <= 1e-3
    assert np.ptp(ref["x_meas"]) > 40.0 and np.ptp(ref[command]) > 1.0      # the loop moved
    assert np.array_equal(res["i_sma3"], ref["i_sma3"])                       # the held schedule


@pytest.mark.slow
def test_outputs_are_the_recorded_signals(short, master, fmus):
    """The FMU's outputs are the CSV columns of `smarobot run`, by the same names."""
    for c in CONTROLLERS:
        assert sorted(fmus[c][1].outputs) == sorted(master[c].signals), c
    assert "S_b_est" in fmus["estimated_force"][1].outputs and "S_b_est" not in fmus["tde"][1].outputs


def test_noise_on_the_grid_depends_on_the_last_bit():
    """Why the default 1 kHz noise breaks bit-for-bit agreement: the master's plant FMU keeps time as
    a sum of steps, the loop FMU samples at k dt; at t = 0.55 s they draw neighbouring noise samples."""
    dt, summed = 0.05, 0.0
    for _ in range(11):
        summed += dt
    assert math.floor(summed * 1000.0) == 549 and math.floor(11 * dt * 1000.0) == 550


# --- sampled blocks read at the instant ----------------------------------------------------------
class Clock(Block):
    outputs = {"t": Port("s", "time")}

    def output(self, t, x, u, p):
        return {"t": t}


class Counter(SampledBlock):
    """m <- m + u at each sample; y = m (from the new memory)."""
    params = {"period": Param(0.1, "s", "sample period")}
    inputs = {"u": Port("s", "added")}
    outputs = {"y": Port("s", "the sum")}
    memories = {"m": Memory(0.0, "s", "the sum"), "first": Memory(0.0, "s", "u at the first sample")}

    def update(self, k, x, u, p):
        return {"m": x.m + u.u, "first": sp.Piecewise((u.u, sp.Eq(k, 0)), (x.first, True))}

    def output(self, t, x, u, p):
        return {"y": x.m + 0 * x.first}


class Accumulate(SampledBlock):
    params = {"period": Param(0.1, "s", "sample period")}
    inputs = {"y": Port("s", "read")}
    outputs = {"a": Port("s", "the sum of what was read")}
    memories = {"a": Memory(0.0, "s", "the sum")}

    def update(self, k, x, u, p):
        return {"a": x.a + u.y}

    def output(self, t, x, u, p):
        return {"a": x.a}


@pytest.mark.parametrize("next_port, lag", [(True, 0), (False, 1)])
def test_next_outputs_give_the_masters_order(next_port, lag):
    """A sampled block reading another's output at the instant sees its pre() value (one sample late);
    read through `y_next` it sees what the master's later block sees (the reference simulator)."""
    producer = with_next(Counter)() if next_port else Counter()
    d = Diagram(name="Chain", blocks={"clock": Clock(), "p": producer, "c": Accumulate()},
                connections=[("clock.t", "p.u"), ("p.y_next" if next_port else "p.y", "c.y")], outputs={"a": "c.a"})
    got = ReferenceSimulator(d.compile()).simulate(2.0, 0.1)["a"]
    p, c = native(Counter, 0.1), native(Accumulate, 0.1)
    expected = [c.step(k * 0.1, {"y": p.step(k * 0.1, {"u": k * 0.1})["y"]})["a"] for k in range(21)]
    if lag:
        p, c = native(Counter, 0.1), native(Accumulate, 0.1)
        prev, expected = 0.0, []
        for k in range(21):
            expected.append(c.step(k * 0.1, {"y": prev})["a"])
            prev = p.step(k * 0.1, {"u": k * 0.1})["y"]
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    assert expected[-1] > 10.0


def test_next_outputs_refuse_a_name_taken():
    class Taken(Counter):
        outputs = {"y": Port("s", "the sum"), "y_next": Port("s", "a port of its own")}

        def output(self, t, x, u, p):
            return {"y": x.m, "y_next": x.m}

    with pytest.raises(LoopFmuError, match="Taken already declares 'y_next'"):
        with_next(Taken)


# --- errors ----------------------------------------------------------------------------------------
def test_a_plant_that_is_no_catalog_diagram_is_refused(short, tmp_path):
    sc = short[1]
    text = sc.path.read_text().replace("[plant]", f'[plant]\nfmu = "{tmp_path / "SoftRobot.fmu"}"')
    import shutil

    from smarobot.cosim.cache import fmu_for

    shutil.copy(fmu_for("SoftRobot", "test"), tmp_path / "SoftRobot.fmu")
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(LoopFmuError, match="SoftRobot.fmu is not a catalog diagram's FMU; the loop FMU compiles"):
        loop_diagram(load(tmp_path / "s.toml"), "tde")


@pytest.mark.parametrize("args, message", [
    (["--controller", "lqr"], "smarobot export --controller: expected one of estimated_force, tde, pi"),
    (["--controller", "tde", "-o", "x.zip"], "smarobot: error: output file 'x.zip' must end in .fmu"),
])
def test_cli_errors_are_one_line(short, args, message):
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "export", str(short[1].path), *args],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode in (1, 2) and p.stderr.startswith(message) and len(p.stderr.strip().splitlines()) == 1, \
        p.stderr
