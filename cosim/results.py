"""Result files: CSV, strict JSON and PNG, written so that a failed, interrupted or disk-full
run leaves nothing that looks like a result.

Every file is written under a temporary name in its own folder and renamed over its final
name only when complete (os.replace is atomic on one file system and replaces a symlink
itself, never the file it points to); the files of one result (a scenario's CSVs, JSONs and
PNG; a simulation's CSV, JSON and PNG) are renamed together, after all of them were written
(`Batch`). The output folder is created and checked for writing
before a simulation starts (`prepare_folder`). JSON is strict: a non-finite number is written
as a string ("never" for a settling time that never comes, "nan"), never as Infinity/NaN.

Every CSV has one convention (`csv_text`): a header of names, numbers round-trip exact (at most 17
significant digits), and the units in the JSON of the same name beside it, under "units":

    df, units = pd.read_csv("out/SoftRobot.csv"), json.load(open("out/SoftRobot.json"))["units"]
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import tempfile
from importlib.metadata import version
from pathlib import Path

import numpy as np

from smarobot.common.files import umask
from smarobot.cosim.simulate import units_of
from smarobot.models.errors import SmarobotError


class ResultsError(SmarobotError):
    """The output folder cannot take the results; the message names the path."""


def pyplot():
    """matplotlib for files only: the Agg backend, imported when a plot is drawn (not at start-up)."""
    import matplotlib                    # deferred: half a second; a run without a figure never loads it
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt      # deferred: as matplotlib
    return plt


def _why(e: OSError) -> str:
    return e.strerror or str(e)


def prepare_folder(path: str | Path) -> Path:
    """Create the output folder and prove it takes a file, before any simulation runs."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ResultsError(f"output folder {str(path)!r}: expected a folder, found a file or device")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".smarobot-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ResultsError(f"output folder {str(path)!r}: cannot write there ({_why(e)})") from None
    return path


class Batch:
    """Result files that appear together or not at all.

    write() puts each file under a temporary name (".NAME.XXXX.part", created exclusively, so
    never through a symlink) in its folder; commit() renames them all over their final names;
    leaving the `with` block by an exception (a full disk, Ctrl-C) deletes them instead.
    """
    def __init__(self):
        self.pending: list[tuple[str, Path]] = []

    def write(self, path: Path, write) -> Path:
        path = Path(path)
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
        except OSError as e:
            raise ResultsError(f"{path}: could not be written ({_why(e)}); nothing was left there") from None
        self.pending.append((tmp, path))
        try:
            os.fchmod(fd, 0o666 & ~umask())   # a result file's mode is the umask's, as open() would give
            with os.fdopen(fd, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
        except OSError as e:
            self.discard()
            raise ResultsError(f"{path}: could not be written ({_why(e)}); none of its result files were "
                               f"left there") from None
        return path

    def commit(self) -> list:
        """Rename every file into place, or none: a destination that is a directory is refused before
        anything moves; an existing file is first moved aside, and a rename that fails part-way puts
        back what was already moved (the earlier results, or nothing)."""
        for _, path in self.pending:
            if path.is_dir() and not path.is_symlink():
                self.discard()
                raise ResultsError(f"{path}: is a directory, where a result file goes; none of its result files "
                                   f"were written")
        done, saved = [], []                   # (path, its backup or None) in the order they moved
        path = None
        try:
            for tmp, path in self.pending:
                backup = None
                if os.path.lexists(path):
                    fd, backup = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent)
                    os.close(fd)
                    os.rename(path, backup)    # aside, over a name of our own: renamed back on failure
                saved.append((path, backup))
                os.replace(tmp, path)          # replaces a symlink itself, never the file it points to
                done.append(path)
        except OSError as e:
            for moved, backup in reversed(saved):
                try:
                    if moved in done:
                        os.unlink(moved)
                    if backup is not None:
                        os.rename(backup, moved)
                except OSError:
                    pass
            self.discard()
            raise ResultsError(f"{path}: could not be renamed into place ({_why(e)}); the results already "
                               f"renamed were rolled back, none of this batch was left there") from None
        for _, backup in saved:
            if backup is not None:
                _discard(backup)
        self.pending = []
        return done

    def discard(self):
        for tmp, _ in self.pending:
            _discard(tmp)
        self.pending = []

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if kind is None:
            self.commit()
        else:
            self.discard()


def atomic_write(path: Path, write, batch: Batch | None = None) -> Path:
    """Call write(file_object) on a temporary file beside `path`, renamed to `path` when complete
    (with a batch: when the batch commits)."""
    if batch is not None:
        return batch.write(path, write)
    with Batch() as single:
        return single.write(path, write)


def _discard(tmp):
    try:
        os.unlink(tmp)
    except OSError:
        pass


