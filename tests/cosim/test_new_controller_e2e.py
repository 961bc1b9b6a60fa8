"""A new controller from a temporary file, end to end, as docs/develop.md ("Adding a controller")
says: a proportional controller with a deadband as a sampled block, named `file.py:Class` by a
scenario, runs (`smarobot run`), exports alone with its parameters prefixed by its node
(`controller.K`), goes into the scenario's loop FMU and is analysed by `smarobot analyse`
(linearised from its declaration: margins and a stability map over its gain); a plain-Python
controller in the same file runs and is listed as not linearisable."""

import csv
import json
import math

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from support.fmi import Instance

from smarobot.analysis.loops import OPEN_CONTROLLER
from smarobot.tools.cli import main

CONTROLLER = '''
import sympy as sp

from smarobot.models import Memory, Param, Port, SampledBlock, clip


class PDeadband(SampledBlock):
    """V_SMA-2 = clip(V0 + K e_d, 0, V_max), e_d = e - d outside the deadband |e| < d, 0 inside it."""

    params = {
        "period": Param(0.05, "s", "sample period (the runner sets the scenario's dt)", min=1e-6),
        "K": Param(0.08, "V/mm", "proportional gain"),
        "deadband": Param(0.5, "mm", "half width d of the deadband on the error e = x_d - x", min=0.0),
        "V0": Param(3.5, "V", "voltage at zero error"),
        "V_max": Param(6.0, "V", "highest voltage command"),
    }
    inputs = {"x_ref": Port("mm", "desired position x_d"), "x_meas": Port("mm", "measured position x (Eq 34)")}
    outputs = {"V_sma2": Port("V", "SMA-2 voltage command")}
    memories = {"V": Memory(0.0, "V", "command of the last sample")}
    plots = {"input": ("V_sma2", 1.0, "V_SMA-2")}
    gains = ("K",)

    def update(self, k, x, u, p):
        e = u.x_ref - u.x_meas
        outside = sp.Piecewise((e - p.deadband, e >= p.deadband), (e + p.deadband, e <= -p.deadband), (0, True))
        return {"V": clip(p.V0 + p.K * outside, 0, p.V_max)}

    def output(self, t, x, u, p):
        return {"V_sma2": x.V}


class Proportional(PDeadband):
    """PDeadband with no deadband: V_SMA-2 = clip(V0 + K e, 0, V_max)."""

    params = {**PDeadband.params, "deadband": Param(0.0, "mm", "no deadband", min=0.0)}


class Hold:
    """A constant voltage, in plain Python (the step() protocol): it runs, and has no linearisation."""

    inputs = ("x_meas",)
    outputs = ("V_sma2",)

    def reset(self):
        pass

    def step(self, t, u):
        return {"V_sma2": 3.5}
'''

SCENARIO = '''
title = "a proportional controller with a deadband"
duration = 4.0
dt = 0.05
controllers = ["ctrl.py:Proportional", "ctrl.py:PDeadband", "ctrl.py:Hold"]
[reference]
kind = "step"
at = 1.0
value = 30.0
[controller.Proportional]
K = 0.05
[controller.PDeadband]
deadband = 1.0
[[metrics]]
kind = "rms_error"
window = [1, 4]
'''


def command(e, K, d, V0=3.5, V_max=6.0):
    """The deadband law written out."""
    outside = np.where(e >= d, e - d, np.where(e <= -d, e + d, 0.0))
    return np.clip(V0 + K * outside, 0.0, V_max)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("new_controller")
    (folder / "ctrl.py").write_text(CONTROLLER)
    (folder / "s.toml").write_text(SCENARIO)
    return folder


def test_it_runs_from_the_scenario(folder, capsys):
    assert main(["run", str(folder / "s.toml"), "-o", str(folder / "run"), "--quiet"]) == 0, capsys.readouterr().err
    for name, K, d in (("Proportional", 0.05, 0.0), ("PDeadband", 0.08, 1.0)):
        rows = list(csv.DictReader(open(folder / "run" / f"s_{name}.csv")))
        e = np.array([float(r["x_ref"]) - float(r["x_meas"]) for r in rows])
        V = np.array([float(r["V_sma2"]) for r in rows])
        # each sample's command is the law of that sample's error (the master's order: read, then command)
        np.testing.assert_allclose(V[1:], command(e[1:], K, d), atol=1e-9, err_msg=name)
        assert np.ptp(V) > 0.5, name                       # the step moves the command: the test can fail


def test_it_exports_alone_with_the_node_name_as_the_prefix(folder, capsys):
    fmu = folder / "Proportional.fmu"
    assert main(["export", str(folder / "ctrl.py:Proportional"), "-o", str(fmu)]) == 0, capsys.readouterr().err
    assert validate_fmu(str(fmu)) == []
    inst = Instance(fmu)
    names = {v.name: v.causality for v in inst.md.modelVariables}
    assert {"controller.K", "controller.deadband", "controller.period"} <= {n for n, c in names.items()
                                                                             if c == "parameter"}
    inst.initialize(start={"controller.K": 0.2, "x_ref": 30.0, "x_meas": 25.0})    # the sample at t = 0
    assert inst.get("V_sma2") == pytest.approx(float(command(np.array(5.0), 0.2, 0.0)), rel=1e-12)   # 4.5 V
    inst.free()


def test_it_goes_into_the_loop_fmu(folder, capsys):
    fmu = folder / "loop.fmu"
    assert main(["export", str(folder / "s.toml"), "-o", str(fmu)]) == 0, capsys.readouterr().err
    assert validate_fmu(str(fmu)) == []
    inst = Instance(fmu)
    params = {v.name: v.start for v in inst.md.modelVariables if v.causality == "parameter"}
    assert float(params["controller.K"]) == 0.05              # the scenario's [controller.Proportional] value
    inst.free()


def test_it_is_analysed_from_its_declaration(folder, capsys):
    out = folder / "analysis"
    assert main(["analyse", str(folder / "s.toml"), "-o", str(out), "--quiet"]) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    data = json.loads((out / "analysis.json").read_text())
    assert data["controllers"]["Proportional"]["linearisable"] and data["controllers"]["Proportional"]["gain"] == "K"
    for branch in ("heating", "cooling"):
        loop = data["closed_loops"][branch]["Proportional"]
        assert loop["status"] == "stable" and math.isfinite(loop["gain_margin_db"]) and loop["gain_margin_db"] > 0
        assert math.isfinite(loop["phase_margin_deg"])
    m = data["controllers"]["Proportional"]["stability_map"]
    assert m["value"] == 0.05 and any(any(row) for row in m["stable"]) and not all(all(row) for row in m["stable"])
    assert (out / "stability_map_Proportional.png").stat().st_size > 500
    # linearised inside its deadband the controller has no gain: the loop is open, no verdict made up
    assert data["closed_loops"]["heating"]["PDeadband"] == {"status": "open", "stable": False, "note": OPEN_CONTROLLER}
    assert "stable" not in data["controllers"]["PDeadband"]["stability_map"]     # no loop at its gain: no map
    assert data["controllers"]["Hold"] == {"class": "Hold", "origin": "ctrl.py:Hold", "linearisable": False,
                                           "note": "not linearisable (a plain-Python controller)", "gain": None}
    assert all("Hold" not in data["closed_loops"][b] for b in data["closed_loops"])
    assert "Proportional: heating stable" in printed and "PDeadband: heating open" in printed
    assert "  Hold: not linearisable (a plain-Python controller)" in printed
    assert "TimeDelay" not in printed and "nan" not in (out / "analysis.md").read_text()
