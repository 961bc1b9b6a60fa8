"""`smarobot tune` and gain sets: the tuner on a tiny budget, the files it writes, how a scenario
names a gain set, and the one-line errors of bad gain files and keys."""

import math
from pathlib import Path

import numpy as np
import pytest

from smarobot.controllers import REGISTRY, TimeDelayController
from smarobot.cosim import gains as gainsets
from smarobot.study import tune as tuner
from smarobot.cosim.scenario import ScenarioError, load
from smarobot.tools.cli import main

ROOT = Path(__file__).resolve().parents[2]

TINY = """title = "tiny tuning"
duration = 20.0
dt = 0.1
seed = 3
controllers = ["tde"]
[plant]
parameters = { "flex.adc_bits" = 12 }
[reference]
kind = "step"
at = 2.0
value = 35.0
"""


def write(folder, text, name="s.toml"):
    p = folder / name
    p.write_text(text)
    return p


class _Result:
    """A recorded run as the cost reads it: time, signal names, columns by name."""

    def __init__(self, t, **columns):
        self.time, self.data = np.asarray(t, float), {k: np.asarray(v, float) for k, v in columns.items()}
        self.signals = tuple(self.data)

    def __getitem__(self, k):
        return self.data[k]


def test_cost_is_e_rms_on_the_true_x_plus_the_command_activity():
    r = _Result(np.arange(6) * 0.5, x=[0, 0, 1, 2, 3, 3], x_meas=[0] * 6, x_ref=[0, 2, 2, 2, 2, 2],
                V_sma2=[0, 6, 0, 3, 3, 3])
    ev = tuner.cost(r, "V_sma2", (0.0, 6.0))
    # from the first move (sample 0, the step between samples 0 and 1): e = 0, -2, -1, 0, 1, 1 mm on x
    assert ev.e_rms == pytest.approx(math.sqrt(7 / 6))
    # |du| = 6 + 6 + 3 = 15 V over a 6 V range in 2.5 s
    assert ev.activity == pytest.approx(15 / 6 / 2.5)
    assert ev.cost == pytest.approx(ev.e_rms + tuner.ACTIVITY_WEIGHT * ev.activity)
    r.data["x"][2] = np.nan
    assert tuner.cost(r, "V_sma2", (0.0, 6.0)).cost == tuner.FAIL_COST
    with pytest.raises(tuner.TuneError, match="records no true position x"):
        tuner.cost(_Result(r.time, x_meas=[0] * 6, x_ref=[0] * 6, V_sma2=[0] * 6), "V_sma2", (0.0, 6.0))


def test_tune_on_a_tiny_budget_is_no_worse_than_its_start_and_a_scenario_runs_its_file(tmp_path, capsys):
    from smarobot.cosim.runner import run_scenario

    path = write(tmp_path, TINY)
    out = tmp_path / "tde_gains.toml"
    code = main(["tune", str(path), "--controller", "tde", "--budget", "3", "-o", str(out), "--quiet"])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    lines = printed.out.splitlines()
    assert lines[0].startswith(f"tuned tde on {path} at dt = 0.1 s: 3 closed-loop runs (budget 3, seed 0)")
    start_cost, best_cost = (float(v) for v in lines[1].split(" (")[0].removeprefix("cost ").split(" -> "))
    assert best_cost <= start_cost
    # one line per gain; the start is the default with B_bar scaled by dt/0.05 (0.0273 -> 0.0546)
    assert lines[2].startswith("B = 0.0546 -> ") and lines[3].startswith("lam = 0.5 -> ")
    assert lines[4].startswith("zeta = 0.2 -> ") and lines[-1] == str(out)
    tuned, dt, table = gainsets.read_file(out, TimeDelayController, "tde")
    assert dt == 0.1 and table["budget"] == 3 and table["evaluations"] == 3 and table["cost"] <= table["cost_start"]
    assert table["command"].startswith("smarobot tune ") and "--budget 3" in table["command"]
    # a scenario naming the file runs with those gains: the same run, the same cost
    named = write(tmp_path, TINY + f'[controller.tde]\ngains = "{out.name}"\n', "named.toml")
    sc = load(named)
    assert {g: sc.controller_parameters["tde"][g] for g in tuned} == tuned
    run, = run_scenario(sc, progress=False)
    assert tuner.cost(run.result, "V_sma2", (0.0, 6.0)).cost == pytest.approx(table["cost"], abs=2e-6)


