"""Helpers shared by the encodings' tests: the JSON round trip and edits of a genome's JSON form."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from rem2d_mj.encodings import Encoding

DELETE = object()  # as an edit's value: delete the key or item instead of setting it


def roundtrip(encoding: Encoding, genome: Any) -> Any:
    """``genome`` written to JSON text and read back."""
    return encoding.from_json(json.loads(json.dumps(encoding.to_json(genome))))


def edit(data: Any, path: tuple[Any, ...], value: Any) -> None:
    """Set ``data[path[0]][path[1]]...`` to ``value`` (append it one past a list's end), or delete it."""
    target = data
    for key in path[:-1]:
        target = target[key]
    if value is DELETE:
        del target[path[-1]]
    elif isinstance(target, list) and path[-1] == len(target):
        target.append(value)
    else:
        target[path[-1]] = value


def setter(path: tuple[Any, ...], value: Any) -> Callable[[Any], None]:
    """An edit that sets the item at ``path`` to ``value``."""
    return lambda data: edit(data, path, value)


def deleter(path: tuple[Any, ...]) -> Callable[[Any], None]:
    """An edit that deletes the item at ``path``."""
    return lambda data: edit(data, path, DELETE)
