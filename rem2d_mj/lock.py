"""One writer per directory: an exclusive ``flock`` on ``DIR/.lock`` that dies with its process.

``evolve``, ``resume`` and ``sweep`` (and their Python functions) hold the lock of the directory
they write for as long as they run. The operating system releases a ``flock`` when the process
that took it ends, however it ends (``kill -9`` included), so a lock is never stale and nothing
needs cleaning up; the file stays, and holds the PID of its holder while it is held. A second
writer gets a one-line :class:`~rem2d_mj.errors.StoreError` naming the holder's PID, before it
changes anything. Locks are per open file, so two writers in one process exclude each other too.
POSIX only (``fcntl``).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from pathlib import Path
from types import TracebackType

from rem2d_mj.atomic import output_error
from rem2d_mj.errors import StoreError

__all__ = ["LOCK_FILE", "DirectoryLock", "check_unlocked", "in_use_error", "lock_holder"]

LOCK_FILE = ".lock"
PID_READ_TRIES = 20  # a new holder writes its PID just after it takes the lock: wait for it ...
PID_READ_WAIT_S = 0.01  # ... this long between tries


def _read_pid(fd: int) -> int | None:
    for _ in range(PID_READ_TRIES):
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        if text.isdigit():
            return int(text)
        time.sleep(PID_READ_WAIT_S)
    return None


def _try_lock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def in_use_error(directory: str | os.PathLike[str], pid: int | None) -> StoreError:
    """The one-line error for a directory whose lock ``pid`` holds (None: unknown)."""
    who = "another process" if pid is None else f"process {pid}"
    if pid == os.getpid():
        who += " (this one)"
    return StoreError(
        f"{directory}: in use by {who}, which is writing it (evolve, resume or sweep); "
        "wait for it to end or stop it, then try again"
    )


def lock_holder(directory: str | os.PathLike[str]) -> int | None:
    """Whether ``directory``'s lock is held: the holder's PID (0 if unknown), or None if it is free.

    Nothing is created.
    """
    try:
        fd = os.open(Path(directory) / LOCK_FILE, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        if _try_lock(fd):
            return None  # closing the descriptor below releases it again
        return _read_pid(fd) or 0
    finally:
        os.close(fd)


def check_unlocked(directory: str | os.PathLike[str]) -> None:
    """Raise the in-use :class:`StoreError` if a writer holds ``directory``'s lock (nothing is created)."""
    holder = lock_holder(directory)
    if holder is not None:
        raise in_use_error(directory, holder or None)


class DirectoryLock:
    """The exclusive writer's lock of a directory (a context manager: ``with DirectoryLock(d):``).

    Args:
        directory: the directory; :meth:`acquire` creates it (and its parents) if needed.
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.directory = Path(directory)
        self._fd: int | None = None

    @property
    def is_held(self) -> bool:
        """Whether this object holds the lock."""
        return self._fd is not None

    def acquire(self) -> None:
        """Take the lock.

        Raises:
            StoreError: another writer holds it (the message names its PID).
            OutputError: the directory or its lock file cannot be made.
        """
        if self._fd is not None:
            raise RuntimeError(f"{self.directory}: lock already held by this object")
        path = self.directory / LOCK_FILE
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise output_error(path, exc) from None
        if not _try_lock(fd):
            pid = _read_pid(fd)
            os.close(fd)
            raise in_use_error(self.directory, pid)
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        except OSError as exc:
            os.close(fd)
            raise output_error(path, exc) from None
        self._fd = fd

    def release(self) -> None:
        """Give the lock up (a no-op when not held)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):  # a full or read-only disk must not keep the lock
            os.ftruncate(fd, 0)
        os.close(fd)

    def __enter__(self) -> DirectoryLock:
        self.acquire()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.release()
