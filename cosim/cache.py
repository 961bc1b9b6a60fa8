"""Build products a run reuses: the FMUs of catalog diagrams and the plant's calibrations,
kept in build/ and rebuilt only when a source is newer.

Several `smarobot` processes may share build/: a rebuild holds an exclusive lock on
`<file>.lock` (fmu.build.locked: fcntl.flock, released when the process ends) and looks again
once it has the lock, so one process builds and the others use its result; a cache file is
written under a per-process temporary name and renamed into place, so a reader sees the old
file or the new one, never half of one.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import smarobot.fmu as fmu_pkg
import smarobot.models as models_pkg
from smarobot.common.files import atomic_write, locked
from smarobot.fmu.build import build_fmu
from smarobot.models.catalog import CATALOG, resolve
from smarobot.models.errors import SmarobotError

from .calibration import calibrate_actuator, fit_self_sensing
from .plant import FmuPlant, model_description
from .scenario import ScenarioError

BUILD = Path("build")
EQ14 = ("n1", "n2", "n3", "m1", "m2", "m3")
EQ35 = ("z_heating", "z_cooling")


class CacheError(SmarobotError):
    """build/ cannot hold a build product; the message names the path."""


def write_atomic(path: Path, data: bytes) -> None:
    """`data` into `path` through a per-process temporary file in the same folder and a rename."""
    try:
        with atomic_write(path, "wb") as f:
            f.write(data)
    except OSError as e:
        raise CacheError(f"{path}: cannot be written ({e.strerror or e})") from None


def _sources_mtime() -> float:
    """The newest modification time of the files an FMU is generated from."""
    roots = [Path(models_pkg.__file__).parent, Path(fmu_pkg.__file__).parent]
    return max(f.stat().st_mtime for r in roots for f in r.rglob("*") if f.suffix in (".py", ".c", ".h", ".j2"))


def _stale(path: Path, sources: float) -> bool:
    return not path.exists() or path.stat().st_mtime < sources


def fmu_for(spec: str, where: str) -> Path:
    """A catalog diagram's FMU (built into build/ unless newer than every model and exporter
    source; one process builds, the others wait for it) or an .fmu path."""
    if spec in CATALOG:
        path = BUILD / f"{spec}.fmu"
        sources = _sources_mtime()
        if _stale(path, sources):
            with locked(path):
                if _stale(path, sources):           # another process may have built it meanwhile
                    build_fmu(resolve(spec), path)
        return path
    path = Path(spec)
    if path.suffix != ".fmu" or not path.is_file():
        raise ScenarioError(f"{where}: expected a catalog diagram ({', '.join(CATALOG)}) or an existing .fmu file, "
                            f"got {spec!r}" + (" (a directory)" if path.is_dir() else ""))
    try:
        model_description(path)
    except SmarobotError as e:
        raise ScenarioError(f"{where}: {e}") from None
    return path


def _read_cache(cache: Path, keys) -> dict | None:
    """A cached calibration, or None if absent or not one (damaged, from an older version)."""
    try:
        cal = json.loads(cache.read_text())
    except (OSError, ValueError):
        return None
    return cal if isinstance(cal, dict) and all(k in cal for k in keys) else None


def calibration(plant: FmuPlant, parameters: dict, closed_loop: bool) -> dict:
    """The plant's Eq 14 and Eq 35 fits, cached in build/calibration/ by FMU GUID and overrides."""
    key = hashlib.sha256(json.dumps([plant.md.guid, sorted(parameters.items()), closed_loop]).encode()).hexdigest()[:16]
    cache = BUILD / "calibration" / f"{key}.json"
    keys = EQ14 + (EQ35 if closed_loop else ())
    cal = _read_cache(cache, keys)
    if cal is not None:
        return cal
    with locked(cache):                             # one process fits, the others read its result
        cal = _read_cache(cache, keys)
        if cal is not None:
            return cal
        act = calibrate_actuator(plant, start=parameters)
        cal = {k: act[k] for k in EQ14}
        if closed_loop:
            cal.update({k: list(v) for k, v in fit_self_sensing(plant, start=parameters).items() if k in EQ35})
        write_atomic(cache, json.dumps(cal, indent=1).encode())
    return cal
