"""Tests of the L-System encoding (rem2d_mj/encodings/lsystem.py)."""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits
from rem2d_mj.encodings import get_encoding
from rem2d_mj.encodings.lsystem import (
    AXIOM,
    MAX_SYMBOLS,
    LSystemEncoding,
    LSystemGenome,
    Product,
    Rule,
    add_product,
    random_rule,
    remove_product,
    retarget_product,
    split_symbol,
)
from rem2d_mj.encodings.templates import (
    N_TEMPLATES,
    MutationRates,
    mutate_template,
    mutate_templates,
    random_templates,
)
from rem2d_mj.errors import ConfigError, GenomeError
from rem2d_mj.modules import SITES, Site
from tests.encodings._helpers import DELETE, edit, roundtrip
from tests.strategies import limit_choices, seeds

UNLIMITED_SIZE = Limits(4, 64)  # the module cap; 3 rewrites: at most 1 + 3 + 9 + 27 = 40 nodes
FULL = Rule(tuple(Product(site, 1) for site in SITES))


def _genome(rules: dict[int, Rule], seed: int = 0) -> LSystemGenome:
    """Random templates; rule ``k`` from ``rules`` (empty when absent)."""
    templates = random_templates(np.random.default_rng(seed))
    return LSystemGenome(templates, tuple(rules.get(k, Rule()) for k in range(8)))


def _assert_follows_rules(genome: LSystemGenome, blueprint: Blueprint) -> None:
    """Every node not on the last level grew exactly its symbol's rule, with its template."""
    for i, node in enumerate(blueprint):
        assert node.template is not None
        template = genome.templates[node.template]
        assert (node.module, node.controller) == (template.module, template.controller)
        if blueprint.node_depth(i) < blueprint.limits.max_depth:
            grown = [(blueprint[c].site, blueprint[c].template) for c in blueprint.children(i)]
            assert grown == [(p.site, p.symbol) for p in genome.rules[node.template].products]


@settings(max_examples=40, deadline=None)
@given(seed=seeds)
def test_development_follows_the_rules(seed: int) -> None:
    encoding = LSystemEncoding(UNLIMITED_SIZE)
    genome = encoding.random_genome(np.random.default_rng(seed))
    _assert_follows_rules(genome, encoding.develop(genome))


@pytest.mark.parametrize("seed", range(10))
def test_a_rule_change_shows_up_in_every_expansion(seed: int) -> None:
    encoding = LSystemEncoding(UNLIMITED_SIZE)
    axiom = Rule(tuple(Product(site, 3) for site in SITES))  # three nodes of symbol 3
    old = _genome({0: axiom, 3: Rule((Product(Site.TOP, 5),))}, seed)
    new_rule = random_rule(np.random.default_rng(seed))
    new = replace(old, rules=tuple(new_rule if k == 3 else r for k, r in enumerate(old.rules)))
    blueprint = encoding.develop(new)
    expansions = [i for i in blueprint.children(0) if blueprint[i].template == 3]
    assert len(expansions) == 3
    for i in expansions:
        grown = [(blueprint[c].site, blueprint[c].template) for c in blueprint.children(i)]
        assert grown == [(p.site, p.symbol) for p in new_rule.products]
    _assert_follows_rules(new, blueprint)


def test_growth_stops_at_the_module_limit_in_creation_order() -> None:
    genome = _genome({0: FULL, 1: FULL})
    blueprint = LSystemEncoding(Limits(8, 5)).develop(genome)
    # level 2 holds the root's 3 children; on level 3 only the first one (left) grows, at its left
    assert [(n.parent, n.site) for n in blueprint] == [
        (None, None),
        (0, Site.LEFT),
        (1, Site.LEFT),
        (0, Site.RIGHT),
        (0, Site.TOP),
    ]
    assert len(LSystemEncoding(Limits(8, 20)).develop(genome)) == 20


def test_one_rewrite_per_level() -> None:
    genome = _genome({0: Rule((Product(Site.TOP, 0),))})
    for depth in (1, 2, 5, 8):
        blueprint = LSystemEncoding(Limits(depth, 20)).develop(genome)
        assert len(blueprint) == depth
        assert blueprint.depth == depth


