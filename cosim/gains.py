"""Gain sets: the free gains of a position controller by name, at a sample time.

A controller declares its free gains (`gains`, the parameters `smarobot tune` chooses), the
values the paper prints for them (`printed_gains`, Table 3) and how each scales with the sample
time (`gain_dt_exponents`: gain(dt) = gain(dt0) (dt/dt0)^exponent; TDE's B_bar has 1, its
stability bound being proportional to dt). A scenario names a set per controller table
(docs/controllers.md, "Tuning"):

    [controller.tde]
    gains = "tuned"          # "default" (the declaration's values, as without the key), "printed"
                             # (Table 3), "tuned" (the shipped files of controllers/gains/ at the
                             # scenario's dt) or "path/to/file.toml" (a file `smarobot tune` wrote,
                             # relative to the scenario's folder)
    lam = 1.0                # a parameter given beside the set wins over it

A gains file (written by `smarobot tune`):

    controller = "tde"       # the controller's registry (or class) name
    dt = 0.05                # s: the sample time it was tuned at; a scenario must run at it
    [gains]                  # some or all of the controller's free gains, positive numbers
    B = 0.0061
    [tuning]                 # how they were found (free-form: the command, the costs)

"tuned" reads controllers/gains/NAME_dtDT.toml; between two shipped sample times each gain is
interpolated linearly in (log dt, log gain), outside them the nearest file's gains are scaled by
`gain_dt_exponents`. Every error is one line naming the gains file and the key.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import smarobot.controllers as pkg
from smarobot.controllers import REGISTRY
from smarobot.common.files import atomic_write
from smarobot.models.errors import SmarobotError

from .loop import LoopError, name_of, resolve

SETS = ("default", "printed", "tuned")
FILE_KEYS = ("controller", "dt", "gains", "tuning")
MAX_BYTES = 64 * 1024
DT_RTOL = 1e-9


class GainsError(SmarobotError, ValueError):
    """A gain set that cannot be had: an unknown name, a bad gains file or key; one line."""


def gains_dir() -> Path:
    """The folder of the shipped tuned gains (controllers/gains/)."""
    return Path(pkg.__file__).resolve().parent / "gains"


def free_gains(cls) -> tuple:
    return tuple(getattr(cls, "gains", ()) or ())


def dt_exponents(cls) -> dict:
    return dict(getattr(cls, "gain_dt_exponents", {}) or {})


def default_gains(cls) -> dict:
    """The declaration's values of the free gains."""
    return {g: float(cls.params[g].value) for g in free_gains(cls)}


def scaled(cls, gains: dict, dt_from: float, dt_to: float) -> dict:
    """Gains of sample time dt_from carried to dt_to by the declared exponents."""
    exps = dt_exponents(cls)
    return {g: v * (dt_to / dt_from) ** exps.get(g, 0.0) for g, v in gains.items()}


def _show(path) -> str:
    text = str(path)
    return text if text.isprintable() else json.dumps(text)


def _gain_list(cls) -> str:
    return f"{cls.__name__} ({', '.join(free_gains(cls))})"


def read_file(path: str | Path, cls, name: str) -> tuple:
    """(gains, dt, tuning table) of a gains file for controller `name` of class `cls`, checked."""
    path = Path(path)
    where = _show(path)
    try:
        raw = path.read_bytes() if path.is_file() else None
    except OSError as e:
        raise GainsError(f"{where}: cannot read the gains file ({e.strerror or e})") from None
    if raw is None:
        raise GainsError(f"{where}: no such gains file")
    if len(raw) > MAX_BYTES:
        raise GainsError(f"{where}: the file is larger than {MAX_BYTES // 1024} KiB, the limit for a gains file")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise GainsError(f"{where}: not UTF-8 TOML (a binary file?)") from None
    except tomllib.TOMLDecodeError as e:
        raise GainsError(f"{where}: not valid TOML: {' '.join(str(e).split())}") from None
    for k in data:
        if k not in FILE_KEYS:
            raise GainsError(f"{where}: {k}: expected one of the keys {', '.join(FILE_KEYS)} (unknown key)")
    for k in ("controller", "dt", "gains"):
        if k not in data:
            raise GainsError(f"{where}: {k}: expected a value (missing key)")
    if data["controller"] not in (name, cls.__name__):
        raise GainsError(f"{where}: controller: expected {name!r} (the gains of another controller do not "
                         f"apply), got {data['controller']!r}")
    dt = data["dt"]
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (math.isfinite(dt) and dt > 0):
        raise GainsError(f"{where}: dt: expected the sample time in s (a positive number), got {dt!r}")
    table = data["gains"]
    if not isinstance(table, dict) or not table:
        raise GainsError(f"{where}: gains: expected a table of gains of {_gain_list(cls)}, got {table!r}")
    gains = {}
    for g, v in table.items():
        if g not in free_gains(cls):
            raise GainsError(f"{where}: gains.{g}: expected one of the gains of {_gain_list(cls)} (unknown key)")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise GainsError(f"{where}: gains.{g}: expected a positive finite number, got {v!r}")
        gains[g] = float(v)
    tuning = data.get("tuning", {})
    if not isinstance(tuning, dict):
        raise GainsError(f"{where}: tuning: expected a table, got {tuning!r}")
    return gains, float(dt), tuning


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if v != v else "inf" if v > 0 else "-inf")
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML for {v!r}")


