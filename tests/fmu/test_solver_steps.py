"""The integrator's step-size control on the SoftRobot under closed-loop control (fmu/runtime/solver.c,
next_step and rejected_step): the plant FMU built as it is and with -DSMAROBOT_SOLVER_LEGACY_STEP (the
plain err^-0.2 rule), each the plant of the Python master on Fig. 9 cut to 20 s (the step at 1 s, a 1.2 A
pulse from 8 to 14 s) with the estimated-force controller; the counts are the FMU's own, logged at
fmi2Terminate. Measured with the loop's 2 ms command delay (docs/fmu.md, "The loop's timing": the plant
steps to t_k + delay, takes the command, steps on): 15.0 % of the attempts rejected with the plain rule,
11.5 % now; with the command at t_k, as before the delay, 15.6 % and 12.3 % (Fig. 9 whole: 23.0 % and
17.7 %, 1.05x fewer attempts; docs/fmu.md, "Integrator")."""

import re
from pathlib import Path

import pytest

from smarobot.cosim.loop_fmu import assembled
from smarobot.cosim.plant import FmuPlant
from smarobot.cosim.scenario import load
from smarobot.fmu.build import build_fmu
from smarobot.models.catalog import resolve

ROOT = Path(__file__).resolve().parents[2]
SUMMARY = re.compile(r"after (\d+) steps \((\d+) rejected\), (\d+) events")


class CountingPlant(FmuPlant):
    """An FmuPlant that keeps the integrator's summary line of fmi2Terminate."""

    summary = None

    def _log(self, status, category, message, instance_name):
        found = SUMMARY.search(message)
        if found:
            self.summary = tuple(int(g) for g in found.groups())
        super()._log(status, category, message, instance_name)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{"new" | "legacy": (accepted, rejected, events, x)} of the plant over the cut scenario."""
    folder = tmp_path_factory.mktemp("solver_steps")
    text = (ROOT / "scenarios" / "fig09_step_stiffness.toml").read_text().split("[[metrics]]")[0]
    for old, new in [("duration = 460.0", "duration = 20.0"), ("at = 10.0", "at = 1.0"),
                     ("pulses = [[100, 120, 1.2], [220, 240, 0.8], [340, 360, 0.6]]", "pulses = [[8, 14, 1.2]]")]:
        assert old in text, old
        text = text.replace(old, new)
    (folder / "fig09_cut.toml").write_text(text)
    sc = load(folder / "fig09_cut.toml")
    model = resolve("SoftRobot").compile()
    paths = {"new": build_fmu(model, folder / "new" / "SoftRobot.fmu"),
             "legacy": build_fmu(model, folder / "legacy" / "SoftRobot.fmu",
                                 extra_flags=("-DSMAROBOT_SOLVER_LEGACY_STEP",))}
    out = {}
    with assembled(sc, "estimated_force") as cosim:
        original = cosim.fmus[0].plant
        assert original.md.modelName == "SoftRobot"
        for kind, path in paths.items():
            with CountingPlant(path) as plant:
                cosim.fmus[0].plant = plant
                result = cosim.run(sc.duration, progress=False)
                plant.fmu.setDebugLogging(True, ["logEvents"])
                plant.fmu.terminate()
                out[kind] = (*plant.summary, result["x"])
        cosim.fmus[0].plant = original
    return out


@pytest.mark.slow
def test_fewer_rejected_steps_than_the_plain_rule(runs):
    """Below 13 % of the attempts rejected, where the plain rule rejects more (both computed
    here), with no more attempts in all; the same closed loop (the tip within 0.5 mm of each other
    over the run: the ADC's 0.25 mm steps part the two runs only where a reading sits on one)."""
    fraction = {k: r / (a + r) for k, (a, r, _, _) in runs.items()}
    assert fraction["new"] < 0.13 < fraction["legacy"], fraction
    attempts = {k: a + r for k, (a, r, _, _) in runs.items()}
    assert attempts["new"] <= attempts["legacy"], attempts
    assert runs["new"][2] > 100 and runs["legacy"][2] > 100                # the SMA-2 hysteresis at work
    assert max(abs(runs["new"][3] - runs["legacy"][3])) < 0.5
