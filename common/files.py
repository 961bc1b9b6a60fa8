"""Files that several processes write (FMUs, result caches): a lock, atomic replacement, and the
sweep of what a killed process left. Standard library only, so that a command which only reads
FMUs (`smarobot simulate`) does not pay for the exporter's imports (sympy).

    with locked(cache):                        # one writer at a time (flock on <cache>.lock)
        if not cache.exists():
            with atomic_write(cache, "w") as f:    # a per-process temporary name, then os.replace
                f.write(text)
"""

from __future__ import annotations

import contextlib
import fcntl
import glob
import os
import secrets
import shutil
import threading
from pathlib import Path

_held = threading.local()   # lock files this thread holds: path -> depth


def lock_path(path: str | os.PathLike) -> Path:
    """The lock file of `path`: `<path>.lock` beside it, present only while someone holds or awaits it."""
    return Path(str(path) + ".lock").resolve()


@contextlib.contextmanager
def locked(path: str | os.PathLike):
    """Hold an exclusive lock for `path` across processes and threads: fcntl.flock on `<path>.lock`.
    Re-entrant within one thread, so a caller may hold the lock around a check-then-build that locks
    again inside. Blocks until free.

    The lock file is removed when released, so no empty `.lock` stays beside an exported FMU (an
    `-o` folder is the user's). Removing a lock file is safe only because of the check after flock:
    a process that waited on a file its holder has since unlinked finds that the name no longer
    leads to the file it locked, and starts again on the current one; only the holder unlinks, and
    only the file it holds. (A lock kept elsewhere, under a cache or temporary folder keyed by the
    path, would need the same name for every process, user and mount, which a path does not give.)
    A process killed while holding leaves the file; the next holder removes it."""
    lock = lock_path(path)
    depth = getattr(_held, "paths", None)
    if depth is None:
        depth = _held.paths = {}
    if depth.get(lock):
        depth[lock] += 1
        try:
            yield
        finally:
            depth[lock] -= 1
        return
    lock.parent.mkdir(parents=True, exist_ok=True)
    fd = _acquire(lock)
    depth[lock] = 1
    try:
        yield
    finally:
        del depth[lock]
        with contextlib.suppress(OSError):
            os.unlink(lock)                  # while still holding it: see above
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def _acquire(lock: Path) -> int:
    """An open descriptor holding flock on the file that `lock` names now (not an unlinked one)."""
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            try:
                current = os.stat(lock)
            except FileNotFoundError:
                current = None
            mine = os.fstat(fd)
            if current is not None and (current.st_dev, current.st_ino) == (mine.st_dev, mine.st_ino):
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)                         # its holder removed it on release: lock the current one


@contextlib.contextmanager
def replace_atomically(path: str | os.PathLike):
    """Yield a fresh per-process temporary path in path's folder; when the block succeeds,
    rename it over `path` with os.replace (atomic on POSIX: readers see the old file or the
    new one); when it fails, remove it. The temporary file is created empty (mode 0666 less
    the umask, as an ordinary file) so that its name cannot be taken by another writer."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **open_args):
    """Open a file for writing under a temporary name (see replace_atomically) and put it in
    place as `path` only when the block completes: a failed or interrupted write (a full
    disk included) leaves any previous file untouched and no part-file behind."""
    if not mode.startswith(("w", "x")):
        raise ValueError(f"atomic_write: mode must be 'w' or 'wb', got {mode!r}")
    with replace_atomically(path) as tmp:
        with open(tmp, mode.replace("x", "w"), **open_args) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())


def remove_stale(folder: Path, prefix: str, sep: str = "-") -> list:
    """Remove the folders `prefix<pid><sep>*` in `folder` (with sep ".", the files: replace_atomically's
    temporaries) whose process is gone (killed with SIGKILL, it could not remove them itself); those of
    living processes, and other users', are left alone."""
    removed = []
    try:
        entries = list(Path(folder).glob(f"{glob.escape(prefix)}*{sep}*"))
    except OSError:
        return removed
    for entry in entries:
        pid = entry.name[len(prefix):].partition(sep)[0]
        if not pid.isdigit() or int(pid) == os.getpid() or _alive(int(pid)):
            continue
        try:
            if entry.is_symlink() or entry.lstat().st_uid != os.getuid():
                continue
            if sep == "-" and entry.is_dir():
                shutil.rmtree(entry, ignore_errors=True)
            elif sep == "." and entry.is_file() and entry.name.endswith(".tmp"):
                entry.unlink()
            else:
                continue
            removed.append(entry)
        except OSError:
            pass
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):   # another user's process, or no such number
        return True
    return True


def umask() -> int:
    """The process's umask, read without changing it where Linux says it (/proc), else set and restored."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
