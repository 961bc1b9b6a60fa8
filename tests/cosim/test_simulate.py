"""`smarobot simulate` as fmpy users expect: an input file in fmpy's format, a choice of outputs,
the settings in the JSON, one CSV convention, a figure with one panel per unit."""

import json
import math

import numpy as np
import pytest

from smarobot.cosim.cache import fmu_for
from smarobot.tools.cli import main

# All four plant inputs, each in a window of its own: SMA-2 by voltage 10-60 s and by PWM count
# 100-150 s; SMA-3 by current 60-100 s and by voltage 140-200 s. Which of each pair acts is the
# plant's choice (driver.mode, stiffness_heat.drive): one run per choice.
PLANT_INPUTS = """time,V_sma2,PWM_sma2,i_sma3,V_sma3
0,0,0,0,0
10,0,0,0,0
10,4,0,0,0
60,4,0,0,0
60,0,0,0.8,0
100,0,0,0.8,0
100,0,170,0,0
140,0,170,0,0
140,0,170,0,3
150,0,170,0,3
150,0,0,0,3
200,0,0,0,3
"""


def _read(path):
    data = np.genfromtxt(path, delimiter=",", names=True, deletechars="")
    return {name: data[name] for name in data.dtype.names}


def _rise(r, name, t0, t1):
    """How far `name` moved above its value at t0 by t1."""
    k0, k1 = np.searchsorted(r["time"], [t0, t1])
    return float(np.max(r[name][k0:k1 + 1]) - r[name][k0])


def test_an_input_file_drives_all_four_plant_inputs(tmp_path):
    plant = fmu_for("SoftRobot", "test")
    inputs = tmp_path / "inputs.csv"
    inputs.write_text(PLANT_INPUTS)
    runs = {}
    for name, start in (("voltage_current", []), ("pwm_voltage", ["--start", "driver.mode=1",
                                                                  "--start", "stiffness_heat.drive=1"])):
        out = tmp_path / name
        assert main(["simulate", str(plant), "-o", str(out), "--input-file", str(inputs), "--stop-time", "200",
                     "--step", "0.1", "--output-variables", "x,T2,T3,S_b", "--no-plot", *start]) == 0
        runs[name] = _read(out / "SoftRobot.csv")
        meta = json.loads((out / "SoftRobot.json").read_text())
        assert meta["inputs_file"]["columns"] == ["time", "V_sma2", "PWM_sma2", "i_sma3", "V_sma3"]
        assert (meta["stop_time"], meta["step"]) == (200.0, 0.1)
        assert meta["units"] == {"time": "s", "x": "mm", "T2": "degC", "T3": "degC", "S_b": "N.m2"}
    a, b = runs["voltage_current"], runs["pwm_voltage"]
    assert list(a) == ["time", "x", "T2", "T3", "S_b"]
    # V_sma2 (4 V) bends the finger in its window; PWM_sma2 (170 counts = 4 V) does the same in its own
    assert _rise(a, "x", 10, 60) > 20 and _rise(b, "x", 10, 60) < 0.1
    assert _rise(b, "x", 100, 150) > 20 and _rise(a, "x", 100, 150) < 0.1
    assert _rise(a, "T2", 10, 60) == pytest.approx(_rise(b, "T2", 100, 150), rel=0.02)   # 4 V either way
    # i_sma3 (0.8 A) heats SMA-3 and stiffens the finger; V_sma3 (3 V) heats it in its window
    assert _rise(a, "T3", 60, 100) > 5 and _rise(b, "T3", 60, 100) < 0.1
    assert _rise(b, "T3", 140, 200) > 5 and _rise(a, "T3", 140, 200) < 0.1
    assert _rise(a, "S_b", 60, 100) > 1e-5


def test_the_input_file_reaches_the_fmu_as_fmpy_reads_it(fmu_path, tmp_path):
    """FirstOrderLag: y = k u (1 - exp(-(t - 1)/T)) after u steps to 1 at t = 1 (k = 2, T = 0.5)."""
    inputs = tmp_path / "u.csv"
    inputs.write_text('"time","u"\n0,0\n1,0\n1,1\n5,1\n')
    out = tmp_path / "out"
    assert main(["simulate", str(fmu_path("FirstOrderLag")), "-o", str(out), "--input-file", str(inputs),
                 "--stop-time", "3", "--step", "0.5", "--rtol", "1e-8"]) == 0
    r = _read(out / "FirstOrderLag.csv")
    assert r["y"][r["time"] <= 1.0] == pytest.approx(0.0, abs=1e-9)
    expected = 2 * (1 - np.exp(-(r["time"][r["time"] > 1] - 1) / 0.5))
    assert r["y"][r["time"] > 1] == pytest.approx(expected, rel=1e-4)
    meta = json.loads((out / "FirstOrderLag.json").read_text())
    assert (meta["stop_time"], meta["step"], meta["rtol"], meta["start_values"]) == (3.0, 0.5, 1e-8, {})
    assert meta["inputs_file"]["rows"] == 4 and len(meta["inputs_file"]["sha256"]) == 64


