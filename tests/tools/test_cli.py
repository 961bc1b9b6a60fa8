"""The command line: exit codes, one-line errors, the path as the last line of export."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from smarobot.tools.cli import main


def run(*args, cwd=None):
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", *args], capture_output=True, text=True, cwd=cwd)
    return p.returncode, p.stdout, p.stderr


def test_export_prints_the_fmu_path_last(tmp_path):
    code, out, err = run("export", "FirstOrderLag", "-o", str(tmp_path / "lag.fmu"))
    assert code == 0, err
    last = out.strip().splitlines()[-1]
    assert Path(last) == tmp_path / "lag.fmu" and Path(last).is_file()


def test_export_default_is_the_soft_robot_plant(tmp_path):
    code, out, err = run("export", cwd=tmp_path)
    assert code == 0, err
    assert out.strip().splitlines()[-1] == str(Path("build") / "SoftRobot.fmu")
    assert (tmp_path / "build" / "SoftRobot.fmu").is_file()
    # 7 states (SMA-2's retreat w since the hysteresis change), 13 outputs (R3_meas)
    assert out.startswith("compiled SoftRobot: 7 states, 4 inputs, 13 outputs")


def test_export_from_a_file_path(tmp_path):
    src = tmp_path / "mine.py"
    src.write_text("from smarobot.models.examples import FirstOrderLag as Mine\n")
    code, out, _ = run("export", f"{src}:Mine", "-o", str(tmp_path / "m.fmu"))
    assert code == 0 and out.strip().endswith("m.fmu")


@pytest.mark.parametrize("args, message", [
    (["export", "NoSuchModel"], "smarobot: error: unknown diagram 'NoSuchModel'"),
    (["export", "nope.py:X"], "smarobot: error: diagram file 'nope.py' does not exist"),
    (["export", "FirstOrderLag", "-o", "x.zip"], "smarobot: error: output file 'x.zip' must end in .fmu"),
    (["simulate", "missing.fmu"], "smarobot: error: FMU 'missing.fmu' does not exist"),
    (["frobnicate"], "smarobot: argument command: invalid choice: 'frobnicate'"),
])
def test_errors_are_one_line(tmp_path, args, message):
    code, out, err = run(*args, cwd=tmp_path)
    assert code != 0
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith(message), err


def test_simulate_writes_csv_json_and_png(fmu_path, tmp_path):
    assert main(["simulate", str(fmu_path("Thermostat")), "-o", str(tmp_path), "--stop-time", "100",
                 "--step", "1", "--start", "room.P=500"]) == 0
    rows = list(csv.reader(open(tmp_path / "Thermostat.csv")))
    assert rows[0] == ["time", "T", "P_heat"] and len(rows) == 102
    assert float(rows[1][2]) == 500.0       # the --start value reached the FMU
    meta = json.loads((tmp_path / "Thermostat.json").read_text())
    assert meta["units"]["T"] == "degC" and meta["guid"].startswith("{")
    assert (tmp_path / "Thermostat.png").stat().st_size > 10_000


def test_simulate_reports_the_fmu_message(fmu_path, tmp_path, capsys):
    assert main(["simulate", str(fmu_path("VanDerPol")), "-o", str(tmp_path), "--start", "osc.mu=-1"]) == 1
    err = capsys.readouterr().err
    assert err.strip() == "smarobot: error: VanDerPol.fmu: fmi2SetReal: value -1 for osc.mu is outside its range [0, 1e+300]"


def test_bad_start_value(fmu_path, capsys):
    assert main(["simulate", str(fmu_path("VanDerPol")), "--start", "osc.mu"]) == 2
    assert "--start 'osc.mu': expected NAME=NUMBER" in capsys.readouterr().err


HEAVY = ("sympy", "scipy", "matplotlib", "control")


@pytest.mark.parametrize("args, forbidden", [(["--version"], HEAVY), (["bogus-command"], HEAVY),
                                             (["list"], ("scipy", "matplotlib", "control"))])
def test_start_up_imports_only_what_the_job_needs(args, forbidden):
    code = ("import sys\nfrom smarobot.tools.cli import main\n"
            f"try:\n    main({args!r})\nexcept SystemExit:\n    pass\n"
            f"print('imported:' + ','.join(m for m in {forbidden!r} if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "imported:", f"{args}: {p.stdout.strip()}"


def test_every_reported_error_has_the_one_base_class():
    from smarobot.analysis.linearize import OperatingPointError
    from smarobot.analysis.loops import AnalysisError
    from smarobot.controllers import ControllerError
    from smarobot.cosim.master import WiringError
    from smarobot.cosim.plant import FmuError
    from smarobot.cosim.results import ResultsError
    from smarobot.cosim.scenario import ScenarioError
    from smarobot.cosim.simulate import SimulationFailed
    from smarobot.fmu.build import BuildError
    from smarobot.models.errors import ModelError, SmarobotError
    from smarobot.models.units import UnitError
    for cls in (OperatingPointError, AnalysisError, ControllerError, WiringError, FmuError, ResultsError,
                ScenarioError, SimulationFailed, BuildError, ModelError, UnitError):
        assert issubclass(cls, SmarobotError), cls


def test_a_bug_is_not_reported_as_a_one_line_error(monkeypatch):
    import smarobot.tools.cli as cli

    def broken(args):
        raise KeyError("a real bug")
    monkeypatch.setattr(cli, "cmd_list", broken)
    with pytest.raises(KeyError):
        main(["list"])


def test_list_shows_diagrams_blocks_and_controllers(capsys):
    """`smarobot list`: every name `smarobot export` takes without a file, in three groups, each of
    which resolves to a diagram (a block: the block alone, its instance named by its node)."""
    from smarobot.controllers.exportable import diagram, names
    from smarobot.controllers.nodes import node_name
    from smarobot.models.catalog import CATALOG, DEFAULT

    assert main(["list"]) == 0
    out = capsys.readouterr().out
    listed = [line.split()[0] for line in out.splitlines() if line.startswith("  ")]
    groups = names()
    assert listed == [n for group in groups.values() for n in group] and len(set(listed)) == len(listed)
    assert groups["diagrams"] == list(CATALOG) and f"  {DEFAULT} " in out and out.count("(default)") == 1
    for name in groups["blocks"] + groups["controllers"]:
        (instance, blk), = diagram(name).blocks.items()
        assert instance == node_name(type(blk)), name


def test_figure_actuator_runs_and_writes_its_png(tmp_path):
    """Fig. 5 through the entry point: it once crashed after writing the PNG (issue 15, item 6)."""
    code, out, err = run("figure", "actuator", "-o", str(tmp_path))
    assert code == 0, err
    lines = out.strip().splitlines()
    png = tmp_path / "fig05_actuator.png"
    assert Path(lines[-1]) == png and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Eq 14 rows: name [unit], fitted on the transformation, on every sample, Table 3 (n3, m3 fitted to the plant)
    rows = {line.split()[0]: [float(v) for v in line.split()[2:5]] for line in lines[1:7]}
    assert [rows[k][2] for k in ("n1", "n2", "m1", "m2")] == [4.4, 5.0, 3.7, 5.0]
    for k in ("n1", "m1"):
        assert abs(rows[k][0] - rows[k][2]) < 0.2 and abs(rows[k][1] - rows[k][2]) < 0.2
    for k in ("n2", "m2"):
        assert 5.0 / 1.5 <= rows[k][0] <= 7.5 and 5.0 / 1.5 <= rows[k][1] <= 7.5
    assert 0.7 < rows["n3"][2] < 0.96 and 0.7 < rows["m3"][2] < 0.91       # V(F = 0) >= 0 bounds n3, m3
    per_count = float(lines[7].split()[-5])
    assert 0 < per_count < 1.0                                               # mm of x per 8-bit PWM count
    assert lines[-2].split()[-2:] == ["~70", "mm)"] and 65 < float(lines[-2].split()[1]) < 72.5
