"""Several processes building the same FMU at once into a cold folder all succeed
(issue 8 item 5), and the file helpers behind it keep their promises."""

import fcntl
import multiprocessing as mp
import os

import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from smarobot.common.files import atomic_write, locked
from smarobot.fmu.build import build_fmu
from smarobot.models.examples import FirstOrderLag

N_PROCESSES = 4


def _build(path, barrier, results):
    try:
        barrier.wait(timeout=60)
        build_fmu(FirstOrderLag(), path)
        results.put((os.getpid(), "ok"))
    except BaseException as e:   # report, so the parent can name the failure
        results.put((os.getpid(), f"{type(e).__name__}: {e}"))


def test_parallel_builds_into_a_cold_folder_all_succeed(tmp_path):
    ctx = mp.get_context("fork")     # the children share the parent's imports: no re-import per process
    path = tmp_path / "cold" / "build" / "FirstOrderLag.fmu"
    barrier, results = ctx.Barrier(N_PROCESSES), ctx.Queue()
    procs = [ctx.Process(target=_build, args=(path, barrier, results)) for _ in range(N_PROCESSES)]
    for p in procs:
        p.start()
    outcomes = [results.get(timeout=300) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    assert [o for _, o in outcomes] == ["ok"] * N_PROCESSES, outcomes
    assert all(p.exitcode == 0 for p in procs)
    assert sorted(f.name for f in path.parent.iterdir()) == ["FirstOrderLag.fmu"]      # no lock left behind
    assert validate_fmu(str(path)) == []
    res = simulate_fmu(str(path), stop_time=1.0, output_interval=0.5, start_values={"u": 1.0})
    assert res["y"][-1] == pytest.approx(2.0 * (1 - 2.718281828459045 ** -2), rel=1e-5)


def test_atomic_write_keeps_the_old_file_when_the_write_fails(tmp_path):
    target = tmp_path / "cache.json"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_write(target, "w") as f:
            f.write("half of the new")
            raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["cache.json"]
    with atomic_write(target, "w") as f:
        f.write("new")
    assert target.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["cache.json"]


def _try_lock(lockfile, results):
    fd = os.open(lockfile, os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        results.put("acquired")
    except BlockingIOError:
        results.put("blocked")
    finally:
        os.close(fd)


def test_locked_excludes_other_processes_and_is_reentrant(tmp_path):
    ctx = mp.get_context("fork")
    target = tmp_path / "x.fmu"
    results = ctx.Queue()
    with locked(target):
        with locked(target):          # the same thread again: no deadlock
            pass
        p = ctx.Process(target=_try_lock, args=(str(target) + ".lock", results))
        p.start()
        p.join(timeout=60)
        assert results.get(timeout=10) == "blocked"
    p = ctx.Process(target=_try_lock, args=(str(target) + ".lock", results))
    p.start()
    p.join(timeout=60)
    assert results.get(timeout=10) == "acquired"
