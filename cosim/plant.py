"""FmuPlant: one FMI 2.0 CoSimulation FMU driven through fmpy's low-level API, by name.

Instantiate once, `reset()` between runs (FMPy #504: the cost is in instantiation, not in
steps); every FMU error is raised as FmuError with the FMU's own log message.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from smarobot.models.errors import SmarobotError


class FmuError(SmarobotError, RuntimeError):
    """An FMU call failed; the message is the FMU's."""


def callbacks(log) -> fmi2CallbackFunctions:
    """FMI 2.0 callbacks with calloc/free and a logger calling log(status, category, message,
    instance_name) with decoded text ('%%' back to '%'). Keep a reference while the instance lives."""
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(
        lambda env, name, status, category, message: log(status, category.decode(errors="replace"),
                                                         message.decode(errors="replace").replace("%%", "%"),
                                                         name.decode(errors="replace")))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


class FmuPlant:
    def __init__(self, path: str | Path, instance_name: str = "plant"):
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"FMU {str(self.path)!r} does not exist")
        self.md = read_model_description(str(self.path))
        if self.md.coSimulation is None:
            raise FmuError(f"{self.path.name} has no CoSimulation interface")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.vr = {name: v.valueReference for name, v in self.variables.items()}
        self.unzipped = tempfile.mkdtemp(prefix="smarobot-fmu-")
        extract(str(self.path), unzipdir=self.unzipped)
        self.messages: list[str] = []
        self._callbacks = callbacks(self._log)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipped,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name)
        self._call(self.fmu.instantiate, callbacks=self._callbacks, loggingOn=False)
        self._fresh = True
        self.time = 0.0

    def _log(self, status, category, message, instance_name):
        if status >= 3:
            self.messages.append(message)

    def _call(self, f, *args, **kw):
        before = len(self.messages)
        try:
            return f(*args, **kw)
        except Exception as e:          # fmpy raises FMICallException, ctypes errors for bad arguments
            detail = self.messages[before:] or [str(e)]
            raise FmuError(f"{self.path.name}: {detail[-1]}") from None

    def unit(self, name: str) -> str:
        v = self.variables[name]
        return v.unit or (v.declaredType.unit if v.declaredType else "") or ""

    def check_names(self, names, what="variable"):
        unknown = [n for n in names if n not in self.vr]
        if unknown:
            raise KeyError(f"{self.path.name} has no {what} {', '.join(map(repr, unknown))}")

    def reset(self, start: dict | None = None, start_time: float = 0.0, tolerance: float | None = None):
        """(Re)initialise with start values (parameters, states, inputs) at start_time."""
        start = dict(start or {})
        self.check_names(start)
        if not self._fresh:
            self._call(self.fmu.reset)
        self._call(self.fmu.setupExperiment, tolerance=tolerance, startTime=start_time)
        self._call(self.fmu.enterInitializationMode)
        if start:
            self.set(start)
        self._call(self.fmu.exitInitializationMode)
        self._fresh = False
        self.time = start_time
        return self

    def set(self, values: dict):
        self._call(self.fmu.setReal, [self.vr[n] for n in values], [float(v) for v in values.values()])

    def get(self, names) -> np.ndarray:
        return np.array(self._call(self.fmu.getReal, [self.vr[n] for n in names]))

    def step(self, h: float):
        self._call(self.fmu.doStep, self.time, h)
        self.time += h

    # Fast paths for the co-simulation loop: ctypes arrays allocated once, raw status codes.
    def setter(self, names):
        """f(values) setting the named variables; raises FmuError on failure."""
        self.check_names(names)
        n, vrs = len(names), (ctypes.c_uint * len(names))(*[self.vr[k] for k in names])
        vals, raw, comp = (ctypes.c_double * len(names))(), self.fmu.fmi2SetReal, self.fmu.component

        def set_values(values):
            vals[:] = values
            if raw(comp, vrs, n, vals) > 1:
                self._fail("fmi2SetReal")
        return set_values

    def getter(self, names):
        """f() -> list of the named variables' values."""
        self.check_names(names)
        n, vrs = len(names), (ctypes.c_uint * len(names))(*[self.vr[k] for k in names])
        vals, raw, comp = (ctypes.c_double * len(names))(), self.fmu.fmi2GetReal, self.fmu.component

        def get_values():
            if raw(comp, vrs, n, vals) > 1:
                self._fail("fmi2GetReal")
            return vals[:]
        return get_values

    def stepper(self):
        """f(h): one fmi2DoStep from the current time."""
        raw, comp = self.fmu.fmi2DoStep, self.fmu.component

        def do_step(h):
            if raw(comp, self.time, h, 1) > 1:
                self._fail("fmi2DoStep")
            self.time += h
        return do_step

    def _fail(self, function):
        detail = self.messages[-1] if self.messages else f"{function} failed"
        raise FmuError(f"{self.path.name} at t={self.time:g} s: {detail}")

    def close(self):
        try:
            self.fmu.terminate()
        except Exception:
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipped, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
