"""Several instances of the real compiled FMUs in one process are independent: the runtime
keeps no globals, so interleaved runs give bit-identical results to runs alone."""

import ctypes

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime

from support.fmi import Instance


def values(inst, names):
    return inst.fmu.getReal([inst.vr[n] for n in names])


class CS:
    """A co-simulation run: start values, and inputs changed at given step indices."""

    def __init__(self, path, names, h, start=None, inputs=None, name="cs", logging=False):
        self.inst = Instance(path, name=name, logging=logging).initialize(start=start)
        self.names, self.h, self.inputs = names, h, inputs or {}
        self.t, self.k, self.out = 0.0, 0, []

    def step(self):
        if self.k in self.inputs:
            self.inst.set(self.inputs[self.k])
        self.inst.fmu.doStep(self.t, self.h)
        self.t += self.h
        self.k += 1
        self.out.append(tuple(values(self.inst, self.names)))


class ME:
    """A ModelExchange run with explicit Euler and event handling."""

    def __init__(self, path, names, h, nx, start=None, name="me"):
        self.inst = Instance(path, kind="me", name=name).initialize(start=start)
        f = self.inst.fmu
        f.enterEventMode()
        f.newDiscreteStates()
        f.enterContinuousTimeMode()
        self.names, self.h, self.nx = names, h, nx
        self.x, self.dx = (ctypes.c_double * nx)(), (ctypes.c_double * nx)()
        self.t, self.out = 0.0, []

    def step(self):
        f = self.inst.fmu
        f.getContinuousStates(self.x, self.nx)
        f.getDerivatives(self.dx, self.nx)
        for i in range(self.nx):
            self.x[i] += self.h * self.dx[i]
        self.t += self.h
        f.setTime(self.t)
        f.setContinuousStates(self.x, self.nx)
        if f.completedIntegratorStep()[0]:
            f.enterEventMode()
            while f.newDiscreteStates()[0]:
                pass
            f.enterContinuousTimeMode()
        f.getDerivatives(self.dx, self.nx)
        self.out.append((*values(self.inst, self.names), *self.dx))


def alone(make, n):
    run = make()
    for _ in range(n):
        run.step()
    return run.out


def interleaved(makes, n):
    runs = [make() for make in makes]
    for _ in range(n):
        for run in runs:
            run.step()
    return [run.out for run in runs]


def test_two_van_der_pol_with_different_parameters(fmu_path):
    path = fmu_path("VanDerPol")
    names = ("x0", "x1", "der(osc.x1)")
    a = lambda: CS(path, names, 0.1, start={"osc.mu": 0.5}, name="a")                      # noqa: E731
    b = lambda: CS(path, names, 0.1, start={"osc.mu": 3.0, "osc.x0": -1.0, "u": 0.2}, name="b")  # noqa: E731
    out_a, out_b = interleaved([a, b], 60)
    assert out_a == alone(a, 60)
    assert out_b == alone(b, 60)
    assert out_a != out_b


def test_two_thermostats_with_different_inputs(fmu_path):
    """Different ambient temperatures, changed at different steps: different event times."""
    path = fmu_path("Thermostat")
    names = ("T", "P_heat", "room.heating")
    a = lambda: CS(path, names, 1.0, inputs={0: {"T_amb": 5.0}, 50: {"T_amb": -20.0}}, name="a")  # noqa: E731
    b = lambda: CS(path, names, 1.0, start={"room.T_off": 23.0}, inputs={30: {"T_amb": 15.0}}, name="b")  # noqa: E731
    out_a, out_b = interleaved([a, b], 150)
    assert out_a == alone(a, 150)
    assert out_b == alone(b, 150)
    on_a = [k for k in range(1, 150) if out_a[k][1] > out_a[k - 1][1]]
    on_b = [k for k in range(1, 150) if out_b[k][1] > out_b[k - 1][1]]
    assert on_a and on_b and on_a != on_b


def test_many_bouncing_balls(fmu_path):
    path = fmu_path("BouncingBall")
    makes = [lambda e=e: CS(path, ("h", "v"), 0.01, start={"ball.e": e}, name=f"ball{e}")
             for e in (0.3, 0.5, 0.7, 0.9)]
    together = interleaved(makes, 150)
    for make, out in zip(makes, together):
        assert out == alone(make, 150)
    # the first bounce is the same for all, the rebound speed scales with e
    rebound = [max(v for _, v in out) for out in together]
    assert rebound == sorted(rebound) and len(set(rebound)) == 4