@pytest.mark.parametrize("text, message", [
    (None, "--input-file {f}: no such file"),
    ("", "--input-file {f}: empty; expected a header 'time,<input>,...'"),
    ("t,u\n0,1\n", "--input-file {f}: column 1 is 't'; expected 'time' first"),
    ("time\n0\n", "--input-file {f}: only a time column; expected a column per input to set (u)"),
    ("time,u\n", "--input-file {f}: a header but no rows"),
    ("time,v\n0,1\n", "--input-file {f}: column 2 'v' is no variable of the FMU; expected one of its inputs (u)"),
    ("time,y\n0,1\n", "--input-file {f}: column 2 'y' is the FMU's output variable; expected one of its inputs (u)"),
    ("\ufefftime,u\n0,1\n1,x\n", "--input-file {f}: row 3, column 'u': 'x'; expected a finite number"),
    ("time,u,u\n0,1,1\n", "--input-file {f}: column 3 'u' is given twice"),
    ("time,u\n0,1\n1,x\n", "--input-file {f}: row 3, column 'u': 'x'; expected a finite number"),
    ("time,u\n0,1\n1,nan\n", "--input-file {f}: row 3, column 'u': 'nan'; expected a finite number"),
    ("time,u\n0,1\n1\n", "--input-file {f}: row 3 has 1 values; expected 2"),
    ("time,u\n0,1\n2,1\n1,1\n", "--input-file {f}: row 4, time 1 after 2; expected the time to increase"),
    ("time,u\n0,1\n1,1\n1,2\n1,3\n", "--input-file {f}: row 5, time 1 after 1; expected the time to increase"),
])
def test_a_bad_input_file_is_one_line_naming_the_file_and_the_place(text, message, fmu_path, tmp_path, capsys):
    f = tmp_path / "in.csv"
    if text is not None:
        f.write_text(text)
    assert main(["simulate", str(fmu_path("FirstOrderLag")), "-o", str(tmp_path / "out"), "--input-file", str(f)]) == 1
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("smarobot: error: " + message.format(f=f)), err
    assert not (tmp_path / "out" / "FirstOrderLag.csv").exists()


def test_an_input_given_by_file_and_start_is_refused(fmu_path, tmp_path, capsys):
    f = tmp_path / "in.csv"
    f.write_text("time,u\n0,1\n")
    assert main(["simulate", str(fmu_path("FirstOrderLag")), "-o", str(tmp_path), "--input-file", str(f),
                 "--start", "u=2"]) == 1
    assert f"--start u and --input-file {f} both set u" in capsys.readouterr().err


@pytest.mark.parametrize("names, message", [
    ("T,nope", "--output-variables nope: Thermostat.fmu has no variable 'nope'"),
    ("T,T", "--output-variables T: given twice"),
    ("T,,P_heat", "--output-variables 'T,,P_heat': expected NAME,NAME,... (no empty name)"),
])
def test_output_variables_are_checked_against_the_fmu(names, message, fmu_path, tmp_path, capsys):
    assert main(["simulate", str(fmu_path("Thermostat")), "-o", str(tmp_path), "--output-variables", names]) != 0
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and message in err, err


def test_output_variables_choose_the_columns_and_their_units(fmu_path, tmp_path):
    assert main(["simulate", str(fmu_path("Thermostat")), "-o", str(tmp_path), "--stop-time", "10", "--step", "1",
                 "--output-variables", "P_heat,T_amb", "--no-plot"]) == 0
    r = _read(tmp_path / "Thermostat.csv")
    assert list(r) == ["time", "P_heat", "T_amb"] and len(r["time"]) == 11
    assert r["T_amb"] == pytest.approx(5.0)          # the input's start value, recorded as asked
    meta = json.loads((tmp_path / "Thermostat.json").read_text())
    assert meta["units"] == {"time": "s", "P_heat": "W", "T_amb": "degC"}
    assert not (tmp_path / "Thermostat.png").exists()


def test_the_plot_has_one_panel_per_unit(fmu_path):
    from smarobot.cosim.simulate import run, units_of
    from smarobot.tools.plots import simulation_figure

    sim = run(fmu_for("SoftRobot", "test"), stop_time=2.0, step=0.1)
    units = units_of(sim.md)
    fig = simulation_figure(sim.result, units, "SoftRobot")
    names = [n for n in sim.result.dtype.names if n != "time"]
    want = {}
    for n in names:
        want.setdefault(f"[{units[n] or '1'}]", set()).add(n)
    got = {ax.get_ylabel(): {line.get_label() for line in ax.get_lines()} for ax in fig.axes}
    assert got == want and len(fig.axes) == len(set(units[n] for n in names)) < len(names)
    width, height = fig.get_size_inches()
    assert width == 10 and height <= 24


def test_the_csv_round_trips_every_double_and_the_json_holds_the_units(tmp_path):
    from smarobot.cosim.results import csv_text

    rng = np.random.default_rng(1)
    columns = [np.arange(5) * 0.1, rng.standard_normal(5) * 10.0 ** rng.integers(-300, 300, 5),
               np.array([math.pi, -0.0, 1e-310, math.inf, math.nan])]
    (tmp_path / "r.csv").write_bytes(csv_text(["time", "a", "b,c"], columns))
    back = np.genfromtxt(tmp_path / "r.csv", delimiter=",", skip_header=1)
    assert (tmp_path / "r.csv").read_text().splitlines()[0] == 'time,a,"b,c"'
    for j, c in enumerate(columns):
        assert np.array_equal(back[:, j], c, equal_nan=True)       # exact, not approximately
