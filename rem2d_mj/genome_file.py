"""Genome files: one genome of any encoding with its limits, as versioned JSON.

::

    {"format": "rem2d-mj/genome", "version": 1, "encoding": "lsystem",
     "limits": {"max_depth": 8, "max_modules": 20}, "genome": {...}}

``genome`` is the encoding's own JSON form (``Encoding.to_json``).
"""

from __future__ import annotations

import os
from typing import Any

from rem2d_mj.atomic import write_json_atomic
from rem2d_mj.blueprint import BLUEPRINT_FORMAT, Blueprint, Limits
from rem2d_mj.encodings import ENCODING_NAMES, Encoding, get_encoding
from rem2d_mj.errors import BlueprintError, GenomeError, check_header, suggest
from rem2d_mj.inputs import load_json

__all__ = ["GENOME_FORMAT", "genome_document", "load_creature", "save_genome"]

GENOME_FORMAT = "rem2d-mj/genome"
GENOME_VERSION = 1


def genome_document(encoding: Encoding, genome: Any) -> dict[str, Any]:
    """The genome file contents for ``genome`` of ``encoding``."""
    return {
        "format": GENOME_FORMAT,
        "version": GENOME_VERSION,
        "encoding": encoding.name,
        "limits": {"max_depth": encoding.limits.max_depth, "max_modules": encoding.limits.max_modules},
        "genome": encoding.to_json(genome),
    }


def save_genome(path: str | os.PathLike[str], encoding: Encoding, genome: Any) -> None:
    """Write a genome file atomically."""
    write_json_atomic(path, genome_document(encoding, genome))


def parse_genome_document(data: Any, where: str = "genome file") -> tuple[Encoding, Any]:
    """The encoding and genome of a genome file's contents."""
    check_header(where, data, fmt=GENOME_FORMAT, version=GENOME_VERSION, error=GenomeError)
    name = data.get("encoding")
    if name not in ENCODING_NAMES:
        hint = suggest(str(name), ENCODING_NAMES)
        raise GenomeError(f"unknown encoding {name!r}{hint}", at=(where, "encoding"))
    raw = data.get("limits", {})
    if not isinstance(raw, dict) or set(raw) - {"max_depth", "max_modules"}:
        raise GenomeError("expected an object with max_depth and max_modules", at=(where, "limits"))
    try:
        limits = Limits(**raw)
    except BlueprintError as exc:  # at ("limits", key)
        raise exc.moved(GenomeError, (where, *exc.at)) from None
    encoding = get_encoding(name, limits)
    if "genome" not in data:
        raise GenomeError("missing", at=(where, "genome"))
    return encoding, encoding.from_json(data["genome"])  # its errors name the field from the encoding's name


def load_creature(path: str | os.PathLike[str]) -> tuple[Blueprint, tuple[Encoding, Any] | None]:
    """Read a blueprint file or a genome file; a genome is developed into its blueprint.

    Returns the blueprint and, for a genome file, the encoding and genome. The file must be a
    regular UTF-8 file of at most ``MAX_INPUT_BYTES`` (:mod:`rem2d_mj.inputs`).
    """
    data = load_json(path, error=GenomeError)
    fmt = data.get("format") if isinstance(data, dict) else None
    if fmt == BLUEPRINT_FORMAT:
        return Blueprint.from_dict(data), None
    if fmt == GENOME_FORMAT:
        encoding, genome = parse_genome_document(data, str(path))
        return encoding.develop(genome), (encoding, genome)
    raise GenomeError(f"{path}: format {fmt!r} is neither {BLUEPRINT_FORMAT!r} nor {GENOME_FORMAT!r}")
