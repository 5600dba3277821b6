"""Errors raised by rem2d-mj on bad input.

Every message is one line: ``<where>: <what is wrong>; <what is allowed>``. The command line
catches :class:`Rem2dError`, prints the message and exits with status 2; any other exception is a
bug and keeps its traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = [
    "BlueprintError",
    "ConfigError",
    "GenomeError",
    "OutputError",
    "Rem2dError",
    "RenderError",
    "StoreError",
    "suggest",
]


class Rem2dError(ValueError):
    """Base class of every error caused by user input."""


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
