"""Input files: bounded reads of regular files, strict UTF-8, and JSON parsed with one-line errors.

Every file rem2d-mj reads (blueprint and genome files, run files, a run directory's own files)
goes through :func:`read_text`. It refuses anything that is not a regular file (a directory,
``/dev/zero``, a FIFO) before reading a byte, reads at most ``limit`` bytes and refuses text that
is not UTF-8 (UTF-16 included; a UTF-8 byte order mark is dropped). :func:`parse_json` turns every
way JSON can fail (bad syntax, nesting too deep for the parser, an integer of thousands of digits)
into one line (a document's head is then checked by :func:`rem2d_mj.errors.check_header`). Errors
are the caller's :class:`~rem2d_mj.errors.Rem2dError` subclass, so each file format reports as its
own kind.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

from rem2d_mj.errors import Rem2dError

__all__ = [
    "MAX_INPUT_BYTES",
    "MAX_INT_DIGITS",
    "MAX_RUN_FILE_BYTES",
    "decode",
    "load_json",
    "parse_json",
    "read_bytes",
    "read_text",
]

MAX_INPUT_BYTES = 1 << 20  # 1 MiB: a blueprint, genome or run file (a 64-module blueprint is ~30 KB)
MAX_RUN_FILE_BYTES = 1 << 28  # 256 MiB: a run directory's checkpoint or population file
MAX_INT_DIGITS = 40  # digits of a JSON integer: 128-bit random states fit (39), longer ones are refused
_READ_CHUNK = 1 << 20  # bytes per read
_UTF16_BOMS = (b"\xff\xfe", b"\xfe\xff")
_UTF8_BOM = b"\xef\xbb\xbf"


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a pipe"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def read_bytes(
    path: str | os.PathLike[str], *, error: type[Rem2dError], limit: int = MAX_INPUT_BYTES
) -> bytes:
    """The contents of the regular file ``path``, at most ``limit`` bytes.

    Raises:
        error: ``path`` cannot be opened, is not a regular file, or holds more than ``limit`` bytes.
    """
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer before it can be refused
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise error(f"cannot read ({exc.strerror})", at=(str(path),)) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise error(f"is {_kind(mode)}; give a regular file", at=(str(path),))
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(limit + 1 - size, _READ_CHUNK))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise error(f"cannot read ({exc.strerror})", at=(str(path),)) from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > limit:
        raise error(f"larger than the {limit:,} bytes this file may have", at=(str(path),))
    return data


def read_text(path: str | os.PathLike[str], *, error: type[Rem2dError], limit: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of the regular file ``path`` (at most ``limit`` bytes); see :func:`read_bytes`."""
    return decode(read_bytes(path, error=error, limit=limit), str(path), error=error)


def decode(data: bytes, where: str, *, error: type[Rem2dError]) -> str:
    """``data`` as UTF-8 text (a leading byte order mark dropped); UTF-16 and other bytes are refused."""
    if data.startswith(_UTF16_BOMS):
        raise error("is UTF-16 text; save it as UTF-8", at=(where,))
    try:
        return data.removeprefix(_UTF8_BOM).decode("utf-8")
    except UnicodeDecodeError as exc:
        problem = f"not UTF-8 text (byte {data[exc.start]:#04x} at offset {exc.start})"
        raise error(problem, at=(where,)) from None


class _LongInteger(ValueError):
    """A JSON integer with more than ``MAX_INT_DIGITS`` digits."""


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _LongInteger(
            f"an integer of {len(text.lstrip('-'))} digits; at most {MAX_INT_DIGITS} are allowed"
        )
    return int(text)


def parse_json(text: str, where: str, *, error: type[Rem2dError]) -> Any:
    """Parse JSON text; every failure is one line naming ``where``."""
    try:
        return json.loads(text, parse_int=_bounded_int)
    except json.JSONDecodeError as exc:
        raise error(f"not valid JSON ({exc.msg} at line {exc.lineno})", at=(where,)) from None
    except RecursionError:
        raise error("not valid JSON (nested too deeply)", at=(where,)) from None
    except ValueError as exc:  # _LongInteger, or Python's own limit on integer digits
        raise error(f"not valid JSON ({exc})", at=(where,)) from None


def load_json(path: str | os.PathLike[str], *, error: type[Rem2dError], limit: int = MAX_INPUT_BYTES) -> Any:
    """Read and parse the JSON file ``path`` (see :func:`read_text` and :func:`parse_json`)."""
    return parse_json(read_text(path, error=error, limit=limit), str(Path(path)), error=error)
