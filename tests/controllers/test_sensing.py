"""FlexSensorReader (Eq 34, an algebraic block) and SelfSensingStiffness (Eqs 35, 10, a sampled
block), through the native adapter."""

import math
from types import SimpleNamespace

import pytest
import sympy as sp

from smarobot.controllers import FlexSensorReader, SelfSensingStiffness
from smarobot.cosim.blocks import native
from smarobot.models.functions import python_namespace
from smarobot.models.sensors import FlexSensor

REL = 1e-12
# Table 3: V_min = 2.66 V (x = 0), V_max = 2.32 V (largest bend), N1 = 9.5, N2 = 1.55; x_s = 74 mm
VMIN, VMAX, N1, N2, XS = 2.66, 2.32, 9.5, 1.55, 74.0
# Table 1
E1, I1, I3 = 56e9, 6.359e-15, 3.066e-15


class Reader:
    """The reader block as a function of V_sensor."""

    def __init__(self, **params):
        self.block = native(FlexSensorReader, **params)
        self.params = self.block.params

    def __call__(self, v):
        return self.block.step(0.0, {"V_sensor": v})["x_meas"]

    def step(self, t, u):
        return self.block.step(t, u)


def sensing(z_heating=None, z_cooling=None, **params):
    for name, z in (("z_heating", z_heating), ("z_cooling", z_cooling)):
        if z is not None:
            params.update({f"{name}_{i}": v for i, v in enumerate(z)})
    return native(SelfSensingStiffness, 0.05, **params)


def eq34(v):
    v_nor = (v - VMIN) / (VMAX - VMIN)
    return XS * math.atan(N1 * v_nor) / N2


def test_defaults_are_table3():
    p = Reader().params
    assert (p["V_min"], p["V_max"], p["N1"], p["N2"], p["x_s"]) == (VMIN, VMAX, N1, N2, XS)


def test_reading_at_the_ends():
    r = Reader()
    assert r(2.66) == 0.0
    assert r(2.32) == pytest.approx(74.0 * math.atan(9.5) / 1.55, rel=REL)     # about 70 mm
    assert r.step(0.0, {"V_sensor": 2.32}) == {"x_meas": r(2.32)}


@pytest.mark.parametrize("v", [2.65, 2.5, 2.4, 2.33])
def test_reading_eq34(v):
    assert Reader()(v) == pytest.approx(eq34(v), rel=REL)


def test_reading_other_calibration():
    r = Reader(V_min=1.0, V_max=2.0, N1=2.0, N2=1.0, x_s=10.0)
    assert r(1.5) == pytest.approx(10.0 * math.atan(1.0), rel=REL)


def plant_voltage(x):
    """The plant's forward model: FlexSensor's SymPy output at steady state x_f = x, no noise, no ADC."""
    block = FlexSensor(noise_std=0.0, adc_bits=0.0)         # the rig's defaults have both
    p = SimpleNamespace(**{k: block.param_value(k) for k in block.params})
    v = block.output(sp.Float(0.0), SimpleNamespace(x_f=sp.Float(x)), SimpleNamespace(x=sp.Float(x)), p)["V"]
    return float(v)


@pytest.mark.parametrize("x", [10.0, 30.0, 45.0, 60.0, 70.0])
def test_round_trip_with_the_plant_sensor(x):
    v = plant_voltage(x)
    # the forward formula written out: V = V_min + (V_max - V_min) tan(N2 x/x_s)/N1
    assert v == pytest.approx(VMIN + (VMAX - VMIN) * math.tan(N2 * x / XS) / N1, rel=REL)
    assert Reader()(v) == pytest.approx(x, rel=REL)


# -- self-sensed stiffness -------------------------------------------------------------------------

ZH = (2e8, 0.0, -4.1e10, 1.81e11)
ZC = (2e8, 0.0, -4.1e10, 1.78e11)


def cubic(z, r):
    return z[0] * r**3 + z[1] * r**2 + z[2] * r + z[3]


def s_a(e3):
    return E1 * I1 + 4 * e3 * I3


def test_default_is_all_martensite():
    c = sensing()
    out = c.step(0.0, {"R3": 4.013})
    assert out["E3_est"] == 25e9
    # 56e9*6.359e-15 + 4*25e9*3.066e-15 = 356.104e-6 + 306.6e-6 = 662.704e-6 N m^2
    assert out["S_a"] == pytest.approx(662.704e-6, rel=REL)


def test_eq35_and_eq10_values():
    c = sensing(z_heating=ZH, z_cooling=ZC)
    out = c.step(0.0, {"R3": 3.8})                         # first sample: heating branch
    e3 = 2e8 * 3.8**3 - 4.1e10 * 3.8 + 1.81e11
    assert 25e9 < e3 < 44e9
    assert out["E3_est"] == pytest.approx(e3, rel=REL)
    assert out["S_a"] == pytest.approx(E1 * I1 + 4 * e3 * I3, rel=REL)


def test_branch_selection_by_the_sign_of_the_r3_change():
    c = sensing(z_heating=ZH, z_cooling=ZC)
    seq = [(3.80, ZH),            # start: heating
           (3.85, ZC),            # R3 rises: cooling
           (3.8500005, ZC),       # rises by less than band = 1e-6: held
           (3.8499996, ZC),       # falls by less than the band: held
           (3.70, ZH),            # R3 falls: heating
           (3.7000008, ZH),       # held
           (3.72, ZC)]            # rises: cooling
    for k, (r, z) in enumerate(seq):
        out = c.step(0.05 * k, {"R3": r})
        assert out["E3_est"] == pytest.approx(cubic(z, r), rel=REL), k
        assert out["S_a"] == pytest.approx(s_a(cubic(z, r)), rel=REL), k