def file_text(name: str, dt: float, gains: dict, tuning: dict, comment: str = "") -> str:
    """The text of a gains file (what write_file writes)."""
    lines = [f"# {c}" for c in comment.splitlines()] if comment else []
    lines += [f"controller = {_toml_value(name)}", f"dt = {_toml_value(float(dt))}", "", "[gains]"]
    lines += [f"{g} = {_toml_value(float(v))}" for g, v in gains.items()]
    lines += ["", "[tuning]"] + [f"{k} = {_toml_value(v)}" for k, v in tuning.items()]
    return "\n".join(lines) + "\n"


def write_file(path: str | Path, name: str, dt: float, gains: dict, tuning: dict, comment: str = "") -> Path:
    """A gains file, written through a temporary name and a rename (never half a file)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(path, "w") as f:
            f.write(file_text(name, dt, gains, tuning, comment))
    except OSError as e:
        raise GainsError(f"{_show(path)}: cannot write the gains file ({e.strerror or e})") from None
    return path


_SHIPPED = re.compile(r"^(?P<name>.+)_dt(?P<dt>[0-9.eE+-]+)\.toml$")


def shipped(name: str) -> dict:
    """{dt: path} of the shipped tuned gains of controller `name` (controllers/gains/NAME_dtDT.toml)."""
    out = {}
    folder = gains_dir()
    for p in sorted(folder.glob(f"{name}_dt*.toml")) if folder.is_dir() else ():
        m = _SHIPPED.match(p.name)
        if m and m.group("name") == name:
            try:
                out[float(m.group("dt"))] = p
            except ValueError:
                continue
    return dict(sorted(out.items()))


def shipped_name(name: str, dt: float) -> str:
    return f"{name}_dt{dt:g}.toml"


def tuned_gains(cls, name: str, dt: float) -> dict:
    """The shipped tuned gains of `name` at dt: a file's own at its dt, interpolated between two
    (linear in log dt and log gain), or the nearest scaled by the declared exponents."""
    files = shipped(name)
    if not files:
        raise GainsError(f"no tuned gains for {name!r} in {_show(gains_dir())} (write them with smarobot tune "
                         f"scenarios/tuning.toml --controller {name} --dt DT -o {_show(gains_dir())}/{name}_dtDT.toml)")
    sets = {}
    for d, p in files.items():
        g, file_dt, _ = read_file(p, cls, name)
        if abs(file_dt - d) > DT_RTOL * d:
            raise GainsError(f"{_show(p)}: dt: expected {d:g} (the sample time in the file's name), got {file_dt:g}")
        sets[d] = {**default_gains(cls), **g}
    dts = list(sets)
    for d in dts:
        if abs(dt - d) <= DT_RTOL * d:
            return dict(sets[d])
    below, above = [d for d in dts if d < dt], [d for d in dts if d > dt]
    if below and above:
        lo, hi = below[-1], above[0]
        w = math.log(dt / lo) / math.log(hi / lo)
        return {g: math.exp((1 - w) * math.log(sets[lo][g]) + w * math.log(sets[hi][g])) for g in sets[lo]}
    nearest = below[-1] if below else above[0]
    return scaled(cls, sets[nearest], nearest, dt)


def gain_set(controller, which: str, dt: float, base: Path | None = None) -> dict:
    """The free gains of a position controller (a registry name, 'file.py:Class' or a class) in the
    set `which` ("default", "printed", "tuned" or a gains file, relative to `base`) at sample time
    dt: {parameter: value}. What a scenario's `gains` key selects, and what a study (the claims)
    calls to run a controller under a named set."""
    if isinstance(controller, type):

        cls = controller
        name = next((k for k, c in REGISTRY.items() if c is cls), cls.__name__)
    else:
        try:
            cls = resolve(controller, base)
        except LoopError as e:
            raise GainsError(str(e)) from None
        name = name_of(controller)
    if not free_gains(cls):
        raise GainsError(f"{cls.__name__} declares no free gains (a class attribute gains = (...)), so it has "
                         f"no gain sets")
    if not isinstance(which, str):
        raise GainsError(f"expected one of {', '.join(map(repr, SETS))} or a gains file (.toml), got {which!r}")
    if which == "default":
        return default_gains(cls)
    if which == "printed":
        printed = getattr(cls, "printed_gains", None)
        if not printed:
            raise GainsError(f"{cls.__name__} declares no printed gains (printed_gains)")
        return {**default_gains(cls), **{g: float(v) for g, v in printed.items()}}
    if which == "tuned":
        return tuned_gains(cls, name, dt)
    if not which.endswith(".toml"):
        raise GainsError(f"expected one of {', '.join(map(repr, SETS))} or a gains file (.toml), got {which!r}")
    path = Path(which)
    if not path.is_absolute() and base is not None:
        path = Path(base) / path
    gains, file_dt, _ = read_file(path, cls, name)
    if abs(file_dt - dt) > DT_RTOL * dt:
        raise GainsError(f"{_show(path)}: dt: gains tuned at dt = {file_dt:g} s, expected the run's dt = {dt:g} s "
                         f"(tune at this dt, or name gains = \"tuned\")")
    return {**default_gains(cls), **gains}
