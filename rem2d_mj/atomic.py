"""Atomic file writes: a temporary file in the target folder, fsync, then ``os.replace``.

A reader (or a resumed run) sees either the old file or the complete new one, never a
half-written file, even if the process is killed mid-write. The temporary file is hidden and
named ``.NAME.XXXXXXXX.tmp``, so no glob for the real files (``*.gz``, ``gen_*.jsonl.gz``) matches
it; one left behind by ``kill -9`` is removed by :func:`remove_temporaries`, which the next writer
of a run directory calls. Every failure to write (a full disk, a read-only or missing location)
is a one-line :class:`~rem2d_mj.errors.OutputError`; :func:`check_writable` finds most of them
before any work is done.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rem2d_mj.errors import OutputError

__all__ = [
    "atomic_path",
    "check_writable",
    "is_temporary",
    "output_error",
    "remove_temporaries",
    "write_json_atomic",
    "write_text_atomic",
]

# .NAME.XXXXXXXX.tmp, or .NAME.XXXXXXXX.tmp.SUFFIX for writers that need the real suffix (the
# random part is tempfile's: 8 characters of [a-z0-9_])
_TEMPORARY = re.compile(r"\..+\.[a-z0-9_]{8}\.tmp(\.[A-Za-z0-9]+)?")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def output_error(path: str | os.PathLike[str], exc: OSError) -> OutputError:
    """The one-line :class:`OutputError` for an ``OSError`` raised while writing ``path``."""
    return OutputError(f"{path}: cannot write ({exc.strerror or type(exc).__name__})")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, keep_suffix: bool = False) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it replaces ``path``, else it is removed.

    Args:
        path: the file to write.
        keep_suffix: end the temporary name with ``path``'s suffix too, for writers that choose
            the format by the name (ffmpeg).

    Raises:
        OutputError: the folder cannot be made, or writing or replacing the file fails.
    """
    path = Path(path)
    suffix = ".tmp" + (path.suffix if keep_suffix else "")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    except OSError as exc:
        raise output_error(path, exc) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    except OSError as exc:
        raise output_error(path, exc) from None
    finally:
        tmp_path.unlink(missing_ok=True)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json_atomic(path: str | os.PathLike[str], data: Any, *, indent: int | None = 1) -> None:
    """Write ``data`` as JSON to ``path`` atomically, indented by ``indent`` (``None``: on one line,
    which the standard library's C encoder writes several times faster)."""
    write_text_atomic(path, json.dumps(data, indent=indent) + "\n")


def is_temporary(name: str) -> bool:
    """Whether ``name`` is that of an atomic write's temporary file."""
    return _TEMPORARY.fullmatch(name) is not None


def remove_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporary files that interrupted atomic writes left in ``folder``; return them.

    Only the one writer of ``folder`` may call this (another writer's file in progress would go).
    """
    removed = []
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        for entry in os.scandir(folder):
            if is_temporary(entry.name) and entry.is_file(follow_symlinks=False):
                Path(entry.path).unlink(missing_ok=True)
                removed.append(Path(entry.path))
    return removed


def _nearest_existing(path: Path) -> Path:
    path = Path(os.path.abspath(path))
    while not os.path.lexists(path):
        path = path.parent
    return path


def check_writable(path: str | os.PathLike[str], *, folder: bool = False) -> None:
    """Raise :class:`OutputError` unless a file (or, with ``folder``, a folder) can be made at ``path``.

    Nothing is left behind: the check writes and deletes a probe file in the nearest folder that
    exists. A full disk is found only when the run writes.
    """
    path = Path(path)
    if os.path.lexists(path):
        if folder and not path.is_dir():
            raise OutputError(f"{path}: exists and is not a directory")
        if not folder and path.is_dir():
            raise OutputError(f"{path}: is a directory; give a file name")
        if not folder and not path.is_file():
            raise OutputError(f"{path}: exists and is not a regular file")
    base = path if folder and path.is_dir() else _nearest_existing(path.parent)
    if not base.is_dir():
        raise OutputError(f"{path}: {base} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(prefix=".rem2d-mj-probe.", dir=base)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write in {base} ({exc.strerror or type(exc).__name__})") from None
