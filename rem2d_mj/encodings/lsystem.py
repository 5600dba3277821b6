"""L-System encoding: one rewrite rule per template symbol (paper, "L-System").

The alphabet has 8 symbols; symbol ``k`` stands for template module ``k`` (its shape and its
controller), so every node of one symbol shares the same parameters. Rule ``k`` lists up to 3
products, each a distinct site of module ``k`` and the symbol that grows there ("k -> k[products]";
the left-hand symbol itself is never rewritten).

Development starts from the axiom, symbol 0 (the root), and runs one rewrite per tree level up to
the depth limit; only the nodes created by the previous rewrite are expanded. Nodes are created
breadth first, level by level, and within a level in the order of their parents (which is
pre-order) and the rule's product order; creation stops as soon as the tree has ``max_modules``
nodes. The tree is then listed in pre-order.

Mutation changes every template once (shape with the morphological rate ``M``, controller with the
controller rate ``C``), then each rule in turn, each operator with probability ``M``: add a product
at a random free site with a random symbol, remove a random product, retarget a random product to
a different random symbol.

Rule splitting (beyond the paper; its Discussion proposes "splitting of rewrite rules"): with a
``split_rate`` above 0, a mutation with ``M > 0`` ends, with probability ``split_rate``, with
:func:`split_symbol`. It copies a symbol that at least two products name into a new symbol (its
own template and rule, the same values) and redirects half of those products to the copy, so the
two groups of modules can then be tuned apart. The genome then has more than 8 symbols (at most
``MAX_SYMBOLS``); each extra symbol remembers the base template it descends from (its *origin*),
which its nodes carry as their blueprint template index (0-7, for colouring). The split itself
leaves the blueprint unchanged. With ``split_rate = 0`` (the default) no random number is drawn for
it, so genomes and random streams are exactly the paper's.

Compatibility (:mod:`rem2d_mj.encodings.compat`): ``lsystem_rules`` restores the original's rule
mutation (each rule mutates its template a second time, then adds a product only below 2 products,
then removes one; no retarget); ``default_templates`` starts every genome of a run from one shared
set of the original's default templates; ``doubling_mutation`` the original's controller noise.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits, Node, preorder
from rem2d_mj.encodings._json import check_genome_head, expect_list, shape, templates_from_json
from rem2d_mj.encodings.compat import Compat
from rem2d_mj.encodings.templates import (
    N_TEMPLATES,
    MutationRates,
    Template,
    TemplateSource,
    mutate_template,
    mutate_templates,
    template_kind,
)
from rem2d_mj.errors import ConfigError, GenomeError, suggest
from rem2d_mj.modules import SITES, Disc, Site

__all__ = [
    "LSYSTEM_VERSION",
    "MAX_SYMBOLS",
    "LSystemEncoding",
    "LSystemGenome",
    "Product",
    "Rule",
    "add_product",
    "random_rule",
    "remove_product",
    "retarget_product",
    "split_symbol",
]

LSYSTEM_VERSION = 1
MAX_PRODUCTS = len(SITES)  # one product per site of the module
AXIOM = 0  # the root's symbol
MAX_SYMBOLS = 16  # the 8 base symbols plus at most 8 split symbols
ORIGINAL_ADD_BELOW = 2  # compat ``lsystem_rules``: the original adds a product only to a rule with fewer
JSON_KEYS = frozenset({"encoding", "version", "templates", "rules", "origins"})
PRODUCT_KEYS = ("site", "symbol")


@dataclass(frozen=True, slots=True)
class Product:
    """One child in a rule: the ``symbol`` (0-7, or a split symbol 8 and up) that grows at ``site``."""

    site: Site
    symbol: int

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {"site": self.site.value, "symbol": self.symbol}


@dataclass(frozen=True, slots=True)
class Rule:
    """The rewrite rule of one symbol: up to 3 products on distinct sites, in growth order.

    Args:
        products: the children the symbol's node grows.
        alphabet: how many symbols the genome has (8 plus its split symbols); products name one
            of them, and the operators draw new symbols from them.

    Raises:
        GenomeError: more than 3 products, a repeated site, or a symbol outside the alphabet.
    """

    products: tuple[Product, ...] = ()
    alphabet: int = N_TEMPLATES

    def __post_init__(self) -> None:
        if len(self.products) > MAX_PRODUCTS:
            raise GenomeError(f"rule: {len(self.products)} products exceed the {MAX_PRODUCTS} sites")
        if len({p.site for p in self.products}) != len(self.products):
            raise GenomeError("rule: two products share a site; each site holds at most one child")
        if isinstance(self.alphabet, bool) or not isinstance(self.alphabet, int) or not (
            N_TEMPLATES <= self.alphabet <= MAX_SYMBOLS
        ):
            raise GenomeError(f"rule: alphabet {self.alphabet!r} is outside [{N_TEMPLATES}, {MAX_SYMBOLS}]")
        for p in self.products:
            if not 0 <= p.symbol < self.alphabet:
                raise GenomeError(f"rule: symbol {p.symbol!r} is outside [0, {self.alphabet - 1}]")

    def free_sites(self) -> tuple[Site, ...]:
        """The sites without a product, in the order left, right, top."""
        taken = {p.site for p in self.products}
        return tuple(s for s in SITES if s not in taken)


@dataclass(frozen=True, slots=True)
class LSystemGenome:
    """An L-System genome: one template and one rule per symbol (8, plus any split symbols).

    Args:
        templates: template ``k`` is the module and controller of every node of symbol ``k``.
        rules: rule ``k`` says what a node of symbol ``k`` grows; each rule's ``alphabet`` is set
            to the genome's number of symbols.
        origins: the base template (0-7) of each split symbol ``8, 9, ...``; empty for the paper's
            8-symbol genome.

    Raises:
        GenomeError: more than ``MAX_SYMBOLS - 8`` split symbols, an origin outside 0-7, not one
            template and one rule per symbol, or a product naming a symbol the genome lacks.
    """

    templates: tuple[Template, ...]
    rules: tuple[Rule, ...]
    origins: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        extra = MAX_SYMBOLS - N_TEMPLATES
        if len(self.origins) > extra:
            raise GenomeError(
                f"{len(self.origins)} split symbols exceed the cap of {extra}", at=("lsystem", "origins")
            )
        for i, origin in enumerate(self.origins):
            if isinstance(origin, bool) or not isinstance(origin, int) or not 0 <= origin < N_TEMPLATES:
                raise GenomeError(
                    f"lsystem.origins[{i}]: expected an int in [0, {N_TEMPLATES - 1}], got {origin!r}"
                )
        n = N_TEMPLATES + len(self.origins)
        for name in ("templates", "rules"):
            count = len(getattr(self, name))
            if count != n:
                raise GenomeError(f"lsystem.{name}: expected {n}, got {count}")
        for k, rule in enumerate(self.rules):
            for p in rule.products:
                if not 0 <= p.symbol < n:
                    raise GenomeError(
                        f"symbol {p.symbol!r} is outside [0, {n - 1}]", at=("lsystem", "rules", k)
                    )
        if any(rule.alphabet != n for rule in self.rules):
            object.__setattr__(self, "rules", tuple(Rule(rule.products, n) for rule in self.rules))

    @property
    def n_symbols(self) -> int:
        """The number of symbols: 8 plus the split symbols."""
        return len(self.templates)

    def origin(self, symbol: int) -> int:
        """The base template (0-7) that ``symbol`` is or descends from."""
        return symbol if symbol < N_TEMPLATES else self.origins[symbol - N_TEMPLATES]


def random_rule(rng: np.random.Generator) -> Rule:
    """0-3 products (uniform), on distinct random sites, with uniform random symbols."""
    n = int(rng.integers(0, MAX_PRODUCTS + 1))
    sites = [SITES[int(i)] for i in rng.permutation(len(SITES))[:n]]
    return Rule(tuple(Product(site, int(rng.integers(N_TEMPLATES))) for site in sites))


def add_product(rule: Rule, rng: np.random.Generator) -> Rule:
    """``rule`` plus a product at a random free site with a random symbol (unchanged if full)."""
    free = rule.free_sites()
    if not free:
        return rule
    site = free[int(rng.integers(len(free)))]
    return Rule((*rule.products, Product(site, int(rng.integers(rule.alphabet)))), rule.alphabet)


def remove_product(rule: Rule, rng: np.random.Generator) -> Rule:
    """``rule`` without one random product (unchanged if it has none)."""
    if not rule.products:
        return rule
    index = int(rng.integers(len(rule.products)))
    return Rule(rule.products[:index] + rule.products[index + 1 :], rule.alphabet)


def retarget_product(rule: Rule, rng: np.random.Generator) -> Rule:
    """``rule`` with one random product grown as a different random symbol (unchanged if empty)."""
    if not rule.products:
        return rule
    index = int(rng.integers(len(rule.products)))
    old = rule.products[index]
    symbol = int(rng.integers(rule.alphabet - 1))  # uniform over the other symbols
    if symbol >= old.symbol:
        symbol += 1
    products = list(rule.products)
    products[index] = replace(old, symbol=symbol)
    return Rule(tuple(products), rule.alphabet)


def split_symbol(genome: LSystemGenome, rng: np.random.Generator) -> LSystemGenome:
    """Split a symbol that two or more products name into itself and a copy (rule splitting).

    The symbol ``k`` is drawn uniformly among those named by at least two products (in any rules);
    half of those products (rounded down, drawn at random) are redirected to a new symbol ``k'``
    whose template, rule and origin are copies of ``k``'s, so the blueprint does not change. At
    ``MAX_SYMBOLS`` symbols, ``k'`` replaces the first split symbol that no product names (a
    dead symbol: no node can be made of it).

    Args:
        genome: left untouched.
        rng: the only source of randomness.

    Returns:
        The split genome, or ``genome`` itself when no symbol is named twice or no symbol is free.
    """
    n = genome.n_symbols
    if n < MAX_SYMBOLS:
        new = n
    else:
        in_use = {p.symbol for rule in genome.rules for p in rule.products}
        free = [k for k in range(N_TEMPLATES, n) if k not in in_use]
        if not free:
            return genome
        new = free[0]
    named: dict[int, list[tuple[int, int]]] = {}  # symbol -> (rule, product) positions naming it
    for r, rule in enumerate(genome.rules):
        if r != new:  # a reused symbol's old rule is dead: it is about to be replaced
            for j, product in enumerate(rule.products):
                named.setdefault(product.symbol, []).append((r, j))
    candidates = sorted(k for k, refs in named.items() if len(refs) >= 2)
    if not candidates:
        return genome
    k = candidates[int(rng.integers(len(candidates)))]
    refs = named[k]
    moved = {refs[int(i)] for i in rng.permutation(len(refs))[: len(refs) // 2]}
    alphabet = max(n, new + 1)
    rules = [
        Rule(
            tuple(replace(p, symbol=new) if (r, j) in moved else p for j, p in enumerate(rule.products)),
            alphabet,
        )
        for r, rule in enumerate(genome.rules)
    ]
    templates = list(genome.templates)
    origins = list(genome.origins)
    if new == n:
        templates.append(templates[k])
        rules.append(rules[k])
        origins.append(genome.origin(k))
    else:
        templates[new] = templates[k]
        rules[new] = rules[k]
        origins[new - N_TEMPLATES] = genome.origin(k)
    return LSystemGenome(tuple(templates), tuple(rules), tuple(origins))


class LSystemEncoding:
    """The L-System encoding: 8 symbols, one rewrite rule each, developed level by level.

    Args:
        limits: depth (levels, root = 1; ``max_depth - 1`` rewrites) and module limits of growth.
        split_rate: probability in [0, 1] that a mutation (with ``M > 0``) ends with a rule split
            (:func:`split_symbol`); 0, the default, is the paper's encoding.
        closed_loop: give the templates feedback gains and evolve them (default off: open loop).
        compat: the original's behaviours to restore (:mod:`rem2d_mj.encodings.compat`; default none).

    Raises:
        ConfigError: ``split_rate`` is not a number in [0, 1].
    """

    name = "lsystem"

    def __init__(
        self,
        limits: Limits = DEFAULT_LIMITS,
        *,
        split_rate: float = 0.0,
        closed_loop: bool = False,
        compat: Compat = Compat(),
    ) -> None:
        if (
            isinstance(split_rate, bool)
            or not isinstance(split_rate, (int, float))
            or not 0.0 <= split_rate <= 1.0
        ):
            raise ConfigError(f"lsystem split_rate: expected a number in [0, 1], got {split_rate!r}")
        self.limits = limits
        self.split_rate = float(split_rate)
        self.closed_loop = closed_loop
        self.compat = compat
        self._templates = TemplateSource.for_encoding(compat, feedback=closed_loop, network=False)

    def random_genome(self, rng: np.random.Generator) -> LSystemGenome:
        """8 random templates and 8 random rules.

        Args:
            rng: the only source of randomness.
        """
        templates = self._templates.new(rng)
        return LSystemGenome(templates, tuple(random_rule(rng) for _ in range(N_TEMPLATES)))

    def mutate(self, genome: LSystemGenome, rates: MutationRates, rng: np.random.Generator) -> LSystemGenome:
        """A mutated copy: every template once, add/remove/retarget per rule with p = ``M``, maybe a split.

        Args:
            genome: left untouched.
            rates: ``morphology`` drives the shapes and the rules, ``controller`` the sine genes.
            rng: the only source of randomness.
        """
        doubling = self.compat.doubling_mutation
        templates = mutate_templates(
            genome.templates, rates, rng, feedback=self.closed_loop, doubling=doubling
        )
        rate = rates.morphology
        rules = []
        if self.compat.lsystem_rules:
            # the original: each rule mutates its template again, then add (below 2 products), remove
            mutable = list(templates)
            for k, old in enumerate(genome.rules):
                mutable[k] = mutate_template(
                    mutable[k], rates, rng, feedback=self.closed_loop, doubling=doubling
                )
                rule = old
                if rng.random() < rate and len(rule.products) < ORIGINAL_ADD_BELOW:
                    rule = add_product(rule, rng)
                if rng.random() < rate:
                    rule = remove_product(rule, rng)
                rules.append(rule)
            templates = tuple(mutable)
        else:
            for old in genome.rules:
                rule = old
                for operator in (add_product, remove_product, retarget_product):
                    if rng.random() < rate:
                        rule = operator(rule, rng)
                rules.append(rule)
        child = LSystemGenome(templates, tuple(rules), genome.origins)
        # no draw at all when splitting is off, so the paper's random stream is kept exactly
        if self.split_rate > 0.0 and rate > 0.0 and rng.random() < self.split_rate:
            child = split_symbol(child, rng)
        return child

    def develop(self, genome: LSystemGenome) -> Blueprint:
        """Rewrite the axiom level by level, stopping at the depth and module limits."""
        leaves: frozenset[int] = frozenset()
        if self.compat.disc_leaves:  # the original: a disc symbol's rule never grows anything
            leaves = frozenset(k for k in range(genome.n_symbols) if template_kind(genome.origin(k)) is Disc)
        symbols, parents, sites, children = _grow(genome.rules, self.limits, leaves)
        order = preorder(children)
        position = {old: new for new, old in enumerate(order)}
        nodes = []
        for i in order:
            template = genome.templates[symbols[i]]
            parent = parents[i]
            nodes.append(
                Node(
                    template.module,
                    template.controller,
                    parent=None if parent is None else position[parent],
                    site=sites[i],
                    template=genome.origin(symbols[i]),
                )
            )
        return Blueprint(tuple(nodes), self.limits)

    def to_json(self, genome: LSystemGenome) -> dict[str, Any]:
        """JSON form: ``encoding``, ``version``, ``templates`` and ``rules`` (lists of products).

        A genome with split symbols adds ``origins`` (one base template index per split symbol);
        an 8-symbol genome's JSON is the paper encoding's, unchanged.
        """
        out: dict[str, Any] = {
            "encoding": self.name,
            "version": LSYSTEM_VERSION,
            "templates": [t.to_dict() for t in genome.templates],
            "rules": [[p.to_dict() for p in rule.products] for rule in genome.rules],
        }
        if genome.origins:
            out["origins"] = list(genome.origins)
        return out

    def from_json(self, data: Any) -> LSystemGenome:
        """Parse the form written by :meth:`to_json`.

        Raises:
            GenomeError: a field is missing or malformed; the message names the field.
        """
        data = check_genome_head(self.name, data, LSYSTEM_VERSION, JSON_KEYS)
        origins = _origins_from_json(data.get("origins", []))
        n = N_TEMPLATES + len(origins)
        templates = templates_from_json("lsystem.templates", data.get("templates"), origins)
        raw = expect_list("lsystem.rules", data.get("rules"), n, items="rules")
        rules = tuple(_rule_from_json(f"lsystem.rules[{k}]", rule, n) for k, rule in enumerate(raw))
        return LSystemGenome(templates, rules, origins)

    def describe(self, genome: LSystemGenome) -> str:
        """For example ``lsystem: 9 modules, depth 4; rules 0>L3T1 1>- ... 8(3)>T8``.

        Each rule is its symbol (a split symbol with its origin in brackets), then its products as
        site initial and symbol.
        """
        blueprint = self.develop(genome)
        rules = " ".join(
            f"{k}{f'({genome.origin(k)})' if k >= N_TEMPLATES else ''}>"
            f"{''.join(f'{p.site.value[0].upper()}{p.symbol}' for p in rule.products) or '-'}"
            for k, rule in enumerate(genome.rules)
        )
        return f"lsystem: {len(blueprint)} modules, depth {blueprint.depth}; rules {rules}"


def _grow(
    rules: tuple[Rule, ...], limits: Limits, leaves: frozenset[int] = frozenset()
) -> tuple[list[int], list[int | None], list[Site | None], list[list[int]]]:
    """Nodes in creation order: their symbols, parents, sites and children (``leaves`` never expand)."""
    symbols: list[int] = [AXIOM]
    parents: list[int | None] = [None]
    sites: list[Site | None] = [None]
    children: list[list[int]] = [[]]
    frontier = [0]
    for _ in range(limits.max_depth - 1):
        created = []
        for i in frontier:
            if symbols[i] in leaves:
                continue
            for product in rules[symbols[i]].products:
                if len(symbols) == limits.max_modules:
                    return symbols, parents, sites, children
                children[i].append(len(symbols))
                created.append(len(symbols))
                symbols.append(product.symbol)
                parents.append(i)
                sites.append(product.site)
                children.append([])
        frontier = created
    return symbols, parents, sites, children


def _rule_from_json(where: str, raw: Any, alphabet: int) -> Rule:
    if not isinstance(raw, list):
        raise GenomeError(f"expected a list of products, got {shape(raw)}", at=(where,))
    if len(raw) > MAX_PRODUCTS:
        raise GenomeError(f"{len(raw)} products exceed the {MAX_PRODUCTS} sites", at=(where,))
    products: list[Product] = []
    for j, item in enumerate(raw):
        at = f"{where}[{j}]"
        if not isinstance(item, Mapping):
            raise GenomeError("expected an object with 'site' and 'symbol'", at=(at,))
        for key in item:
            if key not in PRODUCT_KEYS:
                raise GenomeError(f"unknown key {key!r}{suggest(str(key), PRODUCT_KEYS)}", at=(at,))
        value: Any = item.get("site")
        try:
            site = Site(value)
        except ValueError:
            hint = suggest(str(value), [s.value for s in Site])
            raise GenomeError(
                f"expected 'left', 'right' or 'top', got {value!r}{hint}", at=(at, "site")
            ) from None
        if any(p.site is site for p in products):
            raise GenomeError(f"site {site.value!r} already has a product in this rule", at=(at, "site"))
        symbol = item.get("symbol")
        if isinstance(symbol, bool) or not isinstance(symbol, int) or not 0 <= symbol < alphabet:
            raise GenomeError(f"expected an int in [0, {alphabet - 1}], got {symbol!r}", at=(at, "symbol"))
        products.append(Product(site, symbol))
    return Rule(tuple(products), alphabet)


def _origins_from_json(raw: Any) -> tuple[int, ...]:
    extra = MAX_SYMBOLS - N_TEMPLATES
    if not isinstance(raw, list) or len(raw) > extra:
        raise GenomeError(
            f"expected a list of at most {extra} template indices, got {shape(raw)}",
            at=("lsystem", "origins"),
        )
    for i, origin in enumerate(raw):
        if isinstance(origin, bool) or not isinstance(origin, int) or not 0 <= origin < N_TEMPLATES:
            raise GenomeError(
                f"lsystem.origins[{i}]: expected an int in [0, {N_TEMPLATES - 1}], got {origin!r}"
            )
    return tuple(raw)
