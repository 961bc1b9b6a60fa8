"""The solver evaluates the model in parts (fmu/runtime/solver.c, model.h ModelConstants): what
reads only parameters, inputs and memories once per solver call, one indicator alone where one
is needed, and only the states an indicator reads when its tolerance band is estimated. The
values must be those of evaluating everything every time, bit for bit: the SoftRobot built as it
is and with -DSMAROBOT_SOLVER_LEGACY_EVAL, driven alike (a dithering V_SMA-2 that reverses the
SMA-2 hysteresis many times, an SMA-3 pulse), give equal outputs at every step. So must the SMA-3
fraction's one branch (models/functions.py on_branch) against the blend of both it replaced."""

import math
import zipfile

import numpy as np
import pytest

from smarobot.cosim.plant import FmuPlant
from smarobot.fmu.build import build_fmu
from smarobot.fmu.codegen import generate
from smarobot.models import stiffness
from smarobot.models.catalog import resolve

OUTPUTS = ["x", "F_d", "T2", "xi2", "sigma2", "T3", "xi3", "S_b", "R3", "V_sensor"]


def _drive(path):
    """The outputs after each of 600 steps of 50 ms (30 s)."""
    with FmuPlant(path) as plant:
        plant.reset()
        get, set_inputs, step = plant.getter(OUTPUTS), plant.setter(["V_sma2", "i_sma3"]), plant.stepper()
        rows = []
        for k in range(600):
            t = 0.05 * k
            v = min(5.5, 0.4 * t) + 0.15 * (-1) ** k          # a ramp into the transformation, dithered
            set_inputs([v, 1.2 if 18.0 <= t < 24.0 else 0.0])
            step(0.05)
            rows.append(get())
        return np.array(rows)


@pytest.fixture(scope="module")
def model():
    return resolve("SoftRobot").compile()


@pytest.fixture(scope="module")
def generated(model):
    return generate(model)


@pytest.fixture(scope="module")
def runs(tmp_path_factory, model):
    folder = tmp_path_factory.mktemp("evaluation_parts")
    now = build_fmu(model, folder / "now" / "SoftRobot.fmu")
    legacy = build_fmu(model, folder / "legacy" / "SoftRobot.fmu", extra_flags=("-DSMAROBOT_SOLVER_LEGACY_EVAL",))
    with pytest.MonkeyPatch.context() as mp:           # the fraction as before on_branch
        mp.setattr(stiffness, "on_branch", lambda branch, heating, cooling: branch * heating + (1 - branch) * cooling)
        blended = resolve("SoftRobot").compile()
    blend = build_fmu(blended, folder / "blend" / "SoftRobot.fmu")
    assert "smarobot_on_branch" not in zipfile.ZipFile(blend).read("sources/model.c").decode()
    return _drive(now), _drive(legacy), _drive(blend)


def test_the_parts_give_the_values_of_the_whole_bit_for_bit(runs):
    now, legacy, _ = runs
    assert np.array_equal(now, legacy), np.max(np.abs(now - legacy))
    xi2, T2 = now[:, OUTPUTS.index("xi2")], now[:, OUTPUTS.index("T2")]
    inside = (xi2 > 0.05) & (xi2 < 0.95)
    assert inside.sum() > 100                               # the drive crossed the SMA-2 transformation
    turns = np.count_nonzero(np.diff(np.sign(np.diff(T2)))[inside[2:]])
    assert turns > 50, turns                                # dithering inside it: a reversal at every turn
    assert now[:, OUTPUTS.index("xi3")].min() < 0.5         # the pulse transformed SMA-3


def test_one_branch_gives_the_values_of_the_blend_bit_for_bit(runs, generated):
    now, _, blend = runs
    assert np.array_equal(now, blend), np.max(np.abs(now - blend))
    xi3 = now[:, OUTPUTS.index("xi3")]
    assert xi3.min() < 0.5 and xi3[-1] > xi3.min() + 0.1     # heated, then cooling back: both branches ran
    body = generated.files["model.c"].split("void model_derivatives_with(")[1].split("\n}\n")[0]
    assert "smarobot_on_branch(r[vr_stiffness_phase_branch]" in body


def test_the_constants_are_what_reads_no_state_and_each_indicator_stands_alone(model, generated):
    """The generated C of the SoftRobot: its derivatives' and indicators' parameter-only parts are
    held in ModelConstants, and model_indicator_with has one case per event indicator, each with
    only the temporaries it reads (fewer than all of them)."""
    c, config = generated.files["model.c"], generated.files["config.h"]
    n_der = int(config.split("#define N_DERIVATIVE_CONSTANTS ")[1].split()[0])
    n_ind = int(config.split("#define N_INDICATOR_CONSTANTS ")[1].split()[0])
    assert n_der > 5 and n_ind > 5
    body = c.split("void model_derivatives_with(")[1].split("\n}\n")[0]
    assert "k->der[" in body and "x[" in body
    constants = c.split("static void derivative_constants(")[1].split("\n}\n")[0]
    assert "x[" not in constants and "time" not in constants.replace("(void)", "")
    cases = c.split("double model_indicator_with(")[1].split("\n}\n")[0].split("    case ")[1:]
    assert len(cases) == len(model.events)
    shared = c.split("void model_indicators_with(")[1].split("\n}\n")[0].count("const double s")
    alone = [case.count("const double s") for case in cases]
    assert max(alone) <= shared and min(alone) < shared, (alone, shared)
    assert math.isfinite(sum(alone))