def test_all_models_side_by_side(fmu_path):
    runs = {
        "FirstOrderLag": lambda: CS(fmu_path("FirstOrderLag"), ("y",), 0.05, inputs={10: {"u": -3.0}}),
        "VanDerPol": lambda: CS(fmu_path("VanDerPol"), ("x0", "x1"), 0.1),
        "BouncingBall": lambda: CS(fmu_path("BouncingBall"), ("h", "v"), 0.01),
        "Thermostat": lambda: CS(fmu_path("Thermostat"), ("T", "P_heat"), 1.0),
        "Functions": lambda: CS(fmu_path("Functions"), ("y", "clipped"), 0.1, inputs={5: {"u": -1.5}}),
    }
    together = interleaved(list(runs.values()), 60)
    for (name, make), out in zip(runs.items(), together):
        assert out == alone(make, 60), name


def test_cs_and_me_instance_side_by_side(fmu_path):
    path = fmu_path("VanDerPol")
    cs = lambda: CS(path, ("x0", "x1"), 0.01, start={"osc.mu": 2.0}, name="cs")          # noqa: E731
    me = lambda: ME(path, ("x0", "x1"), 0.01, 2, start={"u": 0.5}, name="me")           # noqa: E731
    out_cs, out_me = interleaved([cs, me], 100)
    assert out_cs == alone(cs, 100)
    assert out_me == alone(me, 100)
    # ME: explicit Euler from (2, 0) with mu = 1, u = 0.5: first step x1 = 0.01 * (-2 + 0.5)
    assert out_me[0][:2] == (2.0, 0.01 * (-2.0 + 0.5))


def test_cs_and_me_bouncing_balls_side_by_side(fmu_path):
    path = fmu_path("BouncingBall")
    cs = lambda: CS(path, ("h", "v"), 0.01, name="cs")                                   # noqa: E731
    me = lambda: ME(path, ("h", "v"), 0.01, 2, start={"ball.e": 0.5}, name="me")         # noqa: E731
    out_cs, out_me = interleaved([cs, me], 80)
    assert out_cs == alone(cs, 80)
    assert out_me == alone(me, 80)
    assert max(v for _, v, *_ in out_me) < max(v for _, v in out_cs)     # e = 0.5 rebounds slower


def test_freeing_one_instance_leaves_the_other(fmu_path):
    path = fmu_path("VanDerPol")
    b = lambda: CS(path, ("x0", "x1"), 0.1, start={"osc.mu": 1.5}, name="b")             # noqa: E731
    a_run, b_run = CS(path, ("x0",), 0.1, name="a"), b()
    for k in range(40):
        if k == 10:
            a_run.inst.free()
        if k < 10:
            a_run.step()
        b_run.step()
    assert b_run.out == alone(b, 40)


def test_error_in_one_instance_leaves_the_other(fmu_path):
    path = fmu_path("VanDerPol")
    good = lambda: CS(path, ("x0", "x1"), 0.1, name="good")                              # noqa: E731
    bad = Instance(path, name="bad").initialize(start={"osc.mu": 1e20})
    good_run = good()
    for _ in range(5):
        good_run.step()
    with pytest.raises(FMICallException):
        bad.fmu.doStep(0.0, 0.1)                                          # -> Error state
    assert "integration failed" in bad.last_error()
    for _ in range(5):
        good_run.step()
    assert good_run.out == alone(good, 10)
    assert good_run.inst.errors() == []
    assert good_run.inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == good_run.t


def test_experiment_settings_are_per_instance(fmu_path):
    """Stop time and tolerance of one instance do not constrain another."""
    path = fmu_path("VanDerPol")
    a = Instance(path, name="a").initialize(stop_time=0.5, tolerance=1e-3)
    b = Instance(path, name="b").initialize()
    ref = Instance(path, name="ref").initialize()
    a.fmu.doStep(0.0, 0.5)
    b.fmu.doStep(0.0, 5.0)                                                # would pass a's stopTime
    ref.fmu.doStep(0.0, 5.0)
    assert b.get("x0", "x1") == ref.get("x0", "x1")
    with pytest.raises(FMICallException):
        a.fmu.doStep(0.5, 0.1)
    assert a.last_error() == "fmi2DoStep: the step to 0.59999999999999998 would pass stopTime 0.5"
    assert b.errors() == []


def test_fmu_state_does_not_leak_between_instances(fmu_path):
    path = fmu_path("Thermostat")
    a = CS(path, ("T", "P_heat"), 1.0, name="a")
    b_make = lambda: CS(path, ("T", "P_heat"), 1.0, inputs={0: {"T_amb": 20.0}}, name="b")  # noqa: E731
    b = b_make()
    for _ in range(20):
        a.step()
        b.step()
    state = a.inst.fmu.getFMUstate()
    for _ in range(20):
        a.step()
        b.step()
    a.inst.fmu.setFMUstate(state)                                         # restoring a ...
    assert b.out == alone(b_make, 40)                                     # ... does not touch b
    b.step()
    assert b.out == alone(b_make, 41)
    assert b.inst.get("T_amb") == 20.0 and a.inst.get("T_amb") == 5.0
