"""FmuPlant: one FMI 2.0 CoSimulation FMU driven through fmpy's low-level API, by name.

Instantiate once, `reset()` between runs (FMPy #504: the cost is in instantiation, not in
steps). Every failure is raised as FmuError in one line: the instance, the FMU file, the
simulation time, the FMI call and the FMU's own log message, e.g.

    plant (SoftRobot.fmu) at t=12.3 s: fmi2SetReal: value nan for V_sma2 is not finite

on every path: opening the archive, instantiation, reset, set/get/step and the fast
setter/getter/stepper of the co-simulation loop. The fast paths call the C functions
directly (fmpy's wrappers raise FMICallException before a status can be read, and cost a
Python frame per call) and test the returned status.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)

from smarobot.common.files import remove_stale
from smarobot.models.errors import SmarobotError

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


class FmuError(SmarobotError, RuntimeError):
    """An FMU call failed; the message is one line ending in the FMU's own log message."""


class UnknownVariable(FmuError, KeyError):
    """A variable name the FMU does not have (a KeyError too, for callers that map names)."""

    def __str__(self):                 # KeyError would quote the message
        return str(self.args[0])


def one_line(text: str) -> str:
    """A message on one line: line breaks and other control characters become spaces."""
    return " ".join("".join(c if c.isprintable() else " " for c in str(text)).split())


def callbacks(log) -> fmi2CallbackFunctions:
    """FMI 2.0 callbacks with calloc/free and a logger calling log(status, category, message,
    instance_name) with decoded text ('%%' back to '%'). Keep a reference while the instance lives."""
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(
        lambda env, name, status, category, message: log(status, (category or b"").decode(errors="replace"),
                                                         (message or b"").decode(errors="replace").replace("%%", "%"),
                                                         (name or b"").decode(errors="replace")))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


MAX_FMU_MB = 1024                # total uncompressed size of an FMU archive [MiB] (SMAROBOT_FMU_MAX_MB raises it)
MAX_FMU_ENTRIES = 10_000         # entries of an FMU archive (SMAROBOT_FMU_MAX_ENTRIES raises it)
MAX_DESCRIPTION_MB = 64          # modelDescription.xml, parsed in memory


def _limit(name: str, default: int) -> int:
    text = os.environ.get(name, "")
    if not text:
        return default
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise FmuError(f"{name}={text[:40]!r}: expected a positive integer")
    return value


def check_archive(path: Path) -> None:
    """An FMU archive within the budget, read from its directory before anything is inflated: at most
    MAX_FMU_ENTRIES entries and MAX_FMU_MB MiB uncompressed (zipfile stops each entry at its declared
    size, so the sum is what extraction can write), modelDescription.xml at most MAX_DESCRIPTION_MB."""
    entries, megabytes = _limit("SMAROBOT_FMU_MAX_ENTRIES", MAX_FMU_ENTRIES), _limit("SMAROBOT_FMU_MAX_MB", MAX_FMU_MB)
    try:                          # the count from the end record first: a directory of millions of entries is
        with open(path, "rb") as f:   # refused before zipfile parses it into memory
            end = zipfile._EndRecData(f)
        declared = end[zipfile._ECD_ENTRIES_TOTAL] if end else 0
    except (OSError, AttributeError, IndexError, TypeError, ValueError):
        declared = 0
    if declared > entries:
        raise FmuError(f"{path}: the archive has {declared} entries, above the limit of {entries} for an FMU "
                       f"(SMAROBOT_FMU_MAX_ENTRIES raises it)")
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        raise FmuError(f"{path}: not an FMU (a damaged zip archive: {one_line(e)})") from None
    if len(infos) > entries:
        raise FmuError(f"{path}: the archive has {len(infos)} entries, above the limit of {entries} for an FMU "
                       f"(SMAROBOT_FMU_MAX_ENTRIES raises it)")
    total = sum(i.file_size for i in infos)
    if total > megabytes * 2 ** 20:
        raise FmuError(f"{path}: the archive inflates to {total / 2 ** 20:.4g} MiB, above the limit of {megabytes} MiB "
                       f"for an FMU (SMAROBOT_FMU_MAX_MB raises it)")
    xml = [i for i in infos if i.filename == "modelDescription.xml"]
    if xml and xml[0].file_size > MAX_DESCRIPTION_MB * 2 ** 20:
        raise FmuError(f"{path}: modelDescription.xml inflates to {xml[0].file_size / 2 ** 20:.4g} MiB, above the "
                       f"limit of {MAX_DESCRIPTION_MB} MiB")


