"""The JSON form of the encodings' genomes: the one reader every encoding parses its genome with.

A genome's JSON is an object whose ``encoding`` names the encoding and whose integer ``version``
is one the encoding reads (:func:`check_genome_head`, through the document check of
:func:`rem2d_mj.inputs.check_header`); every encoding carries its 8 (the L-System's split symbols:
more) template modules, read by :func:`templates_from_json`. The helpers below parse one field
each and raise a :class:`~rem2d_mj.GenomeError` at the field's location (``where`` is the location
rendered so far, e.g. ``"cppn.network.nodes[3]"``); the module and controller of a template are
parsed by the blueprint's own readers at the template's location, so a message names the field
the same way in a blueprint and in a genome.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from typing import Any

from rem2d_mj.blueprint import check_parts, controller_from_json, module_from_json
from rem2d_mj.encodings.templates import N_TEMPLATES, Template, check_offset, template_kind
from rem2d_mj.errors import GenomeError, check_header, suggest

__all__ = [
    "check_genome_head",
    "expect_list",
    "expect_mapping",
    "parse_bool",
    "parse_choice",
    "parse_int",
    "parse_number",
    "shape",
    "template_from_json",
    "templates_from_json",
    "templates_to_json",
]

TEMPLATE_KEYS = frozenset({"module", "controller"})


def check_genome_head(name: str, data: Any, version: int, allowed: Collection[str]) -> Mapping[str, Any]:
    """``data`` as the JSON object of a genome of encoding ``name`` at ``version``.

    Raises:
        GenomeError: not an object, an unknown key, another encoding's genome or another version.
    """
    check_header(name, data, fmt=name, key="encoding", version=version, error=GenomeError)
    return expect_mapping(name, data, allowed)


def shape(value: Any) -> str:
    """What a JSON value is, for a message: ``nothing``, ``a list of 3``, ``a dict``."""
    if value is None:
        return "nothing"
    return f"a list of {len(value)}" if isinstance(value, list) else f"a {type(value).__name__}"


def expect_mapping(where: str, value: Any, allowed: Collection[str]) -> Mapping[str, Any]:
    """``value`` as a JSON object whose keys are all in ``allowed``.

    Raises:
        GenomeError: it is not an object or has an unknown key.
    """
    if not isinstance(value, Mapping):
        raise GenomeError(f"expected an object, got {value!r:.60}", at=(where,))
    for key in value:
        if key not in allowed:
            raise GenomeError(f"unknown key {key!r}{suggest(str(key), allowed)}", at=(where,))
    return value


def expect_list(where: str, value: Any, length: int | None = None, *, items: str = "items") -> list[Any]:
    """``value`` as a JSON list (of ``length`` ``items`` if given).

    Raises:
        GenomeError: it is not a list or has the wrong length.
    """
    if length is not None and (not isinstance(value, list) or len(value) != length):
        raise GenomeError(f"expected a list of {length} {items}, got {shape(value)}", at=(where,))
    if not isinstance(value, list):
        raise GenomeError(f"expected a list, got {value!r:.60}", at=(where,))
    return value


def _field(where: str, data: Mapping[str, Any], key: str) -> Any:
    if key not in data:
        raise GenomeError("missing", at=(where, key))
    return data[key]


def parse_int(where: str, data: Mapping[str, Any], key: str, low: int, high: int) -> int:
    """``data[key]`` as an int in ``[low, high]``.

    Raises:
        GenomeError: it is missing, not an int or out of range.
    """
    value = _field(where, data, key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise GenomeError(f"expected an int, got {value!r}", at=(where, key))
    if not low <= value <= high:
        raise GenomeError(f"{value!r} is outside [{low}, {high}]", at=(where, key))
    return value


def parse_number(where: str, data: Mapping[str, Any], key: str, bounds: tuple[float, float]) -> float:
    """``data[key]`` as a finite float within ``bounds``.

    Raises:
        GenomeError: it is missing, not a finite number or out of range.
    """
    value = _field(where, data, key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise GenomeError(f"expected a finite number, got {value!r}", at=(where, key))
    if not bounds[0] <= value <= bounds[1]:
        raise GenomeError(f"{value!r} is outside [{bounds[0]:.6g}, {bounds[1]:.6g}]", at=(where, key))
    return float(value)


def parse_bool(where: str, data: Mapping[str, Any], key: str) -> bool:
    """``data[key]`` as a JSON boolean.

    Raises:
        GenomeError: it is missing or not a boolean.
    """
    value = _field(where, data, key)
    if not isinstance(value, bool):
        raise GenomeError(f"expected true or false, got {value!r}", at=(where, key))
    return value


def parse_choice(where: str, data: Mapping[str, Any], key: str, choices: Collection[str]) -> str:
    """``data[key]`` as one of the strings in ``choices``.

    Raises:
        GenomeError: it is missing or not one of ``choices`` (with a suggestion).
    """
    value = _field(where, data, key)
    if not isinstance(value, str) or value not in choices:
        hint = suggest(value, choices) if isinstance(value, str) else ""
        raise GenomeError(
            f"expected one of {', '.join(sorted(choices))}, got {value!r}{hint}", at=(where, key)
        )
    return value


def template_from_json(where: str, item: Any) -> Template:
    """Parse one template (``{"module": ..., "controller": ...}``) at ``where``.

    Raises:
        GenomeError: it is malformed, a parameter is out of range, or its controller offset is
            beyond half its side-site angle (which mutation would change).
    """
    fields = expect_mapping(where, item, TEMPLATE_KEYS)
    module = module_from_json((where, "module"), fields.get("module"), error=GenomeError)
    controller = controller_from_json((where, "controller"), fields.get("controller", {}), error=GenomeError)
    check_parts((where,), module, controller, error=GenomeError)
    check_offset(where, module, controller)
    return Template(module, controller)


def templates_from_json(where: str, raw: Any, origins: Sequence[int] = ()) -> tuple[Template, ...]:
    """Parse a genome's template list: 8 templates (0-3 rectangles, 4-7 discs), then one per origin.

    Args:
        where: the list's location, e.g. ``"cppn.templates"``.
        raw: the JSON list.
        origins: the base template of each template past the 8th (the L-System's split symbols).

    Raises:
        GenomeError: the list has another length, or a template is malformed or of the wrong kind.
    """
    items = expect_list(where, raw, N_TEMPLATES + len(origins), items="templates")
    out = []
    for i, item in enumerate(items):
        here = f"{where}[{i}]"
        template = template_from_json(here, item)
        origin = i if i < N_TEMPLATES else origins[i - N_TEMPLATES]
        kind = template_kind(origin)
        if not isinstance(template.module, kind):
            what = f"template {i}" if i == origin else f"template {i} (split from {origin})"
            got = template.module.type.value
            raise GenomeError(f"{what} must be a {kind.type.value}, got {got!r}", at=(here, "module", "type"))
        out.append(template)
    return tuple(out)


def templates_to_json(templates: Sequence[Template]) -> list[dict[str, object]]:
    """JSON form of a genome's templates."""
    return [t.to_dict() for t in templates]
