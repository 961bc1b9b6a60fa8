"""No half-written results: the output folder is checked before anything runs, a failed
write leaves nothing that looks like a result, names cannot collide, symlinks are not
followed, JSON is strict."""

import contextlib
import json
import subprocess
from pathlib import Path

import pytest

from smarobot.cosim.results import Batch, ResultsError
from smarobot.tools.cli import main

ROOT = Path(__file__).resolve().parents[2]
TINY = """title = "tiny"
duration = 1.0
dt = 0.05
controllers = ["tde"]
[reference]
kind = "step"
at = 0.5
value = 20.0
[[metrics]]
kind = "settling_time"
window = [0.5, 1]
tolerance = 0.01
"""
RESULTS = (".csv", ".json", ".png")


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def jobs(fmu, scenario, out):
    return {"simulate": ["simulate", str(fmu), "-o", out, "--stop-time", "10", "--step", "1"],
            "run": ["run", str(scenario), "-o", out, "--quiet"],
            "figure": ["figure", "stiffness", "-o", out],
            "analyse": ["analyse", str(scenario), "-o", out]}


@pytest.mark.parametrize("job", ["simulate", "run", "figure", "analyse"])
@pytest.mark.parametrize("where, message", [
    ("FILE", "expected a folder, found a file or device"),
    ("/dev/null", "expected a folder, found a file or device"),
    ("/dev/full/x", "cannot write there (Not a directory)"),
    ("/proc/smarobot-x", "cannot write there"),
    ("/sys/smarobot-x", "cannot write there"),
])
def test_an_output_folder_that_cannot_take_files_is_one_line_before_the_run(job, where, message, tmp_path, tiny,
                                                                           fmu_path, capsys):
    if where == "FILE":
        where = str(tmp_path / "taken")
        Path(where).write_text("a file")
    code = main(jobs(fmu_path("Thermostat"), tiny, where)[job])
    err = capsys.readouterr().err
    assert code == 1 and len(err.splitlines()) == 1, err
    assert err.startswith(f"smarobot: error: output folder {where!r}: {message}"), err


@contextlib.contextmanager
def _tmpfs(path, size):
    """A tiny file system at `path` (needs root; skipped where mount is not allowed)."""
    path.mkdir()
    try:
        p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    except OSError as e:
        pytest.skip(f"cannot mount a tmpfs here: {e}")
    if p.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=True)


@pytest.mark.parametrize("job", ["simulate", "run"])
def test_a_full_disk_leaves_no_result(job, tmp_path, tiny, fmu_path, capsys):
    full = tmp_path / "full"
    with _tmpfs(full, "16k"):
        code = main(jobs(fmu_path("Thermostat"), tiny, str(full))[job])
        err = capsys.readouterr().err
        left = sorted(p.name for p in full.iterdir())
    assert code == 1 and len(err.splitlines()) == 1, err
    assert "No space left on device" in err and "none of its result files were left there" in err, err
    assert left == [], left                     # no CSV, JSON, PNG, nor a temporary file


def test_a_batch_interrupted_leaves_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with Batch() as b:
            b.write(tmp_path / "a.csv", lambda f: f.write(b"1,2\n"))
            b.write(tmp_path / "a.json", lambda f: f.write(b"{}"))
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    with Batch() as b:
        b.write(tmp_path / "a.csv", lambda f: f.write(b"1,2\n"))
        assert list(tmp_path.iterdir())[0].name.startswith(".a.csv.")     # hidden until committed
    assert [p.name for p in tmp_path.iterdir()] == ["a.csv"]