def test_nodes_of_one_symbol_share_their_template() -> None:
    encoding = LSystemEncoding()
    genome = _genome({0: FULL, 1: FULL})
    blueprint = encoding.develop(genome)
    ones = [node for node in blueprint if node.template == 1]
    assert len(ones) == 19
    assert all(node.module == genome.templates[1].module for node in ones)
    assert all(node.controller == genome.templates[1].controller for node in ones)


@pytest.mark.parametrize("seed", range(30))
def test_retarget_changes_one_symbol(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rule = random_rule(rng)
    while not rule.products:
        rule = random_rule(rng)
    new = retarget_product(rule, rng)
    changed = [(a, b) for a, b in zip(rule.products, new.products, strict=False) if a != b]
    assert len(new.products) == len(rule.products)
    assert len(changed) == 1
    (before, after), = changed
    assert after.site is before.site
    assert after.symbol != before.symbol
    assert retarget_product(Rule(), rng) == Rule()


def test_add_and_remove_products() -> None:
    rng = np.random.default_rng(7)
    rule = Rule()
    for size in (1, 2, 3):
        rule = add_product(rule, rng)
        assert len(rule.products) == size
    assert {p.site for p in rule.products} == set(SITES)
    assert add_product(rule, rng) == rule
    for size in (2, 1, 0):
        smaller = remove_product(rule, rng)
        assert len(smaller.products) == size
        assert set(smaller.products) < set(rule.products)
        rule = smaller
    assert remove_product(rule, rng) == rule


def test_mutation_can_reach_three_products() -> None:
    encoding = LSystemEncoding()
    two = Rule((Product(Site.LEFT, 1), Product(Site.TOP, 2)))
    genome = _genome({k: two for k in range(8)})
    rates = MutationRates(controller=0.0, morphology=0.5, sigma=0.0)
    counts = [len(rule.products) for rule in encoding.mutate(genome, rates, np.random.default_rng(1)).rules]
    assert 3 in counts


@pytest.mark.parametrize("seed", range(5))
def test_templates_are_mutated_once(seed: int) -> None:
    encoding = LSystemEncoding()
    genome = encoding.random_genome(np.random.default_rng(seed))
    rates = MutationRates(controller=0.5, morphology=0.5, sigma=0.3)
    child = encoding.mutate(genome, rates, np.random.default_rng(seed))
    assert child.templates == mutate_templates(genome.templates, rates, np.random.default_rng(seed))


def test_random_rules_have_zero_to_three_products() -> None:
    rng = np.random.default_rng(11)
    counts = {len(random_rule(rng).products) for _ in range(200)}
    assert counts == {0, 1, 2, 3}


def test_random_genomes_vary_in_size() -> None:
    encoding = LSystemEncoding()
    rng = np.random.default_rng(2020)
    sizes = [len(encoding.develop(encoding.random_genome(rng))) for _ in range(1000)]
    assert sum(size == 1 for size in sizes) < 500
    assert len(set(sizes)) >= 4
    assert max(sizes) == DEFAULT_LIMITS.max_modules


def test_describe_lists_the_rules() -> None:
    text = LSystemEncoding().describe(_genome({0: Rule((Product(Site.LEFT, 3), Product(Site.TOP, 1)))}))
    assert text.startswith("lsystem: 3 modules, depth 2; rules 0>L3T1 1>- ")


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("templates",), DELETE, "lsystem.templates: expected a list of 8 templates, got nothing"),
        (("templates", 0), DELETE, "lsystem.templates: expected a list of 8 templates, got a list of 7"),
        (("templates", 3, "module", "height"), 0.1, "lsystem.templates[3].module.height"),
        (("templates", 6, "controller", "phase"), "x", "lsystem.templates[6].controller.phase"),
        (("rules",), {}, "lsystem.rules: expected a list of 8 rules, got a dict"),
        (("rules", 7), DELETE, "lsystem.rules"),
        (("rules", 2), "L3", "lsystem.rules[2]: expected a list of products"),
        (("rules", 0, 0, "site"), "lefft", "lsystem.rules[0][0].site"),
        (("rules", 0, 1, "site"), "left", "lsystem.rules[0][1].site: site 'left' already has a product"),
        (("rules", 0, 1, "symbol"), 8, "lsystem.rules[0][1].symbol"),
        (("rules", 0, 1, "symbol"), True, "lsystem.rules[0][1].symbol"),
        (("rules", 0, 1, "symbol"), DELETE, "lsystem.rules[0][1].symbol"),
        (("rules", 0, 1, "theta"), 2, "lsystem.rules[0][1]: unknown key 'theta'"),
        (("rules", 0, 3), {"site": "top", "symbol": 1}, "lsystem.rules[0]: 4 products exceed the 3 sites"),
    ],
)
def test_bad_json_names_the_field(path: tuple[str | int, ...], value: object, field: str) -> None:
    encoding = LSystemEncoding()
    data = json.loads(json.dumps(encoding.to_json(_genome({0: FULL}))))
    edit(data, path, value)
    with pytest.raises(GenomeError) as info:
        encoding.from_json(data)
    message = str(info.value)
    assert message.startswith(field)
    assert "\n" not in message


