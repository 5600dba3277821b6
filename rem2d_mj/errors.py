"""Errors raised by rem2d-mj on bad input.

Every message is one line: ``<where>: <what is wrong>; <what is allowed>``. The command line
catches :class:`Rem2dError`, prints the message and exits with status 2; any other exception is a
bug and keeps its traceback.

An error found in a document (a blueprint, a genome, a run file) carries where it was found as
data: ``at``, a path of keys and list indices below a root name (``("blueprint", "nodes", 1,
"module", "width")``), and ``problem``, the rest of the line. The message renders them
(``blueprint.nodes[1].module.width: 1.4 is outside [0.5, 1]``). A reader that parses a part of
its own document with another's reader moves the error to its own place with :meth:`Rem2dError.moved`
instead of rewriting the other's message.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from typing import TypeVar

__all__ = [
    "BlueprintError",
    "ConfigError",
    "GenomeError",
    "Key",
    "OutputError",
    "Rem2dError",
    "RenderError",
    "StoreError",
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
