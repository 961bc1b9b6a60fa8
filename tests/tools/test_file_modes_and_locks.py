"""Files the tools leave: modes from the umask wherever a temporary file is renamed into place, and
no `.lock` beside an exported FMU, with the lock still exclusive."""

import multiprocessing as mp
import os
import stat

import pytest

from smarobot.common.files import atomic_write, lock_path, locked
from smarobot.tools.cli import main


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664), (0o000, 0o666)])
def test_build_caches_take_their_mode_from_the_umask(umask, mode, tmp_path):
    old = os.umask(umask)
    try:
        with atomic_write(tmp_path / "cache.json", "w") as f:
            f.write("{}")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "cache.json").stat().st_mode) == mode


def test_an_exported_fmu_leaves_no_lock_in_its_folder(tmp_path):
    out = tmp_path / "o"
    assert main(["export", "FirstOrderLag", "-o", str(out / "lag.fmu")]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["lag.fmu"]


def test_the_lock_file_exists_only_while_held_and_a_stale_one_is_taken_over(tmp_path):
    target = tmp_path / "x.fmu"
    with locked(target):
        assert lock_path(target).is_file()
    assert not lock_path(target).exists()
    lock_path(target).write_text("")             # left by a process killed while holding it
    with locked(target):
        pass
    assert list(tmp_path.iterdir()) == []


def _count(target, counter, rounds):
    for _ in range(rounds):
        with locked(target):
            n = int(counter.read_text())
            counter.write_text(str(n + 1))        # a lost update if two held the lock at once


def test_removing_the_lock_on_release_keeps_it_exclusive(tmp_path):
    target, counter = tmp_path / "x.fmu", tmp_path / "count"
    counter.write_text("0")
    ctx = mp.get_context("fork")
    procs = [ctx.Process(target=_count, args=(target, counter, 300)) for _ in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
    assert [p.exitcode for p in procs] == [0] * 4
    assert int(counter.read_text()) == 4 * 300
    assert sorted(p.name for p in tmp_path.iterdir()) == ["count"]