def test_two_scenarios_with_the_same_name_are_refused(tmp_path, tiny, capsys):
    other = tmp_path / "b" / "tiny.toml"
    other.parent.mkdir()
    other.write_text(TINY)
    assert main(["run", str(tiny), str(other), "-o", str(tmp_path / "out"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err == f"smarobot: error: {other} and {tiny} would both write tiny_tde.csv: run them into different " \
                  f"folders (-o) or rename one\n"
    assert not (tmp_path / "out").exists()


def test_a_symlink_in_the_output_folder_is_replaced_not_followed(tmp_path, fmu_path):
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "precious.txt"
    target.write_text("keep me")
    (out / "Thermostat.csv").symlink_to(target)
    assert main(["simulate", str(fmu_path("Thermostat")), "-o", str(out), "--stop-time", "5", "--step", "1"]) == 0
    assert target.read_text() == "keep me"
    csv = out / "Thermostat.csv"
    assert not csv.is_symlink() and csv.read_text().startswith("time,T,P_heat")


def _strict(text):
    def reject(constant):
        raise ValueError(f"not strict JSON: {constant}")
    return json.loads(text, parse_constant=reject)


def test_run_results_are_strict_json_with_never(tiny, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(tiny), "-o", str(out), "--quiet"]) == 0
    meta = _strict((out / "tiny_tde.json").read_text())
    # 1 cm band, 0.5 s after a 20 mm step: never, on the true position and on the reading
    assert meta["metrics"] == {"settling_time 0.5-1 s": "never", "settling_time 0.5-1 s (x_meas)": "never"}
    assert meta["scenario_sha256"] and meta["duration"] == 1.0
    assert sorted(p.name for p in out.iterdir()) == ["tiny.png", "tiny_tde.csv", "tiny_tde.json"]
    assert "never" in capsys.readouterr().out


def test_strict_writes_non_finite_numbers_as_strings(tmp_path):
    from smarobot.cosim.results import write_json
    write_json(tmp_path / "x.json", {"a": float("inf"), "b": [float("nan"), -float("inf")], "c": 1.5})
    assert _strict((tmp_path / "x.json").read_text()) == {"a": "inf", "b": ["nan", "-inf"], "c": 1.5}


def test_a_write_error_is_a_results_error(tmp_path):
    with pytest.raises(ResultsError, match="could not be written"):
        with Batch() as b:
            b.write(tmp_path / "missing-folder" / "a.csv", lambda f: f.write(b""))


def test_simulate_checks_its_size_before_allocating(fmu_path, tmp_path, capsys):
    assert main(["simulate", str(fmu_path("Thermostat")), "-o", str(tmp_path), "--stop-time", "1e9",
                 "--step", "1e-3"]) == 1
    err = capsys.readouterr().err
    assert err == "smarobot: error: Thermostat.fmu: --stop-time / --step = 1e+12 output points, at most 1e+07\n"
    assert list(tmp_path.iterdir()) == []


# --- all or nothing also when a later rename fails; modes from the umask -------------------------------------------
@pytest.mark.parametrize("blocked", ["tiny_tde.json", "tiny.png", "tiny_tde.csv"])
def test_a_directory_named_like_a_result_leaves_no_result(blocked, tmp_path, tiny, capsys):
    out = tmp_path / "out"
    (out / blocked).mkdir(parents=True)
    assert main(["run", str(tiny), "-o", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and f"{blocked}: is a directory, where a result file goes" in err, err
    assert sorted(p.name for p in out.iterdir()) == [blocked]          # no CSV, JSON nor PNG beside it


@pytest.mark.parametrize("fail_at", [0, 1, 2])
def test_a_rename_that_fails_part_way_rolls_back(fail_at, tmp_path, monkeypatch):
    import os

    import smarobot.cosim.results as results

    for name in ("a.csv", "a.json"):                     # an earlier result, which must survive
        (tmp_path / name).write_text(f"old {name}")
    real, calls = os.replace, []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == fail_at + 1:
            raise OSError(13, "Permission denied")
        return real(src, dst)
    monkeypatch.setattr(results.os, "replace", flaky)
    with pytest.raises(ResultsError, match="could not be renamed into place .*rolled back"):
        with Batch() as b:
            for name in ("a.csv", "a.json", "a.png"):
                b.write(tmp_path / name, lambda f, n=name: f.write(f"new {n}".encode()))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "a.json"]     # no .part, no .old
    assert (tmp_path / "a.csv").read_text() == "old a.csv" and (tmp_path / "a.json").read_text() == "old a.json"


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664), (0o000, 0o666)])
def test_result_files_take_their_mode_from_the_umask(umask, mode, tmp_path):
    import os
    import stat

    old = os.umask(umask)
    try:
        with Batch() as b:
            b.write(tmp_path / "r.csv", lambda f: f.write(b"1\n"))
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "r.csv").stat().st_mode) == mode
