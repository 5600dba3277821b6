"""The JSON Schemas: shipped as built, accepting what the loaders accept, rejecting what they reject."""

from __future__ import annotations

import copy
import json
import re
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rem2d_mj.blueprint import Blueprint
from rem2d_mj.config import RunConfig, from_dict
from rem2d_mj.encodings import ENCODING_NAMES, get_encoding
from rem2d_mj.env import default_blueprint
from rem2d_mj.errors import Rem2dError
from rem2d_mj.genome_file import genome_document, parse_genome_document
from rem2d_mj.schema import GENOME_KEYS, schema_text, schemas, schemas_folder

jsonschema = pytest.importorskip("jsonschema")

ROOT = Path(__file__).parents[1]
SCHEMAS = schemas()
VALIDATORS = {name: jsonschema.Draft7Validator(schema) for name, schema in SCHEMAS.items()}
BLUEPRINT, GENOME, CONFIG = "blueprint.schema.json", "genome.schema.json", "run-config.schema.json"


def valid(name: str, document: Any) -> bool:
    return VALIDATORS[name].is_valid(document)


def test_the_shipped_files_are_what_the_code_builds() -> None:
    for name, schema in SCHEMAS.items():
        jsonschema.Draft7Validator.check_schema(schema)
        assert (schemas_folder() / name).read_text(encoding="utf-8") == schema_text(schema), (
            f"schemas/{name} is out of date: run scripts/make_schemas.py"
        )


def _readme_blueprint() -> dict[str, Any]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```json\n(\{\"format\": \"rem2d-mj/blueprint\".*?)```", text, re.S)
    assert block is not None
    return json.loads(block.group(1))


def _blueprints() -> list[dict[str, Any]]:
    """The README's example, the shipped elites of the original, random blueprints of every encoding."""
    found = [_readme_blueprint(), default_blueprint().to_dict()]
    with open(ROOT / "tests" / "data" / "original_elites.jsonl", encoding="utf-8") as fh:
        found += [json.loads(line)["blueprint"] for line in fh if line.strip()]
    rng = np.random.default_rng(5)
    for name in ENCODING_NAMES:
        encoding = get_encoding(name)
        found += [encoding.develop(encoding.random_genome(rng)).to_dict() for _ in range(10)]
    return found


def test_every_example_blueprint_is_valid_for_both() -> None:
    examples = _blueprints()
    assert len(examples) > 300
    for document in examples:
        Blueprint.from_dict(document)
        assert valid(BLUEPRINT, document), next(iter(VALIDATORS[BLUEPRINT].iter_errors(document))).message