def test_rules_validate_themselves() -> None:
    with pytest.raises(GenomeError, match="share a site"):
        Rule((Product(Site.TOP, 1), Product(Site.TOP, 2)))
    with pytest.raises(GenomeError, match="outside"):
        Rule((Product(Site.TOP, 9),))
    with pytest.raises(GenomeError, match="expected 8"):
        LSystemGenome(random_templates(np.random.default_rng(0)), (Rule(),))


# --- rule splitting (beyond the paper) --------------------------------------------------------------

SPLIT_RATES = MutationRates(controller=0.2, morphology=0.2, sigma=0.2)
THREE_THREES = Rule((Product(Site.LEFT, 3), Product(Site.RIGHT, 3), Product(Site.TOP, 3)))


def _stream_digest(encoding: LSystemEncoding, seed: int = 12, steps: int = 25) -> str:
    """A digest of a random genome, its mutations and the last blueprint (pinned below)."""
    rng = np.random.default_rng(seed)
    genome = encoding.random_genome(rng)
    out = [encoding.to_json(genome)]
    for _ in range(steps):
        genome = encoding.mutate(genome, MutationRates(0.3, 0.3, 0.2), rng)
        out.append(encoding.to_json(genome))
    out.append(encoding.develop(genome).to_dict())
    return hashlib.sha256(json.dumps(out, sort_keys=True).encode()).hexdigest()[:16]


def _assert_follows_split_rules(genome: LSystemGenome, blueprint: Blueprint) -> None:
    """Like ``_assert_follows_rules`` for genomes with split symbols (nodes carry origins only)."""
    symbols = [AXIOM]  # each node's symbol, rebuilt from the rules in pre-order
    for i in range(1, len(blueprint)):
        parent = blueprint[i].parent
        assert parent is not None
        (product,) = [p for p in genome.rules[symbols[parent]].products if p.site is blueprint[i].site]
        symbols.append(product.symbol)
    for i, node in enumerate(blueprint):
        template = genome.templates[symbols[i]]
        assert node.template == genome.origin(symbols[i])
        assert (node.module, node.controller) == (template.module, template.controller)
        if blueprint.node_depth(i) < blueprint.limits.max_depth:
            grown = [blueprint[c].site for c in blueprint.children(i)]
            assert grown == [p.site for p in genome.rules[symbols[i]].products]


def test_split_rate_zero_keeps_the_papers_genomes_and_random_stream() -> None:
    # digest of the encoding before rule splitting existed (same seed, same 25 mutations)
    assert _stream_digest(LSystemEncoding()) == "e818decf43ec07b6"
    assert _stream_digest(LSystemEncoding(split_rate=0.0)) == "e818decf43ec07b6"
    assert _stream_digest(get_encoding("lsystem", split_rate=0.0)) == "e818decf43ec07b6"  # type: ignore[arg-type]
    assert _stream_digest(LSystemEncoding(split_rate=0.5)) != "e818decf43ec07b6"