UNZIP_PREFIX = "smarobot-fmu-"   # + the pid of the process that unpacked it + a random part
_swept = False


def remove_stale_folders() -> list:
    """Remove the unpacked FMUs in the temporary folder that no living process owns (a run killed
    with SIGKILL cannot remove its own); done once per process, before its first unpacking."""
    global _swept
    if _swept:
        return []
    _swept = True

    return remove_stale(Path(tempfile.gettempdir()), UNZIP_PREFIX)


def unpack(path: Path) -> str:
    """The archive unpacked into a new folder of the temporary folder named by this process (pid), so a
    folder a killed process leaves is removed at the next start (remove_stale_folders); one-line errors."""
    path = Path(path)
    folder = tempfile.mkdtemp(prefix=f"{UNZIP_PREFIX}{os.getpid()}-")
    try:
        extract(str(path), unzipdir=folder)
    except OSError as e:                  # a full disk, a file that cannot be written
        shutil.rmtree(folder, ignore_errors=True)
        raise FmuError(f"{path.name}: cannot unpack the archive into {tempfile.gettempdir()} "
                       f"({e.strerror or one_line(e)})") from None
    except BaseException as e:            # fmpy's own refusals (illegal paths), zipfile's errors, Ctrl-C
        shutil.rmtree(folder, ignore_errors=True)
        if isinstance(e, KeyboardInterrupt):
            raise
        raise FmuError(f"{path.name}: cannot unpack the archive ({one_line(e)})") from None
    return folder