def csv_text(names: list, columns: list) -> bytes:
    """One CSV convention for every result: a header of names (quoted where a name needs it), then one
    row per sample, each number written with the fewest digits that read back as the same double
    (Python's repr: at most 17 significant digits, round-trip exact; "nan", "inf" as such). Units are
    not in the CSV (it stays loadable by fmpy, numpy and pandas as is) but in the JSON beside it, under
    "units"."""
    head = io.StringIO()
    csv.writer(head, lineterminator="\n").writerow(names)
    data = np.column_stack([np.asarray(c, dtype=float) for c in columns]) if columns else np.empty((0, 0))
    rows = "".join(",".join(map(repr, row)) + "\n" for row in data.tolist())
    return (head.getvalue() + rows).encode()


def write_csv(path: Path, names: list, columns: list, batch: Batch | None = None) -> Path:
    text = csv_text(names, columns)
    return atomic_write(path, lambda f: f.write(text), batch)


def strict(obj):
    """The JSON form of `obj`, non-finite numbers written as the strings "inf", "-inf", "nan"."""
    if isinstance(obj, dict):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [strict(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        obj = obj.item()
    if isinstance(obj, complex):
        return [strict(obj.real), strict(obj.imag)]
    if isinstance(obj, float) and not math.isfinite(obj):
        return "inf" if obj > 0 else ("-inf" if obj < 0 else "nan")
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: Path, obj, batch: Batch | None = None) -> Path:
    text = json.dumps(strict(obj), indent=2, allow_nan=False) + "\n"
    return atomic_write(path, lambda f: f.write(text.encode()), batch)


def save_figure(fig, path: Path, dpi: int = 110, batch: Batch | None = None) -> Path:
    return atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi), batch)


def versions() -> dict:
    return {p: version(p) for p in ("smarobot", "fmpy", "numpy", "scipy", "sympy")} | \
        {"python": platform.python_version()}


def run_files(sc) -> list:
    """The names of the files a scenario's run writes: a CSV and a JSON per controller, one PNG."""
    return [f"{sc.name}_{c}.{ext}" for c in sc.controllers for ext in ("csv", "json")] + [f"{sc.name}.png"]


def output_names(scenarios: list) -> None:
    """Refuse a run whose scenarios would write the same output file."""
    seen = {}
    for sc in scenarios:
        for name in run_files(sc):
            if name in seen:
                other = "" if seen[name] == sc.path else f" and {seen[name]}"
                raise ResultsError(f"{sc.path}{other} would both write {name}: run them into different folders "
                                   f"(-o) or rename one")
            seen[name] = sc.path


def write_runs(sc, runs: list, out_dir: Path, batch: Batch | None = None) -> list:
    """One CSV and one JSON sidecar per controller run of a scenario, all or none; returns the paths."""
    if batch is None:
        with Batch() as own:
            return write_runs(sc, runs, out_dir, own)
    paths = []
    for r in runs:
        csv_path = out_dir / f"{sc.name}_{r.controller}.csv"
        write_csv(csv_path, ["time", *r.result.signals], [r.result.time, *r.result.signals.values()], batch=batch)
        meta = {
            "scenario": str(sc.path), "scenario_sha256": sc.sha256,
            "title": sc.title, "controller": r.controller, "seed": sc.seed, "dt": sc.dt, "duration": sc.duration,
            "units": {"time": "s", **r.result.units},
            "metrics": {k: "never" if v == math.inf else v for k, v in r.metrics.items()},   # a settling that never comes
            "paper": {m.name: m.paper.get(r.controller) for m in sc.metrics},
            "fmu": {"path": str(r.fmu), "guid": r.guid}, "versions": versions(),
        }
        paths += [csv_path, write_json(csv_path.with_suffix(".json"), meta, batch)]
    return paths


def write_simulation(sim, out_dir: Path, stem: str, batch: Batch) -> dict:
    """`smarobot simulate`: the CSV (time, then one column per recorded variable) and its JSON: the
    units of every column and the settings that reproduce the run (stop time, step, rtol, start
    values, the inputs file with its SHA-256), the FMU's GUID, the versions."""
    units = units_of(sim.md)
    names = list(sim.result.dtype.names)
    csv_path = write_csv(out_dir / f"{stem}.csv", names, [sim.result[n] for n in names], batch=batch)
    meta = {"model": sim.md.modelName, "guid": sim.md.guid, "fmi_type": sim.interface,
            "start_time": 0.0, "stop_time": sim.stop_time, "step": sim.step, "rtol": sim.rtol,
            "start_values": sim.start_values, "inputs_file": sim.inputs_file,
            "units": {n: units.get(n, "") for n in names}, "versions": versions()}
    return {"csv": csv_path, "json": write_json(out_dir / f"{stem}.json", meta, batch), "units": units}