@pytest.mark.parametrize("seed", range(5))
def test_a_split_copies_a_symbol_named_twice_and_leaves_the_blueprint(seed: int) -> None:
    encoding = LSystemEncoding(UNLIMITED_SIZE)
    genome = _genome(
        {0: THREE_THREES, 3: Rule((Product(Site.TOP, 5),)), 5: Rule((Product(Site.LEFT, 1),))}, seed
    )
    split = split_symbol(genome, np.random.default_rng(seed))
    assert split.n_symbols == 9 and split.origins == (3,)
    assert split.templates[8] == split.templates[3]
    assert split.rules[8].products == split.rules[3].products
    assert [r.products for r in split.rules[3:8]] == [r.products for r in genome.rules[3:8]]
    assert [p.site for p in split.rules[0].products] == list(SITES)
    assert sorted(p.symbol for p in split.rules[0].products) == [3, 3, 8]  # half of 3 (rounded down)
    assert encoding.develop(split) == encoding.develop(genome)
    _assert_follows_split_rules(split, encoding.develop(split))


def test_a_split_symbol_is_tuned_on_its_own() -> None:
    encoding = LSystemEncoding(UNLIMITED_SIZE)
    genome = _genome({0: THREE_THREES, 3: Rule((Product(Site.TOP, 5),))})
    split = split_symbol(genome, np.random.default_rng(0))
    moved = next(p.site for p in split.rules[0].products if p.symbol == 8)
    # later mutations of symbol 8 (its template, then its rule) change only the nodes grown from it
    rng = np.random.default_rng(1)
    retuned = mutate_template(split.templates[8], MutationRates(1.0, 1.0, 0.3), rng)
    regrown = Rule((Product(Site.LEFT, 6), Product(Site.RIGHT, 6)))
    new = replace(
        split,
        templates=(*split.templates[:8], retuned),
        rules=(*split.rules[:8], regrown),
    )
    before, after = encoding.develop(split), encoding.develop(new)
    _assert_follows_split_rules(new, after)
    for blueprint in (before, after):
        assert [blueprint[c].template for c in blueprint.children(0)] == [3, 3, 3]  # colour of their origin
    for i, j in zip(before.children(0), after.children(0), strict=True):
        if before[i].site is moved:
            assert after[j].module == retuned.module and after[j].controller == retuned.controller
            assert [after[c].template for c in after.children(j)] == [6, 6]
        else:
            assert [before[k] for k in before.subtree(i)] == [after[k] for k in after.subtree(j)]


def test_split_needs_a_symbol_named_twice() -> None:
    genome = _genome(
        {0: Rule((Product(Site.LEFT, 1), Product(Site.TOP, 2))), 1: Rule((Product(Site.TOP, 3),))}
    )
    assert split_symbol(genome, np.random.default_rng(0)) is genome


def test_at_the_cap_a_split_reuses_an_unnamed_split_symbol() -> None:
    rng = np.random.default_rng(4)
    # symbol 1 names itself, so every copy of its rule adds references that can be split again
    genome = _genome({0: Rule((Product(Site.LEFT, 1), Product(Site.TOP, 1))), 1: FULL})
    for _ in range(MAX_SYMBOLS):
        genome = split_symbol(genome, rng)
    assert genome.n_symbols == MAX_SYMBOLS == 16
    assert split_symbol(genome, rng) is genome  # every split symbol is named: no room
    # free split symbol 10 by renaming its products, and give symbol 2 two references
    rules = [
        Rule(tuple(replace(p, symbol=2) if p.symbol == 10 else p for p in rule.products), rule.alphabet)
        for rule in genome.rules
    ]
    rules[2] = Rule((Product(Site.LEFT, 2), Product(Site.RIGHT, 2)), MAX_SYMBOLS)
    freed = replace(genome, rules=tuple(rules))
    assert not any(p.symbol == 10 for rule in freed.rules for p in rule.products)
    split = split_symbol(freed, rng)
    assert split.n_symbols == MAX_SYMBOLS
    assert any(p.symbol == 10 for rule in split.rules for p in rule.products)
    copied = [
        k
        for k in range(MAX_SYMBOLS)
        if k != 10 and (
            split.templates[k], split.rules[k].products
        ) == (split.templates[10], split.rules[10].products)
    ]
    assert copied and all(split.origin(k) == split.origin(10) for k in copied)
    assert _develops_equal(freed, split)


def _develops_equal(a: LSystemGenome, b: LSystemGenome) -> bool:
    encoding = LSystemEncoding(UNLIMITED_SIZE)
    return encoding.develop(a) == encoding.develop(b)


