"""Bring your own controller: a scenario names 'file.py:Class', a sampled block or a plain Python
class with the step() protocol, and the runner puts it in the loop from its declarations alone."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smarobot.cosim.results import prepare_folder, write_runs
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import ScenarioError, load
from smarobot.models.sensors import PwmDriver

ROOT = Path(__file__).resolve().parents[2]

CONTROLLERS = '''
import sympy as sp

from smarobot.models import Memory, Param, Port, SampledBlock


class Bang(SampledBlock):
    """V_SMA-2 = V_on while x_d > x, else 0 (a sampled block)."""
    params = {"period": Param(0.05, "s", "sample period"), "V_on": Param(4.0, "V", "voltage when below x_d")}
    inputs = {"x_ref": Port("mm", "desired position"), "x_meas": Port("mm", "measured position")}
    outputs = {"V_sma2": Port("V", "SMA-2 voltage command")}
    memories = {"v": Memory(0.0, "V", "command of the last sample")}
    plots = {"input": ("V_sma2", 1.0, "V_SMA-2")}

    def update(self, k, x, u, p):
        return {"v": sp.Piecewise((p.V_on, u.x_ref > u.x_meas), (0, True))}

    def output(self, t, x, u, p):
        return {"V_sma2": x.v}


class Constant:
    """A constant PWM count (a plain class with the step() protocol)."""
    inputs = ("x_meas",)
    outputs = ("PWM_sma2",)
    plant_settings = {"driver.mode": 1.0}
    plots = {"input": ("PWM_sma2", 6.0 / 255, "PWM")}

    def __init__(self, dt, pwm=100.0):
        self.dt, self.pwm = dt, pwm

    def reset(self):
        self.calls = 0

    def step(self, t, u):
        self.calls += 1
        return {"PWM_sma2": self.pwm}
'''

SCENARIO = '''
title = "own controllers"
duration = 4.0
dt = 0.05
controllers = ["my/ctrl.py:Bang", "my/ctrl.py:Constant", "tde"]
record = ["driver.V"]
[plant]
parameters = { "driver.pwm_levels" = 0 }     # an unquantised driver: the command arrives exactly
[reference]
kind = "step"
at = 1.0
value = 20.0
[controller.Bang]
V_on = 5.0
[controller.Constant]
pwm = 127.5
[[metrics]]
kind = "rms_error"
window = [1, 4]
paper = { Bang = 1.0 }
'''


@pytest.fixture
def scenario(tmp_path):
    (tmp_path / "my").mkdir()
    (tmp_path / "my" / "ctrl.py").write_text(CONTROLLERS)
    path = tmp_path / "own.toml"                 # the file path is relative to the scenario's folder
    path.write_text(SCENARIO)
    return path


def test_own_controllers_run_in_the_loop(scenario, tmp_path):
    sc = load(scenario)
    runs = run_scenario(sc, progress=False)
    assert [r.controller for r in runs] == ["Bang", "Constant", "tde"]
    bang, const, tde = (r.result for r in runs)
    # the sampled block: 5 V (its parameter from the scenario) exactly where x_d > x at that sample
    expected = np.where(bang["x_ref"] > bang["x_meas"], 5.0, 0.0)
    assert np.array_equal(bang["V_sma2"], expected) and expected.any()
    # the plant gets it (voltage mode), read back one step later (the co-simulation delay)
    assert np.array_equal(bang["driver.V"][1:], bang["V_sma2"][:-1])
    # the plain class: its declared plant setting put the driver in PWM mode
    v_supply = PwmDriver.params["V_supply"].value
    assert np.all(const["PWM_sma2"] == 127.5)
    assert const["driver.V"][1:] == pytest.approx(v_supply * 127.5 / 255, rel=1e-12)
    assert runs[1].plots["input"] == ("PWM_sma2", 6.0 / 255, "PWM")
    assert np.all(tde["driver.V"] <= 6.0)                               # and the registry's still runs
    write_runs(sc, runs, prepare_folder(tmp_path / "out"))
    assert {f.name for f in (tmp_path / "out").glob("*.csv")} == {"own_Bang.csv", "own_Constant.csv", "own_tde.csv"}


def test_own_controller_through_the_command_line(scenario, tmp_path):
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "run", str(scenario), "-o", str(tmp_path / "o"),
                        "--quiet"], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert "Bang (ours | paper)" in p.stdout and (tmp_path / "o" / "own.png").stat().st_size > 1000


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("my/ctrl.py:Bang", "my/ctrl.py:Nope"), "controllers[0]: my/ctrl.py has no controller 'Nope'"),
    (lambda s: s.replace("my/ctrl.py:Bang", "my/none.py:Bang"), "controllers[0]: controller file "),
    (lambda s: s.replace("my/ctrl.py:Bang", "my/ctrl.py:sp"), "controllers[0]: controller 'my/ctrl.py:sp' is not "
                                                              "a class (it is module)"),
    (lambda s: s.replace("my/ctrl.py:Bang", "my/ctrl.py:Memory"), "controllers[0]: controller 'my/ctrl.py:Memory' is "
                                                                  "neither a block nor a class with the step() protocol"),
    (lambda s: s.replace("V_on = 5.0", "V_off = 5.0"), "controller.Bang: Bang has no parameter 'V_off'"),
    (lambda s: s.replace("pwm = 127.5", "duty = 0.5"), "controller.Constant: Constant(...) rejected the parameters"),
])
def test_own_controller_errors_are_one_line(scenario, edit, message):
    scenario.write_text(edit(SCENARIO))
    with pytest.raises(ScenarioError) as e:
        sc = load(scenario)
        run_scenario(sc, progress=False)
    text = str(e.value)
    assert text.startswith(f"{scenario}: ") and message in text and "\n" not in text, text


# --- a user's controller is code that can fail: a corpus of failures, each one line ------------------------------

HOSTILE = '''
import math
import sys
{top}


class C:
    inputs = ("x_meas",)
    outputs = ("V_sma2",)
{attrs}

    def __init__(self, dt):
        self.dt = dt
{init}

    def reset(self):
        self.k = 0
{reset}

    def step(self, t, u):
        self.k += 1
        if self.k <= 3:
            return {{"V_sma2": 1.0}}
{step}
        return {{"V_sma2": 1.0}}
{tail}
'''

HOSTILE_SCENARIO = '''title = "hostile"
duration = 1.0
dt = 0.05
controllers = ["ctrl.py:C"]
[reference]
kind = "step"
at = 0.5
value = 20.0
'''

_BAD_STR = "class Unprintable(Exception):\n    def __str__(self):\n        raise RuntimeError('no')"
_BAD_MAP = ("class BadMap(dict):\n    def __getitem__(self, k):\n        raise LookupError('no item')\n"
            "    def __contains__(self, k):\n        return True")
_BAD_NUM = "class BadNum(float):\n    def __float__(self):\n        raise ValueError('no float')"

_DATACLASS = ("from smarobot.controllers import Controller\n\n\nclass D(Controller):\n    inputs = ('x_meas',)\n"
              "    outputs = ('V_sma2',)\n\n    def reset(self):\n        {reset}\n\n    def step(self, t, u):\n"
              "        return {{'V_sma2': {step}}}\n")

# (id, part -> code, the method named, the time named (None: none), a fragment of the message)
HOSTILE_CASES = [
    ("import-raises", {"top": "raise RuntimeError('at import')"}, "importing the file", None, "RuntimeError: at import"),
    ("import-exit-0", {"top": "sys.exit(0)"}, "importing the file", None, "SystemExit (sys.exit(0)"),
    ("import-exit-3", {"top": "sys.exit(3)"}, "importing the file", None, "SystemExit (sys.exit(3)"),
    ("import-exit-text", {"top": "sys.exit('bye')"}, "importing the file", None, "sys.exit('bye')"),
    ("import-syntax", {"top": "def ("}, "importing the file", None, "SyntaxError"),
    ("import-missing-module", {"top": "import no_such_module_xyz"}, "importing the file", None,
     "ModuleNotFoundError"),
    ("import-base-exception", {"top": "class E(BaseException):\n    pass\nraise E('odd')"}, "importing the file", None,
     "E: odd"),
    ("import-unprintable", {"top": _BAD_STR + "\nraise Unprintable()"}, "importing the file", None,
     "Unprintable: (its message cannot be shown)"),
    ("import-multiline", {"top": "raise ValueError('a\\nb\\nc')"}, "importing the file", None, "ValueError: a b c"),
    ("import-recursion", {"top": "def f():\n    return f()\nf()"}, "importing the file", None, "RecursionError"),
    ("class-inputs-number", {"attrs": "    inputs = 5"}, "inputs and outputs must be tuples", None, "ctrl.py:C"),
    ("class-no-outputs", {"attrs": "    outputs = ()"}, "inputs and outputs must be tuples", None, "ctrl.py:C"),
    ("class-output-not-a-name", {"attrs": "    outputs = ('V_sma2', 3)"}, "inputs and outputs must be tuples", None,
     "ctrl.py:C"),
    ("class-port-twice", {"attrs": "    outputs = ('V_sma2', 'V_sma2')"}, "each port once", None, "ctrl.py:C"),
    ("class-plant-settings-string", {"attrs": "    plant_settings = {'driver.mode': 'pwm'}"}, "plant_settings", None,
     "finite number"),
    ("class-plant-settings-nan", {"attrs": "    plant_settings = {'driver.mode': math.nan}"}, "plant_settings",
     None, "finite number"),
    ("class-plots-number", {"attrs": "    plots = 5"}, "reading its declarations raised", None, "TypeError"),
    ("class-calibrated-number", {"attrs": "    calibrated = 5"}, "calibrated must be", None, "ctrl.py:C"),
    ("class-step-not-callable", {"tail": "C.step = 3"}, "step must be a method", None, "ctrl.py:C"),
    ("init-raises", {"init": "        raise RuntimeError('no init')"}, "__init__", "t = 0 s", "RuntimeError: no init"),
    ("init-keyerror", {"init": "        {}['x']"}, "__init__", "t = 0 s", "KeyError: 'x'"),
    ("init-exit", {"init": "        sys.exit(0)"}, "__init__", "t = 0 s", "SystemExit"),
    ("init-bad-outputs", {"init": "        self.outputs = 5"}, "inputs and outputs must be tuples", None, "ctrl.py:C"),
    ("reset-raises", {"reset": "        raise RuntimeError('no reset')"}, "reset", "t = 0 s", "RuntimeError: no reset"),
    ("reset-exit", {"reset": "        raise SystemExit(1)"}, "reset", "t = 0 s", "SystemExit (sys.exit(1)"),
    ("reset-zero-division", {"reset": "        1 / 0"}, "reset", "t = 0 s", "ZeroDivisionError"),
    ("step-raises", {"step": "        raise RuntimeError('boom')"}, "step", "t = 0.15 s", "RuntimeError: boom"),
    ("step-keyerror", {"step": "        return {'V_sma2': u['nope']}"}, "step", "t = 0.15 s", "KeyError: 'nope'"),
    ("step-zero-division", {"step": "        return {'V_sma2': 1 / 0}"}, "step", "t = 0.15 s", "ZeroDivisionError"),
    ("step-math-domain", {"step": "        return {'V_sma2': math.sqrt(-1)}"}, "step", "t = 0.15 s", "ValueError"),
    ("step-exit-0", {"step": "        sys.exit(0)"}, "step", "t = 0.15 s", "SystemExit (sys.exit(0)"),
    ("step-exit-text", {"step": "        sys.exit('done')"}, "step", "t = 0.15 s", "SystemExit"),
    ("step-unprintable", {"top": _BAD_STR, "step": "        raise Unprintable()"}, "step", "t = 0.15 s",
     "Unprintable"),
    ("step-none", {"step": "        return None"}, "step", "t = 0.15 s", "returned None"),
    ("step-str", {"step": "        return 'V_sma2'"}, "step", "t = 0.15 s", "returned 'V_sma2' (str)"),
    ("step-list", {"step": "        return [1.0]"}, "step", "t = 0.15 s", "returned [1.0] (list)"),
    ("step-number", {"step": "        return 1.0"}, "step", "t = 0.15 s", "returned 1.0 (float)"),
    ("step-missing-output", {"step": "        return {'V': 1.0}"}, "step", "t = 0.15 s", "no value for its output"),
    ("step-complex", {"step": "        return {'V_sma2': 1j}"}, "step", "t = 0.15 s", "(complex)"),
    ("step-nan", {"step": "        return {'V_sma2': math.nan}"}, "step", "t = 0.15 s", "nan (float)"),
    ("step-inf", {"step": "        return {'V_sma2': -math.inf}"}, "step", "t = 0.15 s", "-inf (float)"),
    ("step-string-value", {"step": "        return {'V_sma2': '1.0'}"}, "step", "t = 0.15 s", "'1.0' (str)"),
    ("step-none-value", {"step": "        return {'V_sma2': None}"}, "step", "t = 0.15 s", "None (NoneType)"),
    ("step-bool-value", {"step": "        return {'V_sma2': True}"}, "step", "t = 0.15 s", "True (bool)"),
    ("step-huge-int", {"step": "        return {'V_sma2': 10**400}"}, "step", "t = 0.15 s", "(int)"),
    ("step-array-value", {"top": "import numpy as np", "step": "        return {'V_sma2': np.array([1.0, 2.0])}"},
     "step", "t = 0.15 s", "(ndarray)"),
    ("step-0d-complex-array", {"top": "import numpy as np", "step": "        return {'V_sma2': np.array(1j)}"},
     "step", "t = 0.15 s", "(ndarray)"),
    ("step-numpy-nan", {"top": "import numpy as np", "step": "        return {'V_sma2': np.float64('nan')}"},
     "step", "t = 0.15 s", "(float64)"),
    ("step-numpy-overflow", {"top": "import numpy as np", "step": "        return {'V_sma2': np.float64(1e308) * 10}"},
     "step", "t = 0.15 s", "inf) (float64)"),
    ("step-warns", {"top": "import warnings", "step": "        warnings.warn('careful')\n        return {'V_sma2': 1j}"},
     "step", "t = 0.15 s", "(complex)"),
    ("import-warns", {"top": "import warnings\nwarnings.warn('at import')\nraise ValueError('after the warning')"},
     "importing the file", None, "ValueError: after the warning"),
    ("step-bad-mapping", {"top": _BAD_MAP, "step": "        return BadMap()"}, "step", "t = 0.15 s",
     "a value that cannot be read: LookupError"),
    ("step-bad-number", {"top": _BAD_NUM, "step": "        return {'V_sma2': BadNum(1.0)}"}, "step", "t = 0.15 s",
     "ValueError: no float"),
    ("output-drives-nothing", {"attrs": "    outputs = ('V_sma2', 'junk')"}, "output 'junk' (signal 'junk') drives "
     "nothing", None, "diagnostics"),
    ("output-typo", {"attrs": "    outputs = ('V_SMA2',)"}, "output 'V_SMA2' (signal 'V_SMA2') drives nothing", None,
     "the plant's inputs: "),
    ("diagnostics-not-an-output", {"attrs": "    diagnostics = ('nope',)"}, "diagnostics must be a tuple of its "
     "outputs", None, "ctrl.py:C"),
    ("dataclass-reset-raises", {"top": _DATACLASS.format(reset="raise RuntimeError('dc reset')", step="1.0"),
                                "tail": "C = D"}, "__init__", "t = 0 s", "RuntimeError: dc reset"),
    ("dataclass-step-nan", {"top": _DATACLASS.format(reset="pass", step="math.nan"), "tail": "C = D"}, "step",
     "t = 0 s", "nan (float)"),
    ("plots-scale-raises", {"attrs": "    plots = {'input': ('V_sma2', lambda p: 1 / 0, 'V')}"}, "plots['input'] scale",
     None, "ZeroDivisionError"),
]


def test_the_hostile_controller_corpus_is_large():
    ids = [c[0] for c in HOSTILE_CASES]
    assert len(ids) == len(set(ids)) and len(ids) >= 45


@pytest.mark.parametrize("case, parts, method, when, fragment", HOSTILE_CASES, ids=[c[0] for c in HOSTILE_CASES])
def test_a_failing_controller_is_one_line_with_status_1(case, parts, method, when, fragment, tmp_path, capsys):
    from smarobot.tools.cli import main

    code = {"top": "", "attrs": "", "init": "", "reset": "", "step": "", "tail": ""} | parts
    (tmp_path / "ctrl.py").write_text(HOSTILE.format(**code))
    path = tmp_path / "s.toml"
    path.write_text(HOSTILE_SCENARIO)
    out = tmp_path / "out"
    status = main(["run", str(path), "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert status == 1, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith(f"smarobot: error: {path}: "), err
    assert "ctrl.py" in err and method in err and fragment in err, err
    if when is not None:
        assert when in err, err
    assert not out.exists() or list(out.iterdir()) == []          # nothing written


def test_an_output_declared_as_a_diagnostic_is_recorded(tmp_path):
    (tmp_path / "ctrl.py").write_text("class C:\n    inputs = ('x_meas',)\n    outputs = ('V_sma2', 'junk')\n"
                                      "    diagnostics = ('junk',)\n\n    def __init__(self, dt):\n        pass\n\n"
                                      "    def reset(self):\n        pass\n\n    def step(self, t, u):\n"
                                      "        return {'V_sma2': 1.0, 'junk': t}\n")
    path = tmp_path / "s.toml"
    path.write_text(HOSTILE_SCENARIO)
    from smarobot.cosim.runner import check

    sc = load(path)
    check(sc)
    run, = run_scenario(sc, progress=False)
    assert list(run.result["junk"][4:7]) == pytest.approx([0.2, 0.25, 0.3])


# A controller that is a block of the block language: its declarations and equations are the user's code too.
BLOCK_CONTROLLER = '''
import sys
import sympy as sp
from smarobot.models import Memory, Param, Port, SampledBlock


class B(SampledBlock):
    params = {{"period": Param(0.05, "s", "sample period"), "g": Param(1.0, "1", "gain")}}
    inputs = {{"x_meas": Port("mm", "measured position")}}
    outputs = {{"V_sma2": Port("V", "command")}}
    memories = {{"v": Memory(0.0, "V", "command")}}
{attrs}

    def update(self, k, x, u, p):
{update}
        return {{"v": p.g * u.x_meas / 100}}

    def output(self, t, x, u, p):
{output}
        return {{"V_sma2": x.v}}
'''

# (id, parts, fragment); every message names the scenario file and ctrl.py:B
BLOCK_CASES = [
    ("update-raises", {"update": "        raise KeyError('upd')"}, "update() raised KeyError: 'upd'"),
    ("update-exits", {"update": "        sys.exit(2)"}, "update() raised SystemExit (sys.exit(2)"),
    ("output-raises", {"output": "        raise RuntimeError('out')"}, "equations raised RuntimeError: out"),
    ("output-string", {"output": "        return {'V_sma2': 'x.v'}"}, "output()['V_sma2'] is a string"),
    ("output-unknown-function", {"output": "        return {'V_sma2': sp.Function('f')(x.v)}"}, "the function f"),
    ("output-zoo", {"output": "        return {'V_sma2': x.v / (x.v - x.v)}"}, "zoo, which is not a finite number"),
    ("output-domain-error-at-run-time", {"output": "        return {'V_sma2': sp.log(x.v - 1)}"},
     "its equations (update and output) at t = 0 s raised ValueError: math domain error"),
    ("output-complex-at-run-time", {"output": "        return {'V_sma2': (x.v - 1) ** sp.Float(0.3)}"},
     "(complex), not a real number"),
    ("init-raises", {"attrs": "    def __init__(self, *a, **k):\n        raise RuntimeError('blk init')"},
     "__init__ (making it, before the run, t = 0 s) raised RuntimeError: blk init"),
    ("bad-unit", {"attrs": "    outputs = {'V_sma2': Port('V999999', 'command')}"}, "exponent 999999 of 'V'"),
]


@pytest.mark.parametrize("case, parts, fragment", BLOCK_CASES, ids=[c[0] for c in BLOCK_CASES])
def test_a_failing_block_controller_is_one_line_with_status_1(case, parts, fragment, tmp_path, capsys):
    from smarobot.tools.cli import main

    code = {"attrs": "", "update": "", "output": ""} | parts
    (tmp_path / "ctrl.py").write_text(BLOCK_CONTROLLER.format(**code))
    path = tmp_path / "s.toml"
    path.write_text(HOSTILE_SCENARIO.replace("ctrl.py:C", "ctrl.py:B"))
    status = main(["run", str(path), "-o", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 1 and len(err.splitlines()) == 1, err
    assert err.startswith(f"smarobot: error: {path}: ") and "ctrl.py:B" in err and fragment in err, err
