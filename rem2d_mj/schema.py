"""JSON Schemas of the file formats people write by hand: blueprints, genome files, run configurations.

Editors check a file against them as it is typed (``docs/schemas.md``). They are built here
from the same constants the loaders validate with (the modules' and controllers' ranges, the
dataclass fields of every configuration table, the names of encodings, backends and modes), and
shipped as ``schemas/*.schema.json`` (``scripts/make_schemas.py`` writes them; a test checks that
the shipped files are what this module builds, and that documents the loaders reject are rejected
by the schemas). A schema cannot say everything the loaders check: a blueprint's pre-order, its
free sites, depth and size limits, and a timestep that divides the control step are checked only
on loading.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from rem2d_mj.atomic import write_text_atomic
from rem2d_mj.blueprint import BLUEPRINT_FORMAT, BLUEPRINT_VERSION, N_TEMPLATES
from rem2d_mj.config import ALGORITHMS, BACKENDS, DESCRIPTORS, RunConfig
from rem2d_mj.controller import (
    AMPLITUDE_RANGE,
    CONTROL_DT,
    FEEDBACK_GAINS,
    FREQUENCY_RANGE,
    GAIN_RANGE,
    OFFSET_RANGE,
    PHASE_RANGE,
)
from rem2d_mj.encodings import ENCODING_NAMES
from rem2d_mj.encodings.compat import COMPAT_SWITCHES, PROFILES
from rem2d_mj.genome_file import GENOME_FORMAT, GENOME_VERSION
from rem2d_mj.modules import DISC_ANGLE_RANGE, DISC_RADIUS_RANGE, RECT_ANGLE_RANGE, RECT_SIZE_RANGE, Site
from rem2d_mj.terrain import MODES

__all__ = [
    "GENOME_KEYS",
    "SCHEMA_FILES",
    "blueprint_schema",
    "genome_schema",
    "run_config_schema",
    "schema_text",
    "schemas",
    "schemas_folder",
    "write_schemas",
]

DRAFT = "http://json-schema.org/draft-07/schema#"  # the draft most editors (and taplo for TOML) support
GENOME_KEYS = {  # each encoding's genome: the keys its to_json writes (the loader checks the rest)
    "direct": ("encoding", "version", "templates", "nodes"),
    "lsystem": ("encoding", "version", "templates", "rules"),
    "cppn": ("encoding", "version", "network", "templates"),
    "ce": ("encoding", "version", "schemes", "templates"),
}
SCHEMA_FILES = {
    "blueprint": "blueprint.schema.json", "genome": "genome.schema.json",
    "run-config": "run-config.schema.json"
}
_TYPES = {"int": "integer", "float": "number", "bool": "boolean", "str": "string"}  # annotation -> JSON type
_SWITCH = "|".join(COMPAT_SWITCHES)
# what the tables' validators allow beyond the field's type, by (table, field)
_FIELDS: dict[tuple[str, str], dict[str, Any]] = {
    ("ea", "population"): {"minimum": 2},
    ("ea", "generations"): {"minimum": 1, "description": "including the initial population (generation 0)"},
    (
        "ea", "evaluations"
    ): {"minimum": 1, "description": "a budget in evaluations (= generations x population)"},
    ("ea", "tournament_size"): {"minimum": 1},
    (
        "ea", "controller_rate"
    ): {"minimum": 0, "maximum": 1, "description": "default: the encoding's Table 1 preset"},
    (
        "ea", "morphology_rate"
    ): {"minimum": 0, "maximum": 1, "description": "default: the encoding's Table 1 preset"},
    ("ea", "sigma"): {"minimum": 0},
    ("ea", "elitism"): {"minimum": 0, "description": "below the population"},
    ("ea", "switch_to_direct"): {"minimum": 1},
    ("ea", "lsystem_split_rate"): {"minimum": 0, "maximum": 1},
    ("ea", "compat"): {
        "type": ["string", "array"],
        "anyOf": [
            {"type": "string", "enum": list(PROFILES)},
            {"type": "string", "pattern": f"^\\s*({_SWITCH})?\\s*(,\\s*({_SWITCH})?\\s*)*$"},
            {"type": "array", "items": {"enum": list(COMPAT_SWITCHES)}},
        ],
        "description": (
            f"a profile ({', '.join(PROFILES)}) or switch names joined by commas "
            f"({', '.join(COMPAT_SWITCHES)})"
        ),
    },
    ("limits", "max_depth"): {"minimum": 1, "description": "levels (a lone root has depth 1)"},
    ("limits", "max_modules"): {"minimum": 1},
    ("terrain", "seed"): {"minimum": 0, "description": "4 is the paper's course"},
    ("terrain", "mode"): {"enum": list(MODES)},
    ("terrain", "roughness"): {"minimum": 0},
    ("simulation", "timestep"): {
        "exclusiveMinimum": 0, "maximum": CONTROL_DT,
        "description": f"s, a divisor of the control step {CONTROL_DT} s"
    },
    ("simulation", "max_steps"): {"minimum": 1, "description": "control steps"},
    ("simulation", "wall_speed"): {"description": "m per control step"},
    ("simulation", "bonus_x"): {"description": "m"},
    ("evaluation", "backend"): {"enum": list(BACKENDS)},
    ("evaluation", "workers"): {"minimum": 0, "description": "0 = one per core"},
    (
        "evaluation", "scheduler"
    ): {"description": "a Dask scheduler address (backend = \"dask\"); \"\" = a local cluster"},
    ("evaluation", "timeout"): {"exclusiveMinimum": 0, "description": "s per evaluation"},
    ("evaluation", "retries"): {"minimum": 0},
    ("store", "save_every"): {"minimum": 1},
    ("qd", "algorithm"): {"enum": list(ALGORITHMS)},
    ("qd", "descriptors"): {"enum": list(DESCRIPTORS)},
    ("qd", "resolution"): {
        "type": "array", "minItems": 2, "maxItems": 2, "items": {"type": "integer", "minimum": 1},
        "description": "cells per axis",
    },
    ("qd", "bounds"): {
        "type": "array", "minItems": 2, "maxItems": 2,
        "items": {"type": "array", "minItems": 2, "maxItems": 2, "items": {"type": "number"}},
        "description": "[low, high] per axis, low < high",
    },
}


def _number(bounds: tuple[float, float], description: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"type": "number", "minimum": bounds[0], "maximum": bounds[1]}
    return out | ({"description": description} if description else {})


def _closed(properties: dict[str, Any], required: list[str]) -> dict[str, Any]:
    return {"type": "object", "required": required, "additionalProperties": False, "properties": properties}


def _shared_definitions() -> dict[str, Any]:
    """Modules, controllers and limits: the parts blueprints and genomes have in common."""
    sine = {
        "amplitude": _number(AMPLITUDE_RANGE, "rad"),
        "phase": _number(PHASE_RANGE, "rad"),
        "frequency": _number(FREQUENCY_RANGE, "rad/s"),
        "offset": _number(OFFSET_RANGE, "rad"),
    }
    gains = {
        name: _number(GAIN_RANGE, "closed-loop feedback gain (0 when left out)") for name in FEEDBACK_GAINS
    }
    return {
        "rectangle": _closed(
            {
                "type": {"const": "rectangle"},
                "width": _number(RECT_SIZE_RANGE, "m"),
                "height": _number(RECT_SIZE_RANGE, "m"),
                "angle": _number(RECT_ANGLE_RANGE, "rad: the side sites' turn from the top site"),
            },
            ["type", "width", "height", "angle"],
        ),
        "disc": _closed(
            {
                "type": {"const": "disc"},
                "radius": _number(DISC_RADIUS_RANGE, "m"),
                "angle": _number(DISC_ANGLE_RANGE, "rad: the side sites' turn from the top site"),
            },
            ["type", "radius", "angle"],
        ),
        "module": {"oneOf": [{"$ref": "#/definitions/rectangle"}, {"$ref": "#/definitions/disc"}]},
        "controller": _closed(sine | gains, list(sine)),
        "limits": _closed(
            {
                "max_depth": {"type": "integer", "minimum": 1, "description": "levels (a lone root has "
                "depth 1)"},
                "max_modules": {"type": "integer", "minimum": 1},
            },
            [],
        ),
    }


def blueprint_schema() -> dict[str, Any]:
    """The schema of a blueprint file (:meth:`rem2d_mj.Blueprint.from_dict`)."""
    common = {
        "template": {"type": ["integer", "null"], "minimum": 0, "maximum": N_TEMPLATES - 1},
        "module": {"$ref": "#/definitions/module"},
        "controller": {"$ref": "#/definitions/controller"},
    }
    root = _closed({"parent": {"type": "null"}, "site": {"type": "null"}, **common}, ["module", "controller"])
    child = _closed(
        {
            "parent": {"type": "integer", "minimum": 0, "description": "the index of an earlier node"},
            "site": {"enum": [s.value for s in Site]},
            **common,
        },
        ["parent", "site", "module", "controller"],
    )
    return {
        "$schema": DRAFT,
        "title": "rem2d-mj blueprint",
        "description": "A directed tree of modules in pre-order, root first (README, 'Blueprints').",
        **_closed(
            {
                "format": {"const": BLUEPRINT_FORMAT},
                "version": {"const": BLUEPRINT_VERSION},
                "limits": {"$ref": "#/definitions/limits"},
                "nodes": {
                    "type": "array",
                    "minItems": 1,
                    "items": [{"$ref": "#/definitions/root"}],
                    "additionalItems": {"$ref": "#/definitions/child"},
                },
            },
            ["format", "version", "nodes"],
        ),
        "definitions": {**_shared_definitions(), "root": root, "child": child},
    }


def genome_schema() -> dict[str, Any]:
    """The schema of a genome file (:func:`rem2d_mj.genome_file.load_creature`).

    The encodings' own structures (rules, networks, schemes, nodes) are checked on loading; the
    schema checks the file around them and their templates.
    """
    template = _closed(
        {"module": {"$ref": "#/definitions/module"}, "controller": {"$ref": "#/definitions/controller"}},
        ["module", "controller"],
    )
    genome = {
        "type": "object",
        "required": ["encoding", "version"],
        "properties": {
            "encoding": {"enum": list(ENCODING_NAMES)},
            "version": {"type": "integer"},
            "templates": {"type": "array", "items": {"$ref": "#/definitions/template"}},
        },
    }
    per_encoding = [
        {
            "if": {"properties": {"encoding": {"const": name}}},
            "then": {
                "properties": {
                    "genome": {"properties": {"encoding": {"const": name}}, "required": list(keys)}
                }
            },
        }
        for name, keys in GENOME_KEYS.items()
    ]
    return {
        "$schema": DRAFT,
        "title": "rem2d-mj genome file",
        "description": "One genome of an encoding, with the limits it develops under.",
        "type": "object",
        "required": ["format", "version", "encoding", "genome"],
        "properties": {
            "format": {"const": GENOME_FORMAT},
            "version": {"const": GENOME_VERSION},
            "encoding": {"enum": list(ENCODING_NAMES)},
            "limits": {"$ref": "#/definitions/limits"},
            "genome": genome,
        },
        "allOf": per_encoding,
        "definitions": {**_shared_definitions(), "template": template},
    }


def _field_schema(table: str, field: dataclasses.Field[Any]) -> dict[str, Any]:
    """A configuration key's schema: its type (from the annotation), range and default."""
    extra = dict(_FIELDS.get((table, field.name), {}))
    annotation = str(field.type).replace(" | None", "")
    if "type" not in extra and "enum" not in extra:
        if annotation not in _TYPES:
            raise TypeError(
                f"schema: config [{table}] {field.name}: no JSON type for {field.type!r}; add it to _FIELDS"
            )
        extra["type"] = _TYPES[annotation]
    if "enum" in extra:
        extra["type"] = "string"
    default = field.default
    if default is not dataclasses.MISSING and default is not None:
        extra["default"] = list(default) if isinstance(default, tuple) else default
    return extra


