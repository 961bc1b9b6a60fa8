"""Build products a run reuses: the FMUs of catalog diagrams and the plant's calibrations,
kept in build/ and rebuilt only when a source is newer."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from smarobot.fmu.build import build_fmu
from smarobot.models.catalog import CATALOG, resolve

from .calibration import calibrate_actuator, fit_self_sensing
from .plant import FmuPlant
from .scenario import ScenarioError

BUILD = Path("build")


def _sources_mtime() -> float:
    """The newest modification time of the files an FMU is generated from."""
    import smarobot.fmu as fmu_pkg
    import smarobot.models as models_pkg
    roots = [Path(models_pkg.__file__).parent, Path(fmu_pkg.__file__).parent]
    return max(f.stat().st_mtime for r in roots for f in r.rglob("*") if f.suffix in (".py", ".c", ".h", ".j2"))


def fmu_for(spec: str, where: str) -> Path:
    """A catalog diagram's FMU (built into build/ unless newer than every model and exporter
    source) or an .fmu path."""
    if spec in CATALOG:
        path = BUILD / f"{spec}.fmu"
        if not path.exists() or path.stat().st_mtime < _sources_mtime():
            build_fmu(resolve(spec), path)
        return path
    path = Path(spec)
    if path.suffix != ".fmu" or not path.is_file():
        raise ScenarioError(f"{where}: expected a catalog diagram ({', '.join(CATALOG)}) or an existing .fmu file, "
                            f"got {spec!r}")
    return path


def calibration(plant: FmuPlant, parameters: dict, closed_loop: bool) -> dict:
    """The plant's Eq 14 and Eq 35 fits, cached in build/calibration/ by FMU GUID and overrides."""
    key = hashlib.sha256(json.dumps([plant.md.guid, sorted(parameters.items()), closed_loop]).encode()).hexdigest()[:16]
    cache = BUILD / "calibration" / f"{key}.json"
    if cache.exists():
        return json.loads(cache.read_text())
    act = calibrate_actuator(plant, start=parameters)
    cal = {k: act[k] for k in ("n1", "n2", "n3", "m1", "m2", "m3")}
    if closed_loop:
        cal.update({k: list(v) for k, v in fit_self_sensing(plant, start=parameters).items() if k.startswith("z_")})
    cache.parent.mkdir(parents=True, exist_ok=True)
    tmp = cache.with_name(f".{cache.name}.{os.getpid()}.part")     # sweep workers share the cache: never
    tmp.write_text(json.dumps(cal, indent=1))                     # let one read a half-written file
    os.replace(tmp, cache)
    return cal