@settings(max_examples=25, deadline=None)
@given(seed=seeds, limits=limit_choices)
def test_mutation_with_splitting_stays_within_limits_and_round_trips(seed: int, limits: Limits) -> None:
    encoding = LSystemEncoding(limits, split_rate=0.5)
    rng = np.random.default_rng(seed)
    genome = encoding.random_genome(rng)
    for _ in range(60):
        before = encoding.to_json(genome)
        child = encoding.mutate(genome, SPLIT_RATES, rng)
        assert encoding.to_json(genome) == before
        assert N_TEMPLATES <= child.n_symbols <= MAX_SYMBOLS
        blueprint = encoding.develop(child)
        assert len(blueprint) <= limits.max_modules and blueprint.depth <= limits.max_depth
        assert all(node.template is not None and 0 <= node.template < N_TEMPLATES for node in blueprint)
        genome = child
    _assert_follows_split_rules(genome, LSystemEncoding(UNLIMITED_SIZE).develop(genome))
    again = roundtrip(encoding, genome)
    assert again == genome
    assert encoding.develop(again) == encoding.develop(genome)


def test_splits_happen_and_zero_rates_still_return_an_equal_genome() -> None:
    encoding = LSystemEncoding(split_rate=1.0)
    rng = np.random.default_rng(3)
    genome = encoding.random_genome(rng)
    assert encoding.mutate(genome, MutationRates(0.0, 0.0, 0.2), rng) == genome
    sizes = []
    for _ in range(40):
        genome = encoding.mutate(genome, SPLIT_RATES, rng)
        sizes.append(genome.n_symbols)
    assert max(sizes) > N_TEMPLATES
    assert "8(" in encoding.describe(genome)
    data = encoding.to_json(genome)
    assert len(data["origins"]) == genome.n_symbols - N_TEMPLATES == len(data["templates"]) - N_TEMPLATES


def test_paper_genome_json_has_no_origins_and_rules_know_their_alphabet() -> None:
    encoding = LSystemEncoding()
    genome = encoding.random_genome(np.random.default_rng(0))
    assert "origins" not in encoding.to_json(genome)
    assert Rule((Product(Site.TOP, 9),), alphabet=10).products[0].symbol == 9
    with pytest.raises(GenomeError, match=r"^lsystem.rules\[0\]: symbol 9 is outside \[0, 8\]"):
        LSystemGenome(
            (*genome.templates, genome.templates[2]), (Rule((Product(Site.TOP, 9),), 10), *genome.rules), (2,)
        )
    nine = LSystemGenome((*genome.templates, genome.templates[2]), (*genome.rules, Rule()), (2,))
    assert {rule.alphabet for rule in nine.rules} == {9}  # rules take the genome's alphabet
    with pytest.raises(ConfigError, match=r"split_rate: expected a number in \[0, 1\], got 1.5"):
        LSystemEncoding(split_rate=1.5)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"origins": [3, 8]}, "lsystem.origins[1]: expected an int in [0, 7], got 8"),
        ({"origins": "3"}, "lsystem.origins: expected a list of at most 8 template indices"),
        ({"origins": [3, 3]}, "lsystem.templates: expected a list of 10 templates, got a list of 9"),
        ({"origins": [5]}, "lsystem.templates[8].module.type: template 8 (split from 5) must be a disc"),
        ({"rules": 8}, "lsystem.rules: expected a list of 9 rules, got a list of 8"),
        ({"symbol": 9}, "lsystem.rules[0][0].symbol: expected an int in [0, 8], got 9"),
    ],
)
def test_bad_split_json_names_the_field(change: dict[str, object], field: str) -> None:
    encoding = LSystemEncoding()
    genome = split_symbol(_genome({0: THREE_THREES}), np.random.default_rng(0))
    data = json.loads(json.dumps(encoding.to_json(genome)))
    assert data["origins"] == [3]
    if "rules" in change:
        data["rules"] = data["rules"][:8]
    elif "symbol" in change:
        data["rules"][0][0]["symbol"] = change["symbol"]
    else:
        data.update(change)
    with pytest.raises(GenomeError) as info:
        encoding.from_json(data)
    assert str(info.value).startswith(field)
