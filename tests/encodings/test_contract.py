"""The encoding contract, over every registered encoding (``rem2d_mj.encodings.ENCODING_NAMES``).

Whatever its genome, an encoding gives the same genome and the same mutation for the same seed,
returns an equal genome for rates of zero, leaves a mutated genome untouched, develops every genome
a mutation sequence reaches within the limits, round-trips its JSON form, names the field of bad
JSON in one line, and is built by the registry with its limits. A new encoding gets these tests by
being registered; what is particular to an encoding is tested in its own file.
"""

from __future__ import annotations

import copy
import json
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rem2d_mj.blueprint import Blueprint, Limits
from rem2d_mj.encodings import ENCODING_NAMES, Encoding, MutationRates, get_encoding
from rem2d_mj.errors import ConfigError, GenomeError
from tests.encodings._helpers import DELETE, edit, roundtrip
from tests.strategies import limit_choices, mutation_rates, seeds, unit_floats

EVERY_ENCODING = pytest.mark.parametrize("name", ENCODING_NAMES)
EVOLVE = MutationRates(0.3, 0.3, 0.3)


def _check_within(blueprint: Blueprint, limits: Limits) -> None:
    assert isinstance(blueprint, Blueprint)
    assert len(blueprint) <= limits.max_modules
    assert blueprint.depth <= limits.max_depth
    assert blueprint[0].template == 0


def _evolved(encoding: Encoding, seed: int, n: int) -> object:
    """A random genome of ``seed`` after ``n`` mutations at :data:`EVOLVE` rates."""
    rng = np.random.default_rng(seed)
    genome = encoding.random_genome(rng)
    for _ in range(n):
        genome = encoding.mutate(genome, EVOLVE, rng)
    return genome


@EVERY_ENCODING
@settings(max_examples=30, deadline=None)
@given(seed=seeds, limits=limit_choices, steps=st.lists(mutation_rates, max_size=50))
def test_any_mutation_sequence_develops_within_limits_and_round_trips(
    name: str, seed: int, limits: Limits, steps: list[MutationRates]
) -> None:
    encoding = get_encoding(name, limits)
    rng = np.random.default_rng(seed)
    genome = encoding.random_genome(rng)
    for rates in steps:
        before = encoding.to_json(genome)
        child = encoding.mutate(genome, rates, rng)
        assert encoding.to_json(genome) == before
        _check_within(encoding.develop(child), limits)
        genome = child
    blueprint = encoding.develop(genome)
    _check_within(blueprint, limits)
    assert encoding.develop(genome).to_dict() == blueprint.to_dict()
    assert get_encoding(name, limits).develop(genome) == blueprint  # a fresh encoding object
    again = roundtrip(encoding, genome)
    assert again == genome
    assert encoding.develop(again).to_dict() == blueprint.to_dict()
    assert encoding.from_json(encoding.to_json(genome)) == genome
    data = json.loads(json.dumps(encoding.to_json(genome)))
    assert encoding.to_json(encoding.from_json(data)) == data


@EVERY_ENCODING
@settings(max_examples=20, deadline=None)
@given(seed=seeds, rates=mutation_rates)
def test_same_seed_gives_same_genome_and_mutation(name: str, seed: int, rates: MutationRates) -> None:
    encoding = get_encoding(name)
    first = encoding.random_genome(np.random.default_rng(seed))
    assert first == encoding.random_genome(np.random.default_rng(seed))
    child = encoding.mutate(first, rates, np.random.default_rng(seed))
    assert child == encoding.mutate(first, rates, np.random.default_rng(seed))
    # a fresh encoding object (for the CPPN: fresh neat configurations) gives the same results
    assert child == get_encoding(name).mutate(first, rates, np.random.default_rng(seed))


@EVERY_ENCODING
def test_different_seeds_give_different_genomes(name: str) -> None:
    encoding = get_encoding(name)
    seven, eight = (encoding.random_genome(np.random.default_rng(seed)) for seed in (7, 8))
    assert seven != eight


@EVERY_ENCODING
@settings(max_examples=20, deadline=None)
@given(seed=seeds, sigma=unit_floats, n=st.integers(0, 10))
def test_zero_rates_return_an_equal_genome(name: str, seed: int, sigma: float, n: int) -> None:
    encoding = get_encoding(name)
    rng = np.random.default_rng(seed)
    genome = _evolved(encoding, seed, n)
    assert encoding.mutate(genome, MutationRates(0.0, 0.0, sigma), rng) == genome


@EVERY_ENCODING
def test_mutate_does_not_touch_its_input(name: str) -> None:
    encoding = get_encoding(name)
    genome = _evolved(encoding, 4, 10)
    snapshot = copy.deepcopy(genome)
    for seed in range(10):
        encoding.mutate(genome, MutationRates(1.0, 1.0, 1.0), np.random.default_rng(seed))
    assert genome == snapshot
    assert encoding.to_json(genome) == encoding.to_json(snapshot)


@EVERY_ENCODING
def test_registry_builds_the_encoding_with_its_limits(name: str) -> None:
    encoding = get_encoding(name, Limits(3, 5))
    assert isinstance(encoding, Encoding)
    assert encoding.name == name
    assert encoding.limits == Limits(3, 5)
    with pytest.raises(ConfigError, match=rf"^unknown encoding '{name}s'; did you mean '{name}'\?"):
        get_encoding(f"{name}s")


def _bad(name: str, path: tuple[str | int, ...], value: object) -> str:
    """The one-line message of the error that parsing a random genome with one edit raises."""
    encoding = get_encoding(name)
    data = json.loads(json.dumps(encoding.to_json(encoding.random_genome(np.random.default_rng(0)))))
    edit(data, path, value)
    with pytest.raises(GenomeError) as info:
        encoding.from_json(data)
    message = str(info.value)
    assert "\n" not in message
    return message


@EVERY_ENCODING
def test_bad_json_names_the_field(name: str) -> None:
    other = next(n for n in ENCODING_NAMES if n != name) if len(ENCODING_NAMES) > 1 else "other"
    assert _bad(name, ("encoding",), other).startswith(f"{name}.encoding: expected '{name}'")
    assert _bad(name, ("version",), 99).startswith(f"{name}.version: unsupported version 99")
    assert _bad(name, ("templates",), DELETE).startswith(f"{name}.templates: expected a list")
    data = get_encoding(name).to_json(get_encoding(name).random_genome(np.random.default_rng(0)))
    for key in sorted(set(data) - {"encoding", "version"}):
        typo = key[:-1]
        message = _bad(name, (typo,), data[key])
        assert message.startswith(f"{name}: unknown key '{typo}'; did you mean '{key}'?")
    i = next(i for i, t in enumerate(data["templates"]) if t["module"]["type"] == "rectangle")
    message = _bad(name, ("templates", i, "module", "width"), 3.0)
    assert message.startswith(f"{name}.templates[{i}].module.width")


@EVERY_ENCODING
@pytest.mark.parametrize("data", [[], "genome", 3])
def test_non_object_json_is_rejected(name: str, data: object) -> None:
    with pytest.raises(GenomeError) as info:
        get_encoding(name).from_json(data)  # type: ignore[arg-type]
    assert re.match(rf"{name}: expected an? (JSON )?object", str(info.value))
    assert "\n" not in str(info.value)
