"""The compatibility switches restore the original code's search behaviours, and only when asked."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rem2d_mj.config import RunConfig, from_dict
from rem2d_mj.controller import SineController
from rem2d_mj.encodings import PROFILES, Compat, MutationRates, get_encoding, parse_compat
from rem2d_mj.encodings.cellular import Division, Product, Scheme, _mutate_scheme
from rem2d_mj.encodings.lsystem import LSystemGenome, Rule
from rem2d_mj.encodings.templates import mutate_controller
from rem2d_mj.errors import ConfigError
from rem2d_mj.modules import Disc, Rectangle

ORIGINAL = PROFILES["original"]


def test_profiles_and_switch_lists_parse_to_the_same_switches() -> None:
    assert parse_compat("") == Compat() == parse_compat("rem2d-mj")
    assert parse_compat("original") == ORIGINAL
    assert all(getattr(ORIGINAL, name) for name in ORIGINAL.switches)
    both = parse_compat("lsystem_rules, doubling_mutation")
    assert both == parse_compat(["doubling_mutation", "lsystem_rules"])
    assert both.name == "doubling_mutation,lsystem_rules"  # canonical: the documented order
    assert ORIGINAL.name == "original"


@pytest.mark.parametrize("value", ["orignal", "doubling", ["nope"], 3, None])
def test_unknown_switches_are_one_line_errors(value: object) -> None:
    with pytest.raises(ConfigError) as info:
        parse_compat(value)
    assert "\n" not in str(info.value)


def test_config_keeps_the_canonical_compat_through_run_json() -> None:
    config = RunConfig(encoding="lsystem").replace(ea={"compat": "lsystem_rules,doubling_mutation"})
    assert config.ea.compat == "doubling_mutation,lsystem_rules"
    assert from_dict(config.to_dict()).ea.compat_switches == parse_compat("doubling_mutation,lsystem_rules")
    with pytest.raises(ConfigError, match=r"\[ea\] compat: unknown .*did you mean 'original'"):
        RunConfig().replace(ea={"compat": "orignal"})


def test_doubling_adds_the_gene_itself_to_the_same_noise() -> None:
    module = Rectangle(0.7, 0.7, math.pi)  # offset bound pi/2
    controller = SineController(amplitude=0.2, phase=0.1, frequency=0.5, offset=0.3)
    plain = mutate_controller(controller, 1.0, 0.01, np.random.default_rng(5), module)
    doubled = mutate_controller(controller, 1.0, 0.01, np.random.default_rng(5), module, doubling=True)
    for gene in ("amplitude", "phase", "frequency", "offset"):
        assert getattr(doubled, gene) - getattr(plain, gene) == pytest.approx(getattr(controller, gene), abs=1e-12)


def test_doubling_drives_genes_to_their_bounds_where_the_fix_walks() -> None:
    module = Rectangle(0.7, 0.7, math.pi)
    start = SineController(amplitude=0.5, phase=0.3, frequency=1.0, offset=0.2)
    rng_d, rng_a = np.random.default_rng(1), np.random.default_rng(1)
    doubled, walked = start, start
    for _ in range(12):
        doubled = mutate_controller(doubled, 1.0, 0.2, rng_d, module, doubling=True)
        walked = mutate_controller(walked, 1.0, 0.2, rng_a, module)
    assert doubled.amplitude in (0.0, 1.0) and abs(doubled.phase) == 1.0 and abs(doubled.frequency) == 5.0
    assert abs(doubled.offset) == pytest.approx(math.pi / 2)
    assert 0.0 < walked.amplitude < 1.0 or abs(walked.frequency) < 5.0


def test_default_templates_are_the_originals_shared_by_a_run() -> None:
    for name in ("direct", "lsystem"):
        encoding = get_encoding(name, compat=Compat(default_templates=True))
        rng = np.random.default_rng(3)
        genomes = [encoding.random_genome(rng) for _ in range(5)]
        assert all(g.templates == genomes[0].templates for g in genomes)
        for k, template in enumerate(genomes[0].templates):
            module = template.module
            assert module.angle == math.pi / 2
            assert (module.width, module.height) == (0.5, 0.8) if k < 4 else module.radius == 0.25
        fixed = get_encoding(name)
        rng = np.random.default_rng(3)
        assert fixed.random_genome(rng).templates != fixed.random_genome(rng).templates
    # the networks' genomes each mutate their copy of the shared list once
    cppn = get_encoding("cppn", compat=Compat(default_templates=True))
    rng = np.random.default_rng(3)
    a, b = cppn.random_genome(rng), cppn.random_genome(rng)
    assert a.templates != b.templates
    assert {t.module.angle for t in a.templates} != {math.pi / 2}


def test_original_lsystem_rules_never_grow_past_two_products_or_retarget(monkeypatch: pytest.MonkeyPatch) -> None:
    from rem2d_mj.encodings import lsystem

    def no_retarget(*_: object) -> None:
        raise AssertionError("the original has no retarget operator")

    monkeypatch.setattr(lsystem, "retarget_product", no_retarget)
    encoding = get_encoding("lsystem", compat=Compat(lsystem_rules=True))
    rng = np.random.default_rng(0)
    genome = encoding.random_genome(rng)
    empty = LSystemGenome(genome.templates, tuple(Rule((), 8) for _ in genome.rules))
    genome = empty
    for _ in range(200):
        before = genome
        genome = encoding.mutate(genome, MutationRates(0.0, 0.5, 0.2), rng)
        assert all(len(rule.products) <= 2 for rule in genome.rules), before
    monkeypatch.undo()
    fixed = get_encoding("lsystem")
    grown = empty
    for _ in range(200):
        grown = fixed.mutate(grown, MutationRates(0.0, 0.5, 0.2), rng)
        if max(len(r.products) for r in grown.rules) == 3:
            break
    assert max(len(r.products) for r in grown.rules) == 3  # the fix lets rules reach 3 products


def test_original_lsystem_mutates_templates_twice() -> None:
    rates = MutationRates(1.0, 0.0, 0.2)
    rng = np.random.default_rng(0)
    genome = get_encoding("lsystem").random_genome(rng)
    once = get_encoding("lsystem").mutate(genome, rates, np.random.default_rng(9))
    twice = get_encoding("lsystem", compat=Compat(lsystem_rules=True)).mutate(genome, rates, np.random.default_rng(9))
    assert once.templates != twice.templates
    assert once.rules == twice.rules == genome.rules  # M = 0: no rule operator fires


def test_original_direct_root_keeps_its_children() -> None:
    encoding = get_encoding("direct", compat=Compat(direct_root_children=True))
    fixed = get_encoding("direct")
    rng = np.random.default_rng(2)
    genome = encoding.random_genome(rng)
    root_sites = lambda g: {n.site for n in g.nodes if n.parent == 0}  # noqa: E731
    lost_fixed = False
    g_fixed = genome
    for _ in range(300):
        before = root_sites(genome)
        genome = encoding.mutate(genome, MutationRates(0.0, 1.0, 0.2), rng)
        assert before <= root_sites(genome)
        sites = root_sites(g_fixed)
        g_fixed = fixed.mutate(g_fixed, MutationRates(0.0, 1.0, 0.2), rng)
        lost_fixed |= not sites <= root_sites(g_fixed)
    assert lost_fixed  # the fix does remove root children


def test_ce_weights_double_too() -> None:
    scheme = Scheme((Product(1, 0.3, "tanh"),), Division.SEQUENTIAL)
    rates = MutationRates(1.0, 0.0, 0.01)
    plain = _mutate_scheme(scheme, rates, np.random.default_rng(4))
    doubled = _mutate_scheme(scheme, rates, np.random.default_rng(4), doubling=True)
    assert doubled.products[0].weight - plain.products[0].weight == pytest.approx(0.3)


def test_the_original_profile_runs_and_is_deterministic(tmp_path) -> None:
    from rem2d_mj.evolution import evolve

    config = RunConfig(encoding="lsystem", seed=3).replace(
        ea={"population": 6, "generations": 2, "compat": "original"}, evaluation={"backend": "serial"}
    )
    a = evolve(config, tmp_path / "a")
    b = evolve(config, tmp_path / "b")
    assert a.best_fitness == b.best_fitness
    assert (tmp_path / "a" / "log.csv").read_text() == (tmp_path / "b" / "log.csv").read_text()


@pytest.mark.parametrize("name", ["direct", "lsystem", "cppn", "ce"])
def test_disc_leaves_keep_every_disc_childless_in_every_encoding(name: str) -> None:
    leaves = get_encoding(name, compat=Compat(disc_leaves=True))
    fixed = get_encoding(name)
    rng = np.random.default_rng(11)
    rates = MutationRates(0.3, 0.3, 0.2)

    def disc_parents(blueprint) -> int:
        parents = {n.parent for n in blueprint.nodes}
        return sum(1 for i, n in enumerate(blueprint.nodes) if isinstance(n.module, Disc) and i in parents)

    seen_fixed = 0
    for _ in range(40):
        genome = leaves.random_genome(rng)
        for _ in range(3):
            genome = leaves.mutate(genome, rates, rng)
        assert disc_parents(leaves.develop(genome)) == 0
        other = fixed.random_genome(rng)
        for _ in range(3):
            other = fixed.mutate(other, rates, rng)
        seen_fixed += disc_parents(fixed.develop(other))
    assert seen_fixed > 0  # the fix lets discs carry children


class _Certain:
    """A stand-in generator whose every draw succeeds: random() is 0, other draws the lowest value."""

    def random(self) -> float:
        return 0.0

    def integers(self, low: int, high: int | None = None) -> int:
        return 0 if high is None else low

    def uniform(self, low: float, high: float) -> float:
        return low

    def normal(self, loc: float, scale: float) -> float:
        return loc


def test_direct_iteration_skips_the_site_after_an_added_child() -> None:
    genome = get_encoding("direct").random_genome(np.random.default_rng(4))
    root_only = type(genome)(genome.nodes[:1], genome.templates)
    rates = MutationRates(0.0, 1.0, 0.0)
    # every draw succeeds: the original adds left, skips right, adds top; the fix adds all three
    quirky = get_encoding("direct", compat=Compat(direct_iteration=True)).mutate(root_only, rates, _Certain())
    assert sorted(n.site.value for n in quirky.nodes[1:]) == ["left", "top"]
    fixed = get_encoding("direct").mutate(root_only, rates, _Certain())
    assert sorted(n.site.value for n in fixed.nodes[1:]) == ["left", "right", "top"]
