"""Build products shared by processes: one rebuild under a lock, atomic cache files."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from smarobot.cosim import cache

TINY = """
title = "tiny"
duration = 1.0
dt = 0.05
controllers = ["tde"]
[reference]
kind = "step"
at = 0.5
value = 20.0
[[metrics]]
kind = "rms_error"
window = [0, 1]
"""


@pytest.mark.slow
def test_runs_started_together_on_a_cold_build_folder_all_succeed(tmp_path):
    """Three `smarobot run` processes, no build/: one builds the plant FMU, all three run."""
    (tmp_path / "tiny.toml").write_text(TINY)
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    procs = [subprocess.Popen([sys.executable, "-m", "smarobot.tools.cli", "run", "tiny.toml", "--quiet",
                               "-o", f"out{k}"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for k in range(3)]
    results = [(p.wait(timeout=600), *p.communicate()) for p in procs]
    for code, out, err in results:
        assert code == 0, err
    rows = [(tmp_path / f"out{k}" / "tiny_tde.csv").read_text() for k in range(3)]
    assert rows[0] == rows[1] == rows[2] and len(rows[0].splitlines()) == 22     # header + 21 samples
    build = sorted(p.name for p in (tmp_path / "build").iterdir())
    assert "SoftRobot.fmu" in build and not [n for n in build if n.endswith(".part")], build
    cals = list((tmp_path / "build" / "calibration").glob("*.json"))
    assert len(cals) == 1 and set(json.loads(cals[0].read_text())) == set(cache.EQ14)


def test_write_atomic_leaves_no_temporary_file(tmp_path):
    target = tmp_path / "c.json"
    cache.write_atomic(target, b"{}")
    cache.write_atomic(target, b'{"a": 1}')
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["c.json"]


def test_a_damaged_cache_file_is_recomputed_not_fatal(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text('{"n1": 1')                         # cut mid-write by an older version
    assert cache._read_cache(bad, cache.EQ14) is None
    bad.write_text('{"n1": 1}')                        # lacks keys
    assert cache._read_cache(bad, cache.EQ14) is None
    bad.write_text(json.dumps({k: 1.0 for k in cache.EQ14}))
    assert cache._read_cache(bad, cache.EQ14) == {k: 1.0 for k in cache.EQ14}


def test_lock_is_exclusive_between_processes(tmp_path):
    """A second process cannot take the lock while this one holds it (flock, non-blocking probe)."""
    target = tmp_path / "m.fmu"
    probe = ("import fcntl, os, sys\nfd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\n"
             "try:\n    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)\n    print('free')\n"
             "except BlockingIOError:\n    print('held')\n")
    with cache.locked(target):
        held = subprocess.run([sys.executable, "-c", probe, str(target) + ".lock"], capture_output=True, text=True)
    free = subprocess.run([sys.executable, "-c", probe, str(target) + ".lock"], capture_output=True, text=True)
    assert (held.stdout.strip(), free.stdout.strip()) == ("held", "free")
