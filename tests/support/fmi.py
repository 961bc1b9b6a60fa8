"""A thin harness over fmpy's low-level FMI 2.0 classes for tests: it captures the
FMU's log messages and addresses variables by name. Everything goes through the real
compiled binary; nothing here imitates FMI behaviour."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2Error

from smarobot.cosim.plant import callbacks

_UNZIPPED: dict = {}


def unzipped(path) -> str:
    """Extract an FMU once per test session."""
    key = str(Path(path).resolve())
    if key not in _UNZIPPED:
        _UNZIPPED[key] = extract(key, unzipdir=tempfile.mkdtemp(prefix="smarobot-test-"))
    return _UNZIPPED[key]


class Instance:
    """One FMU instance (CoSimulation or ModelExchange) with captured log messages."""

    def __init__(self, path, kind: str = "cs", logging: bool = False, name: str = "instance",
                 guid: str | None = None):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []     # (status, category, text)
        cls = FMU2Slave if kind == "cs" else FMU2Model
        ident = (self.md.coSimulation if kind == "cs" else self.md.modelExchange).modelIdentifier
        self.fmu = cls(guid=guid or self.md.guid, unzipDirectory=unzipped(path), modelIdentifier=ident,
                       instanceName=name)
        self.callbacks = callbacks(self._log)
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging)

    def _log(self, status, category, text, instance_name):
        self.messages.append((status, category, text))

    # -- conveniences -------------------------------------------------------------------
    def initialize(self, start: dict | None = None, start_time: float = 0.0, stop_time=None, tolerance=None):
        """setupExperiment, start values, enter and exit initialization mode."""
        self.fmu.setupExperiment(tolerance=tolerance, startTime=start_time, stopTime=stop_time)
        self.fmu.enterInitializationMode()
        if start:
            self.set(start)
        self.fmu.exitInitializationMode()
        return self

    def set(self, values: dict):
        self.fmu.setReal([self.vr[n] for n in values], [float(v) for v in values.values()])

    def get(self, *names):
        values = self.fmu.getReal([self.vr[n] for n in names])
        return values[0] if len(names) == 1 else values

    def errors(self) -> list[str]:
        return [text for status, _, text in self.messages if status >= 3]

    def last_error(self) -> str:
        errs = self.errors()
        return errs[-1] if errs else ""

    def free(self):
        self.fmu.freeInstance()


def rejected(inst: Instance, call, *args) -> str:
    """Call `call(*args)`, expect fmi2Error and exactly one new error message; return it."""
    before = len(inst.errors())
    with pytest.raises(FMICallException) as exc:
        call(*args)
    assert exc.value.status == fmi2Error
    errors = inst.errors()
    assert len(errors) == before + 1, errors[before:]
    return errors[-1]


def cleanup():
    for d in _UNZIPPED.values():
        shutil.rmtree(d, ignore_errors=True)
    _UNZIPPED.clear()
