"""The plant linearised from its FMU: operating points on a hysteresis branch, and A, B, C, D
from fmi2GetDirectionalDerivative on a ModelExchange instance.

An operating point is reached by co-simulating the FMU (CS) and is then handed to a fresh
ModelExchange instance as start values: the continuous states, the memories (the hysteresis
branch and its anchors) and the inputs. With the memories frozen, the linearisation is the
one along that branch:

* heating: V_SMA-2 raised slowly from 0 and held; the steady state on the heating branch;
* cooling: the wire first fully transformed at V_max, then V lowered and held;
* minor:   a heating point, then V lowered by `minor_step`: a reversal inside the loop, where the
           cooling branch is flat and the plant's gain from V to x is close to zero.

Both run with the rig's instruments made ideal (models.soft_robot.IDEAL_INSTRUMENTS): the PWM
driver's steps have a zero Jacobian and leave no continuous voltage to bisect on.

C and D: outputs that are FMU outputs come from the directional derivatives; a state chosen as an
output (e.g. flex.x_f, the position seen by the sensor, what the controllers measure) has the row
e_i of C, which directional derivatives of outputs do not give (Reference-FMUs #657).
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
from fmpy.fmi2 import FMU2Model

from smarobot.cosim.plant import FmuError, FmuPlant, callbacks
from smarobot.models.errors import SmarobotError
from smarobot.models.soft_robot import HELD_BRANCH, IDEAL_INSTRUMENTS

BRANCHES = ("heating", "cooling", "minor")


class OperatingPointError(SmarobotError, ValueError):
    """An operating point the plant cannot reach; the message gives the reachable range."""


@dataclass
class OperatingPoint:
    branch: str
    x: float                 # tip position [mm] at the point
    V: float                 # the held SMA-2 voltage [V]
    values: dict             # states, memories and inputs by name
    time: float


def _settle(plant: FmuPlant, V: float, hold: float, dt: float):
    """Hold V for `hold` seconds: a constant input needs no communication points (the FMU's own
    integrator steps through; 1 s steps keep its step-size control warm)."""
    plant.setter(["V_sma2"])([V])
    step = plant.stepper()
    n = max(1, int(round(hold)))
    for _ in range(n):
        step(hold / n)


def _ramp(plant: FmuPlant, v0: float, v1: float, rate: float, dt: float):
    n = max(1, int(round(abs(v1 - v0) / rate / dt)))
    put, step = plant.setter(["V_sma2"]), plant.stepper()
    for k in range(1, n + 1):
        put([v0 + (v1 - v0) * k / n])
        step(dt)


def _steady_x(plant, branch, V, start, dt, v_max, hold=150.0, rate=0.02):
    plant.reset(start)
    if branch == "heating":
        _ramp(plant, 0.0, V, rate, dt)
    else:
        _ramp(plant, 0.0, v_max, 0.05, dt)
        _settle(plant, v_max, 30.0, dt)
        _ramp(plant, v_max, V, rate, dt)
    _settle(plant, V, hold, dt)
    return float(plant.get(["x"])[0])


def operating_point(plant: FmuPlant, x_op: float, branch: str = "heating", start: dict | None = None,
                    dt: float = 0.05, minor_step: float = 0.05) -> OperatingPoint:
    """The steady state at tip position x_op [mm] on the given branch (bisection on V)."""
    if branch not in BRANCHES:
        raise OperatingPointError(f"branch {branch!r} is not one of {', '.join(BRANCHES)}")
    start = {**(start or {}), **IDEAL_INSTRUMENTS}      # a voltage continuous enough to bisect on
    v_max = float(plant.reset(start).get(["driver.V_max"])[0])
    ramp_branch = "cooling" if branch == "cooling" else "heating"
    lo, hi = 0.0, v_max
    x_lo, x_hi = (_steady_x(plant, ramp_branch, v, start, dt, v_max) for v in (lo, hi))
    margin = 0.5
    if not (x_lo + margin < x_op < x_hi - margin):
        raise OperatingPointError(f"operating point x = {x_op:g} mm is outside the plant's range on the {branch} "
                                  f"branch: {x_lo + margin:.1f} to {x_hi - margin:.1f} mm")
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if _steady_x(plant, ramp_branch, mid, start, dt, v_max) < x_op:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-5:
            break
    V = 0.5 * (lo + hi)
    _steady_x(plant, ramp_branch, V, start, dt, v_max)
    if branch == "minor":
        V -= minor_step
        _settle(plant, V, 100.0, dt)
    names = state_names(plant) + memory_names(plant) + input_names(plant)
    values = dict(zip(names, plant.get(names)))
    return OperatingPoint(branch, float(plant.get(["x"])[0]), V, values, plant.time)


def state_names(plant: FmuPlant) -> list:
    return [d.variable.derivative.name for d in plant.md.derivatives]


def memory_names(plant: FmuPlant) -> list:
    return [v.name for v in plant.md.modelVariables if v.causality == "local" and v.variability == "discrete"]


def input_names(plant: FmuPlant) -> list:
    return [v.name for v in plant.md.modelVariables if v.causality == "input"]


class _ModelExchange:
    """A ModelExchange instance initialised at an operating point."""

    def __init__(self, plant: FmuPlant, point: OperatingPoint, start: dict):
        self.md, self.vr = plant.md, plant.vr
        self.messages = []
        cb = self._cb = callbacks(lambda status, category, message, name: self.messages.append(message) if status >= 3 else None)
        # the same binary as the CS instance, from the folder the plant already extracted
        self.fmu = FMU2Model(guid=self.md.guid, unzipDirectory=plant.unzipped,
                             modelIdentifier=self.md.modelExchange.modelIdentifier, instanceName="linearize")
        try:
            self.fmu.instantiate(callbacks=cb)
            self.fmu.setupExperiment(startTime=point.time)
            self.fmu.enterInitializationMode()
            values = {**start, **point.values}
            self.fmu.setReal([self.vr[k] for k in values], list(values.values()))
            self.fmu.exitInitializationMode()
        except Exception as e:
            raise FmuError(f"{plant.path.name}: {self.messages[-1] if self.messages else e}") from None

    def jacobian(self, unknowns, knowns) -> np.ndarray:
        vu, vk = [self.vr[n] for n in unknowns], [self.vr[n] for n in knowns]
        cols = [list(self.fmu.getDirectionalDerivative(vu, vk, list(e))) for e in np.eye(len(vk))]
        return np.column_stack(cols) if cols else np.zeros((len(vu), 0))

    def close(self):
        self.fmu.freeInstance()


MEASURED = {"x_meas": "flex.x_f"}     # the position the controllers measure: the sensor's lagged state


def linearize(plant: FmuPlant, point: OperatingPoint, inputs=("V_sma2",), outputs=MEASURED,
              start: dict | None = None) -> ct.StateSpace:
    """A, B, C, D at the point. `outputs` maps signal names to FMU variables (or is a list of
    FMU variable names). The python-control system carries the signal names; its state names
    are the FMU's with '.' replaced by '_' (python-control allows no dots)."""
    if not isinstance(outputs, dict):
        outputs = {y: y for y in outputs}
    # On a branch the wire sits at its running extreme, where theta's rate q is 0 up to the integrator's
    # noise and its sign picks the side of the stop's kink (a retreat of a few microkelvin freezes xi).
    # The Jacobian of the branch is that of the wire moving along it: the branch held there.
    along = HELD_BRANCH if point.branch in ("heating", "cooling") and "tendon_phase.hold_branch" in plant.vr else {}
    me = _ModelExchange(plant, point, {**(start or {}), **IDEAL_INSTRUMENTS, **along})
    try:
        states = state_names(plant)
        ders = [f"der({s})" for s in states]
        A = me.jacobian(ders, states)
        B = me.jacobian(ders, list(inputs))
        C = np.zeros((len(outputs), len(states)))
        D = np.zeros((len(outputs), len(inputs)))
        for i, y in enumerate(outputs.values()):
            if y in states:                           # a state as an output: its row is e_i
                C[i, states.index(y)] = 1.0
            else:
                C[i] = me.jacobian([y], states)[0]
                D[i] = me.jacobian([y], list(inputs))[0]
    finally:
        me.close()
    clean = [n.replace(".", "_") for n in states]
    return ct.ss(A, B, C, D, states=clean, inputs=[n.replace(".", "_") for n in inputs],
                 outputs=[n.replace(".", "_") for n in outputs], name=f"SoftRobot_{point.branch}")


def second_order(sys) -> dict:
    """Eq 25's view of the plant: x/V = K_x / ((tau1 s + 1)(tau2 s + 1)), so B = tau1 tau2 / K_x.

    K_x is the DC gain of the SISO transfer function after pole-zero cancellation (states the
    input does not reach, and the martensite fraction's integrator that its zero cancels);
    tau1 >= tau2 are its two slowest poles. Inside a minor loop K_x is about 0 and B infinite."""
    g = ct.minreal(ct.tf(sys), tol=1e-6, verbose=False)
    poles = np.asarray(ct.poles(g))
    slow = sorted(poles, key=lambda p: abs(p.real))
    K = float(np.real(ct.dcgain(g))) if len(poles) and min(abs(poles)) > 1e-9 else np.inf
    if len(slow) < 2 or abs(K) < 1e-9 or not np.isfinite(K):
        return {"K_x": K if np.isfinite(K) else 0.0, "tau1": np.inf, "tau2": np.inf, "B": np.inf, "poles": poles}
    tau1, tau2 = (-1.0 / p.real for p in slow[:2])
    return {"K_x": K, "tau1": float(tau1), "tau2": float(tau2), "B": float(tau1 * tau2 / K), "poles": poles}