def test_e3_clipped_to_martensite_and_austenite():
    c = sensing(z_heating=ZH, z_cooling=ZC)
    assert cubic(ZH, 3.3) > 44e9 and cubic(ZC, 4.4) < 25e9
    out = c.step(0.0, {"R3": 3.3})
    assert out["E3_est"] == 44e9
    assert out["S_a"] == pytest.approx(E1 * I1 + 4 * 44e9 * I3, rel=REL)      # 895.7e-6
    out = c.step(0.05, {"R3": 4.4})                        # rises: cooling branch, below E_M
    assert out["E3_est"] == 25e9
    assert out["S_a"] == pytest.approx(E1 * I1 + 4 * 25e9 * I3, rel=REL)


def test_clip_bounds_are_parameters():
    c = sensing(z_heating=ZH, z_cooling=ZC, E_A=40e9)
    assert c.step(0.0, {"R3": 3.3})["E3_est"] == 40e9


def test_reset_restores_heating_branch():
    c = sensing(z_heating=ZH, z_cooling=ZC)
    c.step(0.0, {"R3": 3.8})
    c.step(0.05, {"R3": 3.9})                               # cooling now
    assert c.step(0.10, {"R3": 3.9})["E3_est"] == pytest.approx(cubic(ZC, 3.9), rel=REL)
    c.reset()
    assert c.step(0.0, {"R3": 3.9})["E3_est"] == pytest.approx(cubic(ZH, 3.9), rel=REL)


def test_branch_switch_on_a_noisy_r3_waits_for_a_real_reversal():
    """With tau = 1 s and a band of 5 mOhm, R3 noise of 4 mOhm per sample never switches the branch
    while R3 falls steadily; a real rise of 0.05 Ohm switches it to cooling within 2 s."""
    import numpy as np

    rng = np.random.default_rng(1)
    c = sensing(z_heating=ZH, z_cooling=ZC, tau=1.0, band=5e-3)
    branch = []
    r_true = np.concatenate([np.linspace(4.0, 3.6, 400), np.linspace(3.6, 3.65, 40), np.full(200, 3.65)])
    for k, r in enumerate(r_true + rng.normal(0.0, 4e-3, len(r_true))):
        out = c.step(0.05 * k, {"R3": r})
        branch.append(out["E3_est"] == pytest.approx(cubic(ZH, r), rel=REL))
    branch = np.array(branch)
    assert branch[:400].all()                     # falling: heating throughout, despite the noise
    assert not branch[440 + 40:].any()            # 2 s after the rise ended: cooling


def output_function():
    """The declaration's output() as a function of (t, memories, R3, parameters), compiled with
    SymPy's lambdify independently of cosim/blocks.py: what the FMU evaluates at an instant."""
    from smarobot.models.block import Namespace

    def ns(kind, names):
        return Namespace("sensing", kind, {n: sp.Symbol(f"{kind}_{n}", real=True) for n in names})

    x, u, p = (ns("state", SelfSensingStiffness.memories), ns("input", ["R3"]),
               ns("parameter", SelfSensingStiffness.params))
    t = sp.Symbol("t", real=True)
    y = SelfSensingStiffness().output(t, x, u, p)
    args = [t, *x._symbols.values(), u.R3, *p._symbols.values()]
    f = sp.lambdify(args, [y["S_a"], y["E3_est"]], modules=[python_namespace(), "math"])

    def output_at(time, memories, r, params):
        S_a, E3 = f(time, *(memories[n] for n in x._symbols), r, *(params[n] for n in p._symbols))
        return {"S_a": S_a, "E3_est": E3}
    return output_at


@pytest.mark.parametrize("tau, band, noise", [(0.0, 1e-6, 0.0), (1.0, 2e-4, 3e-4)])
def test_outputs_are_those_of_the_memories_before_the_sample(tau, band, noise):
    """A sampled block reading S_a at the same instant sees its pre() value (docs/blocks.md): the
    outputs computed from the memories before the sample equal those after it, so the chain
    self-sensing -> controller has no one-sample delay in the FMU either. With a filtered branch
    decision (tau > 0) too, where deciding again after the update would filter R3 twice."""
    import random

    output_at = output_function()
    rng = random.Random(1)
    c = sensing(z_heating=ZH, z_cooling=ZC, tau=tau, band=band)
    switches = 0
    for k in range(1500):
        t = 0.05 * k
        r = 3.8 + 0.05 * math.sin(0.01 * k) + (rng.gauss(0.0, noise) if noise else 1e-4 * math.sin(0.3 * k))
        pre = {n: v for n, v in c.memories().items() if n != "n_samples"}
        y = c.step(t, {"R3": r})
        switches += c.memories()["heating"] != pre["heating"]
        assert output_at(t, pre, r, c.params) == pytest.approx(y, rel=REL), k
    assert switches >= 4                    # the branch did change, and every change was checked


def test_declares_its_calibration():
    assert SelfSensingStiffness.calibrated == ("z_heating", "z_cooling")
