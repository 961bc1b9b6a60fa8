"""fmi2GetDirectionalDerivative against the analytic Jacobian and against finite differences."""

import ctypes

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from support.fmi import Instance


def jacobian(inst, unknowns, knowns):
    vu = [inst.vr[n] for n in unknowns]
    vk = [inst.vr[n] for n in knowns]
    return np.column_stack([list(inst.fmu.getDirectionalDerivative(vu, vk, list(e))) for e in np.eye(len(vk))])


@pytest.mark.parametrize("kind", ["cs", "me"])
@pytest.mark.parametrize("x0, x1, mu", [(2.0, 0.0, 1.0), (-0.7, 1.3, 2.5), (0.1, -3.0, 0.0)])
def test_van_der_pol_matches_analytic_jacobian(fmu_path, kind, x0, x1, mu):
    inst = Instance(fmu_path("VanDerPol"), kind).initialize({"osc.x0": x0, "osc.x1": x1, "osc.mu": mu})
    unknowns = ["der(osc.x0)", "der(osc.x1)", "x0", "x1"]
    J = jacobian(inst, unknowns, ["osc.x0", "osc.x1", "u"])
    A = np.array([[0, 1], [-2 * mu * x0 * x1 - 1, mu * (1 - x0**2)]])
    B = np.array([[0], [1]])
    C, D = np.eye(2), np.zeros((2, 1))   # outputs are the states: C = I (Reference-FMUs #657)
    np.testing.assert_allclose(J, np.block([[A, B], [C, D]]), rtol=1e-14, atol=1e-14)
    inst.free()


def finite_difference(inst, x, u, h=1e-7):
    """Central differences of [derivatives, outputs] with respect to [states, inputs] (ME)."""
    md = inst.md
    states = [d.variable.derivative.name for d in md.derivatives]
    ders = [d.variable.name for d in md.derivatives]
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]

    def f(xv, uv):
        inst.fmu.setContinuousStates((ctypes.c_double * len(xv))(*xv), len(xv))
        inst.set(dict(zip(inputs, uv)))
        return np.array(inst.get(*ders, *outputs), ndmin=1)

    z = np.concatenate([x, u])
    cols = []
    for j in range(len(z)):
        e = np.zeros(len(z))
        e[j] = h * max(1.0, abs(z[j]))
        zp, zm = z + e, z - e
        cols.append((f(zp[:len(x)], zp[len(x):]) - f(zm[:len(x)], zm[len(x):])) / (2 * e[j]))
    f(x, u)
    return np.column_stack(cols), ders + outputs, states + inputs


@pytest.mark.parametrize("p, q, r, u", [
    (0.9, 0.4, 1.1, 0.3),      # dead zone: upper branch; Min(r, 1.2) = r
    (-0.8, -0.3, 1.5, -0.4),   # lower branch; Min saturated; Max(p, 0) = 0
    (0.2, 0.05, 0.7, 1.0),     # inside the dead zone
])
def test_functions_model_matches_finite_differences(fmu_path, p, q, r, u):
    inst = Instance(fmu_path("Functions"), "me").initialize()
    inst.fmu.enterContinuousTimeMode()
    J_fd, unknowns, knowns = finite_difference(inst, [p, q, r], [u])
    J = jacobian(inst, unknowns, knowns)
    np.testing.assert_allclose(J, J_fd, rtol=1e-6, atol=1e-7)
    inst.free()


def test_thermostat_jacobian_on_both_relay_branches(fmu_path):
    inst = Instance(fmu_path("Thermostat"), "cs").initialize()
    k, C = 10.0, 1000.0
    J = jacobian(inst, ["der(room.T)", "T", "P_heat"], ["room.T", "T_amb"])
    np.testing.assert_allclose(J, [[-k / C, k / C], [1, 0], [0, 0]], rtol=1e-14)
    for k_step in range(40):                  # the heater switches off at t = 35.7 s
        inst.fmu.doStep(k_step * 1.0, 1.0)
    assert inst.get("P_heat") == 0.0
    J = jacobian(inst, ["der(room.T)", "T", "P_heat"], ["room.T", "T_amb"])
    np.testing.assert_allclose(J, [[-k / C, k / C], [1, 0], [0, 0]], rtol=1e-14)
    inst.free()


def test_unknown_must_be_a_derivative_or_output(fmu_path):
    inst = Instance(fmu_path("VanDerPol"), "cs").initialize()
    with pytest.raises(FMICallException):
        inst.fmu.getDirectionalDerivative([inst.vr["osc.mu"]], [inst.vr["osc.x0"]], [1.0])
    assert inst.last_error() == ("fmi2GetDirectionalDerivative: unknown %d (osc.mu) is not a state "
                                 "derivative or an output" % inst.vr["osc.mu"])
    with pytest.raises(FMICallException):
        inst.fmu.getDirectionalDerivative([inst.vr["x0"]], [inst.vr["osc.mu"]], [1.0])
    assert "known %d (osc.mu) is not a continuous state or an input" % inst.vr["osc.mu"] in inst.last_error()
    with pytest.raises(FMICallException):
        inst.fmu.getDirectionalDerivative([inst.vr["x0"]], [inst.vr["u"]], [float("nan")])
    assert "seed nan for u is not finite" in inst.last_error()
    inst.free()
