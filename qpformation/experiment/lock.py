"""The output folder's lock: an exclusive flock held for a whole comparison."""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: locks by process id alone
    fcntl = None  # type: ignore[assignment]

from ..errors import OutputFolderError

__all__ = ["LOCK"]


#: The file a running ``compare`` holds in its folder (an ``flock``; its process id inside).
LOCK = ".compare.lock"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _lock_holder(out: Path) -> int | None:
    """The process id of the living ``compare`` holding ``out``'s lock (0: unknown), or None.

    The holder keeps an exclusive ``flock`` on the lock file for as long as it runs;
    the system drops it when the process ends, however it ends, so a lock file left
    by a killed process is not held. Where ``flock`` does not exist, a lock is held
    if the process id it holds is alive. Reads only.
    """
    try:
        fd = os.open(out / LOCK, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            pid = int(os.read(fd, 32).decode(errors="replace").strip() or "0")
        except ValueError:
            pid = 0
        except OSError:        # not a file (a folder of that name): no lock, and foreign
            return None
        if fcntl is None:  # pragma: no cover - systems without flock
            return pid if pid and pid != os.getpid() and _pid_alive(pid) else None
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            for _ in range(100):     # held, its id not written yet: the holder writes it
                if pid:              # right after taking the lock
                    break
                time.sleep(0.01)
                try:
                    pid = int(os.pread(fd, 32, 0).decode(errors="replace").strip() or "0")
                except ValueError:
                    pid = 0
            return pid
        return None
    finally:
        os.close(fd)


def check_lock(out: Path) -> None:
    """Refuse a folder another living ``compare`` is writing (a stale lock is ignored)."""
    pid = _lock_holder(out)
    if pid is not None:
        raise OutputFolderError(f"{out}: another compare (process {pid or '?'}) is writing "
                                "this folder; wait for it to finish, or give another --out")


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold ``out``'s lock for the duration: an exclusive ``flock`` on ``out/.compare.lock``.

    A lock file nobody holds (left by a killed process) is taken over. The file holds
    this process's id, for the messages of the others; it is removed on the way out
    where the folder still allows it (a lock file left behind is held by no one).

    Raises
    ------
    OutputFolderError
        Another living ``compare`` holds it.
    """
    lock = out / LOCK
    if fcntl is None:  # pragma: no cover - systems without flock: a file made exclusively
        check_lock(out)
        lock.unlink(missing_ok=True)
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    else:
        for _ in range(10):
            fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                check_lock(out)  # names the holder (it raises while the holder lives)
                continue
            try:
                same = os.stat(lock).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:                     # not a file its last holder removed meanwhile
                break
            os.close(fd)
        else:
            raise OutputFolderError(f"{out}: cannot take the folder's lock {lock}; another "
                                    "compare is starting or ending there: try again")
    _held.add(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        yield
    finally:
        _held.discard(fd)
        with contextlib.suppress(OSError):   # a folder made read-only or removed meanwhile:
            lock.unlink(missing_ok=True)     # the lock file stays, held by no one (stale)
        os.close(fd)


#: File descriptors of the locks this process holds.
_held: set[int] = set()


def drop_inherited_locks() -> None:
    """In a forked child (a worker process): close the copies of the parent's lock files.

    A lock is then held by the ``compare`` process alone, and a killed ``compare``
    leaves its folder free even while its workers finish.
    """
    for fd in list(_held):
        with contextlib.suppress(OSError):
            os.close(fd)
    _held.clear()