def _tables() -> dict[str, type]:
    """The run file's tables: the fields of :class:`RunConfig` that hold a configuration dataclass."""
    tables = {}
    for field in dataclasses.fields(RunConfig):
        factory = field.default_factory
        default = factory() if factory is not dataclasses.MISSING else field.default
        if dataclasses.is_dataclass(default):
            tables[field.name] = type(default)
    return tables


def run_config_schema() -> dict[str, Any]:
    """The schema of a TOML run file (:func:`rem2d_mj.load_config`), read as JSON."""
    table_types = _tables()
    unknown = {
        key for key in _FIELDS
        if key[0] not in table_types or key[1] not in {
            f.name for f in dataclasses.fields(table_types[key[0]])
        }
    }
    if unknown:
        raise TypeError(f"schema: _FIELDS names keys no configuration has: {sorted(unknown)}")
    tables = {
        name: {
            "type": "object",
            "additionalProperties": False,
            "properties": {f.name: _field_schema(name, f) for f in dataclasses.fields(cls)},
        }
        for name, cls in table_types.items()
    }
    tables["ea"]["not"] = {"required": ["generations", "evaluations"]}  # one budget, not both
    tables["evaluation"]["if"] = {"properties": {"scheduler": {"minLength": 1}}, "required": ["scheduler"]}
    tables["evaluation"]["then"] = {"properties": {"backend": {"const": "dask"}}, "required": ["backend"]}
    return {
        "$schema": DRAFT,
        "title": "rem2d-mj run configuration",
        "description": "A TOML run file (docs/configuration.md); every key is optional.",
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "encoding": {"type": "string", "enum": list(ENCODING_NAMES), "default": "lsystem"},
            "seed": {"type": "integer", "minimum": 0, "default": 0, "description": "the root seed of the "
            "run"},
            **tables,
        },
    }


def schemas() -> dict[str, dict[str, Any]]:
    """Every schema by its file name (:data:`SCHEMA_FILES`)."""
    built = {"blueprint": blueprint_schema(), "genome": genome_schema(), "run-config": run_config_schema()}
    return {SCHEMA_FILES[name]: schema for name, schema in built.items()}


def schema_text(schema: dict[str, Any]) -> str:
    """A schema as its file's text."""
    return json.dumps(schema, indent=2) + "\n"


def write_schemas(folder: str | os.PathLike[str]) -> list[Path]:
    """Write every schema into ``folder`` (atomically); returns the files."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, schema in schemas().items():
        write_text_atomic(folder / name, schema_text(schema))
        written.append(folder / name)
    return written


def schemas_folder() -> Path:
    """The shipped schemas: inside the installed package, or the checkout's ``schemas/``."""
    here = Path(__file__).resolve().parent
    for folder in (here / "schemas", here.parent / "schemas"):
        if (folder / SCHEMA_FILES["blueprint"]).is_file():
            return folder
    raise FileNotFoundError(f"schemas/ not found next to {here}; is rem2d-mj installed correctly?")
