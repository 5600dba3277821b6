"""Errors raised by rem2d-mj on bad input.

Every message is one line: ``<where>: <what is wrong>; <what is allowed>``. The command line
catches :class:`Rem2dError`, prints the message and exits with status 2; any other exception is a
bug and keeps its traceback.

An error found in a document (a blueprint, a genome, a run file) carries where it was found as
data: ``at``, a path of keys and list indices below a root name (``("blueprint", "nodes", 1,
"module", "width")``), and ``problem``, the rest of the line. The message renders them
(``blueprint.nodes[1].module.width: 1.4 is outside [0.5, 1]``). A reader that parses a part of
its own document with another's reader moves the error to its own place with :meth:`Rem2dError.moved`
instead of rewriting the other's message. :func:`check_header` is the one check of a versioned
document's head (its name and integer version), which every reader of one uses.
"""

from __future__ import annotations

import difflib
from collections.abc import Collection, Iterable, Mapping, Sequence
from typing import Any, TypeVar

__all__ = [
    "BlueprintError",
    "ConfigError",
    "GenomeError",
    "Key",
    "OutputError",
    "Rem2dError",
    "RenderError",
    "StoreError",
    "check_header",
    "render_location",
    "suggest",
]

Key = str | int  # a step of a location: an object's key or a list's index
E = TypeVar("E", bound="Rem2dError")


def render_location(at: Sequence[Key]) -> str:
    """``("blueprint", "nodes", 1, "width")`` as ``blueprint.nodes[1].width`` (the root as it is)."""
    if not at:
        return ""
    text = str(at[0])
    for key in at[1:]:
        text += f"[{key}]" if isinstance(key, int) else f".{key}"
    return text


class Rem2dError(ValueError):
    """Base class of every error caused by user input.

    Args:
        problem: what is wrong (and what is allowed); with no ``at``, the whole message.
        at: where: a root name, then the keys and indices below it (see the module docstring).
    """

    def __init__(self, problem: str, *, at: Sequence[Key] = ()) -> None:
        self.at: tuple[Key, ...] = tuple(at)
        self.problem = problem
        super().__init__(f"{render_location(self.at)}: {problem}" if self.at else problem)

    def moved(self, error: type[E], at: Sequence[Key]) -> E:
        """The same problem as an ``error`` found at ``at`` (build ``at`` from :attr:`at`)."""
        return error(self.problem, at=at)


class BlueprintError(Rem2dError):
    """A blueprint (tree or JSON file) is malformed or breaks a limit."""


class GenomeError(Rem2dError):
    """A genome file or genome value is malformed."""


class ConfigError(Rem2dError):
    """A configuration file, key or value is invalid."""


class StoreError(Rem2dError):
    """A run directory is missing, incomplete or would be overwritten."""


class OutputError(Rem2dError):
    """An output file or folder cannot be written: a full disk, a read-only or missing location."""


class RenderError(Rem2dError):
    """Off-screen rendering is unavailable (no GL) or a video cannot be written."""


def suggest(name: str, choices: Iterable[str]) -> str:
    """Return ``"; did you mean 'x'?"`` for the closest choice, or ``""`` if none is close."""
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def check_header(
    where: str,
    data: Any,
    *,
    fmt: str | None,
    version: int | Collection[int],
    error: type[Rem2dError],
    key: str = "format",
) -> int:
    """Check a versioned document's head: a JSON object, its name and its integer version.

    Every reader of a versioned document checks its head here: files name their format in
    ``format`` (``"rem2d-mj/blueprint"``), an encoding's genome names its encoding in ``encoding``.

    Args:
        where: the document's name in messages (a file's path, ``"blueprint"``, ``"cppn"``).
        data: the parsed document.
        fmt: the name ``data[key]`` must hold; ``None`` leaves it to the caller.
        version: the version this reads, or the versions it reads.
        error: the error to raise (each document reports as its own kind).
        key: the key that holds the document's name.

    Returns:
        The document's version.

    Raises:
        error: ``data`` is not an object, or its name or version is not one this reads (``true``
            and ``1.0`` are not version 1).
    """
    if not isinstance(data, Mapping):
        raise error("expected a JSON object", at=(where,))
    got = data.get(key)
    if fmt is not None and got != fmt:
        raise error(f"expected {fmt!r}, got {got!r}", at=(where, key))
    versions = (version,) if isinstance(version, int) else tuple(version)
    number = data.get("version")
    if type(number) is not int or number not in versions:
        reads = " and ".join(map(str, versions))
        raise error(f"unsupported version {number!r}; this reads {reads}", at=(where, "version"))
    return number