def model_description(path: str | Path):
    """fmpy's model description of an .fmu archive; FmuError (one line) if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise FmuError(f"FMU {str(path)!r} does not exist" if not path.exists()
                       else f"FMU {str(path)!r} is not a file")
    if not zipfile.is_zipfile(path):
        raise FmuError(f"{path}: not an FMU (not a zip archive)")
    check_archive(path)
    try:
        return read_model_description(str(path))
    except Exception as e:     # a damaged archive or XML: fmpy raises many kinds (KeyError, lxml, ValueError)
        raise FmuError(f"{path}: not a valid FMI 2.0 FMU ({one_line(e) or type(e).__name__})") from None


class FmuPlant:
    def __init__(self, path: str | Path, instance_name: str = "plant"):
        self.path = Path(path)
        self.instance_name = instance_name
        self.time = 0.0
        self.md = model_description(self.path)
        if self.md.coSimulation is None:
            raise FmuError(f"{self.path.name} has no CoSimulation interface")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.vr = {name: v.valueReference for name, v in self.variables.items()}
        self.messages: list[str] = []
        self._reported = 0              # messages before this index belong to errors already raised
        remove_stale_folders()
        self.unzipped = unpack(self.path)
        self.fmu = None
        try:
            self._callbacks = callbacks(self._log)
            try:
                self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipped,
                                     modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name)
            except Exception as e:      # no binary for this platform, a library that does not load
                raise FmuError(f"{self.path.name}: cannot load its binary ({one_line(e)})") from None
            self._call("fmi2Instantiate", self.fmu.instantiate, callbacks=self._callbacks, loggingOn=False)
        except BaseException:
            if self.fmu is not None:
                try:
                    self.fmu.freeLibrary()
                except Exception:       # cleaning up after the error already being raised
                    pass
            shutil.rmtree(self.unzipped, ignore_errors=True)
            raise
        self._raw = self.fmu._functions          # the C functions themselves, without fmpy's status check
        self._fresh = True

    def _log(self, status, category, message, instance_name):
        if status >= 2:                          # discard, error, fatal: the reason of a failed call
            self.messages.append(message)
            del self.messages[:-20]
            self._reported = min(self._reported, len(self.messages))

    def _error(self, function: str, status: int | None = None, detail: str = "") -> FmuError:
        """The one-line error of a failed call, with the FMU's newest message logged since the last error."""
        new = self.messages[self._reported:]
        self._reported = len(self.messages)
        message = new[-1] if new else detail or (f"failed with status {status} ({_STATUS[status]})"
                                                  if status is not None and 0 <= status < len(_STATUS)
                                                  else "failed")
        message = one_line(message)
        if not message.startswith(function):
            message = f"{function}: {message}"
        return FmuError(f"{self.instance_name} ({self.path.name}) at t={self.time:g} s: {message}")

    def _call(self, function: str, f, *args, **kw):
        try:
            return f(*args, **kw)
        except Exception as e:          # fmpy raises FMICallException, a plain Exception, ctypes errors
            raise self._error(function, getattr(e, "status", None), "" if hasattr(e, "status") else one_line(e)) \
                from None

    def unit(self, name: str) -> str:
        v = self.variables[name]
        return v.unit or (v.declaredType.unit if v.declaredType else "") or ""

    def check_names(self, names, what="variable"):
        unknown = [n for n in names if n not in self.vr]
        if unknown:
            raise UnknownVariable(f"{self.path.name} has no {what} {', '.join(map(repr, unknown))}")

    def reset(self, start: dict | None = None, start_time: float = 0.0, tolerance: float | None = None):
        """(Re)initialise with start values (parameters, states, inputs) at start_time."""
        start = dict(start or {})
        self.check_names(start)
        self.time = start_time
        if not self._fresh:
            self._call("fmi2Reset", self.fmu.reset)
        self._fresh = False
        self._call("fmi2SetupExperiment", self.fmu.setupExperiment, tolerance=tolerance, startTime=start_time)
        self._call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)
        if start:
            self.set(start)
        self._call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)
        return self

    def set(self, values: dict):
        self.check_names(values)
        self._call("fmi2SetReal", self.fmu.setReal, [self.vr[n] for n in values], [float(v) for v in values.values()])

    def get(self, names) -> np.ndarray:
        self.check_names(names)
        return np.array(self._call("fmi2GetReal", self.fmu.getReal, [self.vr[n] for n in names]))

    def step(self, h: float):
        self._call("fmi2DoStep", self.fmu.doStep, self.time, h)
        self.time += h

    # Fast paths for the co-simulation loop: ctypes arrays allocated once, the C function
    # called directly, its status tested (> 1: discard, error or fatal).
    def setter(self, names):
        """f(values) setting the named variables; raises FmuError on failure."""
        self.check_names(names)
        n, vrs = len(names), (ctypes.c_uint * len(names))(*[self.vr[k] for k in names])
        vals, raw, comp = (ctypes.c_double * len(names))(), self._raw["fmi2SetReal"], self.fmu.component

        def set_values(values):
            vals[:] = values
            status = raw(comp, vrs, n, vals)
            if status > 1:
                raise self._error("fmi2SetReal", status)
        return set_values

    def getter(self, names):
        """f() -> list of the named variables' values; raises FmuError on failure."""
        self.check_names(names)
        n, vrs = len(names), (ctypes.c_uint * len(names))(*[self.vr[k] for k in names])
        vals, raw, comp = (ctypes.c_double * len(names))(), self._raw["fmi2GetReal"], self.fmu.component

        def get_values():
            status = raw(comp, vrs, n, vals)
            if status > 1:
                raise self._error("fmi2GetReal", status)
            return vals[:]
        return get_values

    def stepper(self):
        """f(h): one fmi2DoStep from the current time; raises FmuError on failure."""
        raw, comp = self._raw["fmi2DoStep"], self.fmu.component

        def do_step(h):
            status = raw(comp, self.time, h, 1)
            if status > 1:
                raise self._error("fmi2DoStep", status)
            self.time += h
        return do_step

    def close(self):
        if self.fmu is None:
            return
        try:
            self.fmu.terminate()
        except Exception:               # an instance in the error state cannot terminate; free it anyway
            pass
        self.fmu.freeInstance()
        self.fmu = None
        shutil.rmtree(self.unzipped, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