def test_a_failing_candidate_scores_badly_and_the_search_goes_on(tmp_path, monkeypatch):
    from smarobot.cosim.plant import FmuError

    real, calls = tuner.run_scenario, []

    def flaky(sc, progress=True):
        calls.append(sc)
        if len(calls) == 2:
            raise FmuError("fmi2DoStep failed at t = 3 s")
        return real(sc, progress)

    monkeypatch.setattr(tuner, "run_scenario", flaky)
    t = tuner.tune(write(tmp_path, TINY.replace("duration = 20.0", "duration = 8.0")), "tde", budget=3)
    assert len(t.evaluations) == 3
    assert t.evaluations[1].cost == tuner.FAIL_COST and "fmi2DoStep failed" in t.evaluations[1].failure
    assert t.best.cost <= t.start.cost < tuner.FAIL_COST


def test_gain_sets_by_name():
    tde = TimeDelayController
    assert gainsets.gain_set("tde", "printed", 0.05) == {"B": 0.022, "lam": 0.5, "zeta": 0.2}
    assert gainsets.gain_set("pi", "printed", 0.05) == {"kp": 0.16, "ki": 0.01}
    assert gainsets.gain_set("pi", "default", 0.02) == {"kp": 4.58, "ki": 1.09}
    assert gainsets.gain_set("estimated_force", "printed", 0.1) == {"psi": 1.458e-2, "q": 3.7, "eps": 0.01,
                                                                    "c": 5.0, "alpha": 0.01}
    for name in REGISTRY:
        files = gainsets.shipped(name)
        assert sorted(files) == [0.02, 0.05, 0.1], name              # shipped for every controller
        for dt, p in files.items():
            g, file_dt, table = gainsets.read_file(p, REGISTRY[name], name)
            assert file_dt == dt and gainsets.gain_set(name, "tuned", dt) == g
            assert table["evaluations"] == table["budget"] == tuner.BUDGET and table["cost"] <= table["cost_start"]
    # between two shipped sample times: log-linear; beyond them: the nearest, B_bar scaled with dt
    lo, hi = gainsets.gain_set("tde", "tuned", 0.02), gainsets.gain_set("tde", "tuned", 0.05)
    mid = gainsets.gain_set("tde", "tuned", 0.025)
    w = math.log(0.025 / 0.02) / math.log(0.05 / 0.02)
    for g in tde.gains:
        assert mid[g] == pytest.approx(lo[g] ** (1 - w) * hi[g] ** w, rel=1e-12)
    top, far = gainsets.gain_set("tde", "tuned", 0.1), gainsets.gain_set("tde", "tuned", 0.2)
    assert far == pytest.approx({"B": 2 * top["B"], "lam": top["lam"], "zeta": top["zeta"]}, rel=1e-12)


def test_a_scenario_names_a_gain_set_and_its_own_values_win(tmp_path):
    sc = load(write(tmp_path, TINY.replace('["tde"]', '["tde", "pi"]')
                    + '[controller.tde]\ngains = "printed"\nlam = 1.5\n[controller.pi]\ngains = "tuned"\n'))
    assert sc.controller_parameters["tde"] == {"B": 0.022, "lam": 1.5, "zeta": 0.2}
    assert sc.controller_parameters["pi"] == gainsets.gain_set("pi", "tuned", 0.1)


def test_a_study_override_selects_the_set_at_the_configuration_dt(tmp_path):
    from smarobot.cosim.scenario import from_data, read
    from smarobot.study.overrides import apply_overrides

    path = write(tmp_path, TINY)
    data, _ = read(path)
    sc = from_data(apply_overrides(data, {"controller.tde.gains": "tuned", "dt": 0.025}), path)
    assert sc.controller_parameters["tde"] == gainsets.gain_set("tde", "tuned", 0.025)


GOOD_FILE = 'controller = "tde"\ndt = 0.1\n[gains]\nB = 0.01\nlam = 1.0\n'