def _edit(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    """Set (or, with ``value`` ``...``, delete) the item at a dotted path like ``nodes.1.module.width``."""

    def apply(document: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        target: Any = document
        for key in parents:
            target = target[int(key)] if isinstance(target, list) else target[key]
        key: Any = int(last) if isinstance(target, list) else last
        if value is ...:
            del target[key]
        else:
            target[key] = value

    return apply


BAD_BLUEPRINTS = {
    "format": _edit("format", "rem2d-mj/genome"),
    "version": _edit("version", 2),
    "no nodes": _edit("nodes", []),
    "unknown key": _edit("colour", "red"),
    "unknown node key": _edit("nodes.1.colour", "red"),
    "width too large": _edit("nodes.1.module.width", 1.4),
    "radius too small": _edit("nodes.0.module.radius", 0.1),
    "width as text": _edit("nodes.1.module.width", "0.7"),
    "shape": _edit("nodes.1.module.type", "triangle"),
    "disc with width": _edit("nodes.0.module.width", 0.7),
    "missing amplitude": _edit("nodes.1.controller.amplitude", ...),
    "missing controller": _edit("nodes.0.controller", ...),
    "frequency": _edit("nodes.2.controller.frequency", 7.0),
    "gain": _edit("nodes.2.controller.angle_gain", 2.0),
    "unknown controller key": _edit("nodes.2.controller.gain", 0.1),
    "site": _edit("nodes.1.site", "middle"),
    "child without site": _edit("nodes.1.site", None),
    "child without parent": _edit("nodes.1.parent", ...),
    "root with a parent": _edit("nodes.0.parent", 0),
    "root with a site": _edit("nodes.0.site", "top"),
    "template": _edit("nodes.1.template", 8),
    "limits": _edit("limits.max_depth", 0),
    "unknown limit": _edit("limits.depth", 3),
}


@pytest.mark.parametrize("case", BAD_BLUEPRINTS)
def test_a_blueprint_the_loader_rejects_the_schema_rejects(case: str) -> None:
    document = _base_blueprint()
    BAD_BLUEPRINTS[case](document)
    with pytest.raises(Rem2dError):
        Blueprint.from_dict(document)
    assert not valid(BLUEPRINT, document)


def _base_blueprint() -> dict[str, Any]:
    """A disc root with a rectangle on its left and a closed-loop disc on its right."""
    document = copy.deepcopy(_readme_blueprint())
    right = copy.deepcopy(document["nodes"][1])
    right |= {"site": "right", "controller": {**right["controller"], "contact_gain": 0.5}}
    document["nodes"] = [
        {**document["nodes"][1], "parent": None, "site": None},
        {**document["nodes"][0], "parent": 0, "site": "left"},
        right,
    ]
    Blueprint.from_dict(document)
    return document


def _genomes() -> list[dict[str, Any]]:
    rng = np.random.default_rng(7)
    found = []
    for name in ENCODING_NAMES:
        encoding = get_encoding(name)
        found += [
            json.loads(json.dumps(genome_document(encoding, encoding.random_genome(rng)))) for _ in range(5)
        ]
    return found


def test_random_genomes_of_every_encoding_are_valid_for_both() -> None:
    for document in _genomes():
        parse_genome_document(document)
        assert tuple(sorted(document["genome"])) == tuple(sorted(GENOME_KEYS[document["encoding"]]))
        assert valid(GENOME, document), next(iter(VALIDATORS[GENOME].iter_errors(document))).message


BAD_GENOMES = {
    "encoding": _edit("encoding", "lsys"),
    "version": _edit("version", 2),
    "no genome": _edit("genome", ...),
    "limits": _edit("limits.max_modules", 0),
    "unknown limit": _edit("limits.size", 3),
    "template width": _edit("genome.templates.0.module.width", 2.0),
    "rules missing": _edit("genome.rules", ...),
}


@pytest.mark.parametrize("case", BAD_GENOMES)
def test_a_genome_file_the_loader_rejects_the_schema_rejects(case: str) -> None:
    document = next(g for g in _genomes() if g["encoding"] == "lsystem")
    document["genome"]["templates"][0]["module"] = {
        "type": "rectangle", "width": 0.7, "height": 0.7, "angle": 1.0
    }
    parse_genome_document(document)
    BAD_GENOMES[case](document)
    with pytest.raises(Rem2dError):
        parse_genome_document(document)
    assert not valid(GENOME, document)


def _documented_config() -> dict[str, Any]:
    text = (ROOT / "docs" / "configuration.md").read_text(encoding="utf-8")
    block = re.search(r"```toml\n(.*?)```", text, re.S)
    assert block is not None
    return tomllib.loads(block.group(1))


GOOD_CONFIGS = {
    "the documented file": _documented_config(),
    "the default, written": tomllib.loads(RunConfig().to_toml()),
    "map-elites": tomllib.loads(
        RunConfig(encoding="cppn").replace(qd={"algorithm": "map-elites", "resolution": [8, 8]}).to_toml()
    ),
    "a few keys": {
        "encoding": "ce", "ea": {"evaluations": 500, "compat": "doubling_mutation"},
        "simulation": {"timestep": 0.005}
    },
    "dask with a scheduler": {"evaluation": {"backend": "dask", "scheduler": "tcp://localhost:8786"}},
}


@pytest.mark.parametrize("case", GOOD_CONFIGS)
def test_valid_run_files_are_valid_for_both(case: str) -> None:
    document = GOOD_CONFIGS[case]
    from_dict(document)
    assert valid(CONFIG, document), next(iter(VALIDATORS[CONFIG].iter_errors(document))).message


BAD_CONFIGS = {
    "unknown top key": {"encodings": "direct"},
    "unknown table key": {"ea": {"populaton": 5}},
    "encoding": {"encoding": "lsys"},
    "seed": {"seed": -1},
    "population as text": {"ea": {"population": "four"}},
    "population": {"ea": {"population": 1}},
    "rate": {"ea": {"controller_rate": 1.5}},
    "both budgets": {"ea": {"generations": 10, "evaluations": 100}},
    "bool": {"ea": {"cache": "yes"}},
    "compat": {"ea": {"compat": "doubling"}},
    "mode": {"terrain": {"mode": "new"}},
    "timestep": {"simulation": {"timestep": 0.05}},
    "backend": {"evaluation": {"backend": "ray"}},
    "scheduler without dask": {"evaluation": {"scheduler": "tcp://localhost:8786"}},
    "timeout": {"evaluation": {"timeout": 0}},
    "save_every": {"store": {"save_every": 0}},
    "resolution": {"qd": {"resolution": [0, 5]}},
    "bounds": {"qd": {"bounds": [[0, 1]]}},
    "table as value": {"ea": 5},
}


@pytest.mark.parametrize("case", BAD_CONFIGS)
def test_a_run_file_the_loader_rejects_the_schema_rejects(case: str) -> None:
    document = BAD_CONFIGS[case]
    with pytest.raises(Rem2dError):
        from_dict(document)
    assert not valid(CONFIG, document)
