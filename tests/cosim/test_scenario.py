"""Scenario files are checked before anything runs: one clear line naming the file, the key
path and what was expected, and a non-zero exit; never a traceback."""

import subprocess
import sys
from pathlib import Path

import pytest

from smarobot.controllers import REGISTRY
from smarobot.cosim.scenario import ScenarioError, load
from support.scenarios import GOOD

ROOT = Path(__file__).resolve().parents[2]


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def cli(*args):
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", *args], capture_output=True, text=True, cwd=ROOT)
    return p.returncode, p.stdout, p.stderr


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace('title = "t"', 'titel = "t"'), "titel: expected one of the keys"),
    (lambda s: s.replace("dt = 0.05", 'dt = "fast"'), "dt: expected a finite number, got 'fast'"),
    (lambda s: s.replace("dt = 0.05", "dt = 0"), "dt: expected a positive number, got 0"),
    (lambda s: s.replace("dt = 0.05", "dt = -1.0"), "dt: expected a positive number, got -1.0"),
    (lambda s: s.replace("dt = 0.05", "dt = 0.05\ndelay = 0.06"),
     "delay: expected a time in [0, dt = 0.05] s from the sample at t_k to the command reaching the plant, got 0.06"),
    (lambda s: s.replace("dt = 0.05", "dt = 0.05\ndelay = -0.001"), "delay: expected a time in [0, dt = 0.05] s"),
    (lambda s: s.replace("dt = 0.05", 'dt = 0.05\ndelay = "2 ms"'), "delay: expected a finite number, got '2 ms'"),
    (lambda s: s.replace("window = [5, 20]", "window = [5, 900]"),
     "metrics[0].window: expected a window inside the run [0, 20] s with start < stop, got [5, 900]"),
    (lambda s: s.replace('["tde"]', '["lqr"]'), f"controllers[0]: expected one of {', '.join(REGISTRY)} or a "
                                                 f"'path/to/file.py:Class', got 'lqr'"),
    (lambda s: s.replace('kind = "step"', 'kind = "ramp"'), "reference.kind: expected one of step, square, sine, expr"),
    (lambda s: s.replace('kind = "rms_error"', 'kind = "mean_error"'), "metrics[0].kind: expected one of rms_error"),
    (lambda s: s.replace("[reference]", "[reference]\nspeed = 3"), "reference.speed: expected one of the keys"),
    (lambda s: s.replace('kind = "step"\nat = 1.0\nvalue = 20.0', 'kind = "expr"\nexpr = "__import__(1)"'),
     "reference.expr: expected a formula in t"),
    (lambda s: s.replace("duration = 20.0\n", ""), "duration: expected a value (missing key)"),
    (lambda s: s + "\n[stiffness]\nkind = \"open_loop\"\npulses = [[1, 2]]\n",
     "stiffness.pulses[0]: expected a row of 3 values [start, stop, current]"),
    (lambda s: s.replace("duration = 20.0", "duration = 20.0\nduration = 30.0"), "not valid TOML"),
    (lambda s: s.replace('["tde"]', '["mine.py:Gain"]'), "controllers[0]: controller file "),
    (lambda s: s.replace('["tde"]', '["mine.txt:Gain"]'), "controllers[0]: controller 'mine.txt:Gain': expected "
                                                            "'path/to/file.py:Class'"),
    (lambda s: s.replace('["tde"]', '["mine.py:1Gain"]'), "controllers[0]: controller 'mine.py:1Gain': '1Gain' is "
                                                            "not a Python name"),
    (lambda s: s.replace('["tde"]', '["tde", "tde"]'), "controllers[1]: expected each controller once, by a name no "
                                                       "other controller or [controller] section has"),
])
def test_load_rejects_with_key_path(tmp_path, edit, message):
    path = write(tmp_path, edit(GOOD))
    with pytest.raises(ScenarioError) as e:
        load(path)
    assert str(e.value).startswith(f"{path}: ")
    assert message in str(e.value)


def test_good_scenario_loads(tmp_path):
    sc = load(write(tmp_path, GOOD))
    assert (sc.duration, sc.dt, sc.controllers, sc.metrics[0].window) == (20.0, 0.05, ("tde",), (5.0, 20.0))
    assert sc.metrics[0].name == "rms_error 5-20 s"


@pytest.mark.parametrize("extra, message", [
    ('[plant]\nparameters = { "flex.nope" = 1.0 }\n', "plant.parameters.flex.nope: expected a variable of SoftRobot.fmu (no variable 'flex.nope')"),
    ("[controller.tde]\nBB = 1.0\n", "controller.tde: TimeDelayController has no parameter 'BB'"),
    ('[controller.tde]\nB = "big"\n', "controller.tde: TimeDelayController.B: expected a finite number, got 'big'"),
    ('record = ["bend.nope"]\n', "record[0]: expected a variable of SoftRobot.fmu (no variable 'bend.nope')"),
])
def test_cli_rejects_in_one_line_before_running(tmp_path, extra, message):
    text = GOOD.replace('title = "t"', 'title = "t"\n' + extra.split("\n")[0]) if extra.startswith("record") \
        else GOOD + "\n" + extra
    path = write(tmp_path, text)
    code, out, err = cli("run", str(path), "-o", str(tmp_path / "out"))
    assert code == 1
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith(f"smarobot: error: {path}: ") and message in err, err
    assert not (tmp_path / "out").exists()          # nothing ran


def test_all_paper_scenarios_load_and_check():
    from smarobot.cosim.runner import check
    paths = sorted((ROOT / "scenarios").glob("*.toml"))
    assert len(paths) == 7              # the six paper experiments and the tuning scenario (docs/controllers.md)
    for p in paths:
        check(load(p))


def test_run_needs_files_or_all():
    code, _, err = cli("run")
    assert code == 2 and "give scenario files or --all" in err


def test_estimator_parameters_are_checked(tmp_path):
    path = write(tmp_path, GOOD.replace('["tde"]', '["estimated_force"]') + '\n[controller.estimator]\n"nope.a1" = 1.0\n')
    code, _, err = cli("run", str(path), "-o", str(tmp_path / "out"))
    assert code == 1 and "controller.estimator.nope.a1: expected a variable of StiffnessModel.fmu" in err