@pytest.mark.parametrize("gains, file_text, message", [
    ("3", None, 'controller.tde.gains: expected one of "default", "printed", "tuned" or a gains file '
                '"path/to/file.toml", got 3'),
    ('"fast"', None, "controller.tde.gains: expected one of"),
    ('"none.toml"', None, "controller.tde.gains: {dir}/none.toml: no such gains file"),
    ('"g.toml"', "controller = \n", "controller.tde.gains: {dir}/g.toml: not valid TOML"),
    ('"g.toml"', GOOD_FILE.replace("lam", "lambda"),
     "controller.tde.gains: {dir}/g.toml: gains.lambda: expected one of the gains of TimeDelayController "
     "(B, lam, zeta) (unknown key)"),
    ('"g.toml"', GOOD_FILE.replace("B = 0.01", "B = -0.01"),
     "controller.tde.gains: {dir}/g.toml: gains.B: expected a positive finite number, got -0.01"),
    ('"g.toml"', GOOD_FILE.replace('"tde"', '"pi"'),
     "controller.tde.gains: {dir}/g.toml: controller: expected 'tde' (the gains of another controller do not "
     "apply), got 'pi'"),
    ('"g.toml"', GOOD_FILE.replace("dt = 0.1", "dt = 0.05"),
     "controller.tde.gains: {dir}/g.toml: dt: gains tuned at dt = 0.05 s, expected the run's dt = 0.1 s"),
    ('"g.toml"', GOOD_FILE.replace("dt = 0.1\n", ""), "controller.tde.gains: {dir}/g.toml: dt: expected a value "
                                                      "(missing key)"),
    ('"g.toml"', GOOD_FILE + "speed = 3\n", "controller.tde.gains: {dir}/g.toml: gains.speed: expected one of"),
    ('"g.toml"', "dt = 0.1\n" + GOOD_FILE.replace("dt = 0.1\n", "") + "[extra]\n",
     "controller.tde.gains: {dir}/g.toml: extra: expected one of the keys controller, dt, gains, tuning"),
])
def test_bad_gain_sets_are_one_line_errors_naming_file_and_key(tmp_path, gains, file_text, message):
    if file_text is not None:
        write(tmp_path, file_text, "g.toml")
    path = write(tmp_path, TINY + f"[controller.tde]\ngains = {gains}\n")
    with pytest.raises(ScenarioError) as e:
        load(path)
    text = str(e.value)
    assert "\n" not in text and text.startswith(f"{path}: ")
    assert message.format(dir=tmp_path) in text


def test_gains_only_where_a_controller_declares_them(tmp_path):
    path = write(tmp_path, TINY + '[controller.reader]\ngains = "tuned"\n')
    with pytest.raises(ScenarioError, match=r"controller\.reader\.gains: expected no gains key here"):
        load(path)


@pytest.mark.parametrize("args, status, message", [
    (["--controller", "pi"], 2, "smarobot tune --controller: "),
    (["--controller", "tde", "--budget", "0"], 2, "smarobot tune --budget 0: expected an integer >= 1"),
    ([], 2, "the following arguments are required: --controller"),
    (["--controller", "tde", "--dt", "0"], 2, "expected a positive number"),
    (["--controller", "tde", "--seed", "-1"], 2, "smarobot tune --seed -1: expected an integer >= 0"),
    (["--controller", "tde", "--dt", "0.03"], 1, "dt: expected a step that divides the duration"),
])
def test_tune_usage_errors(tmp_path, capsys, args, status, message):
    path = write(tmp_path, TINY)
    code = main(["tune", str(path), *args])
    err = capsys.readouterr().err
    assert code == status and message in err and err.count("\n") == 1


def test_tune_a_bad_gains_key_in_the_scenario_is_status_1(tmp_path, capsys):
    path = write(tmp_path, TINY + '[controller.tde]\ngains = "nope.toml"\n')
    code = main(["tune", str(path), "--controller", "tde", "--budget", "2"])
    err = capsys.readouterr().err
    assert code == 1 and err == f"smarobot: error: {path}: controller.tde.gains: {tmp_path}/nope.toml: no such gains file\n"


def test_the_docs_table_holds_the_shipped_gains_and_costs():
    """docs/controllers.md, "Tuning": one row per controller and dt, with the shipped file's gains and cost."""
    import re

    names = {"B_bar": "B", "lambda": "lam", "zeta": "zeta", "k_p": "kp", "k_i": "ki"}
    rows = {}
    for line in (ROOT / "docs" / "controllers.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 7 and cells[0] in REGISTRY and re.fullmatch(r"[\d.]+", cells[1]):
            rows[(cells[0], float(cells[1]))] = cells
    for name, cls in REGISTRY.items():
        for dt, p in gainsets.shipped(name).items():
            cells = rows[(name, dt)]
            g, _, table = gainsets.read_file(p, cls, name)
            documented = {names.get(k, k): float(v) for k, v in (part.split() for part in cells[5].split(", "))}
            assert documented == g, (name, dt)
            assert float(cells[6].split()[0]) == pytest.approx(table["cost"], abs=0.006), (name, dt)
            start = cells[3] if cells[4] == "= default" else cells[4]          # the start's cost
            assert float(start.split()[0]) == pytest.approx(table["cost_start"], abs=0.006), (name, dt)
