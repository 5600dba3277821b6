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
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits, Node
from rem2d_mj.controller import SineController
from rem2d_mj.encodings.templates import (
    N_TEMPLATES,
    MutationRates,
    Template,
    max_offset,
    mutate_templates,
    random_templates,
    template_from_dict,
    template_kind,
)
from rem2d_mj.errors import BlueprintError, GenomeError, suggest
from rem2d_mj.modules import SITES, Module, Site

__all__ = [
    "LSYSTEM_VERSION",
    "LSystemEncoding",
    "LSystemGenome",
    "Product",
    "Rule",
    "add_product",
    "random_rule",
    "remove_product",
    "retarget_product",
]

LSYSTEM_VERSION = 1
MAX_PRODUCTS = len(SITES)  # one product per site of the module
AXIOM = 0  # the root's symbol
JSON_KEYS = frozenset({"encoding", "version", "templates", "rules"})
TEMPLATE_KEYS = ("module", "controller")
PRODUCT_KEYS = ("site", "symbol")


@dataclass(frozen=True, slots=True)
class Product:
    """One child in a rule: the ``symbol`` (0-7) that grows at ``site``."""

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

    Raises:
        GenomeError: more than 3 products, a repeated site, or a symbol outside 0-7.
    """

    products: tuple[Product, ...] = ()

    def __post_init__(self) -> None:
        if len(self.products) > MAX_PRODUCTS:
            raise GenomeError(f"rule: {len(self.products)} products exceed the {MAX_PRODUCTS} sites")
        if len({p.site for p in self.products}) != len(self.products):
            raise GenomeError("rule: two products share a site; each site holds at most one child")
        for p in self.products:
            if not 0 <= p.symbol < N_TEMPLATES:
                raise GenomeError(f"rule: symbol {p.symbol!r} is outside [0, {N_TEMPLATES - 1}]")

    def free_sites(self) -> tuple[Site, ...]:
        """The sites without a product, in the order left, right, top."""
        taken = {p.site for p in self.products}
        return tuple(s for s in SITES if s not in taken)


@dataclass(frozen=True, slots=True)
class LSystemGenome:
    """An L-System genome: the 8 symbols' templates and their 8 rules.

    Args:
        templates: template ``k`` is the module and controller of every node of symbol ``k``.
        rules: rule ``k`` says what a node of symbol ``k`` grows.

    Raises:
        GenomeError: not exactly 8 templates or 8 rules.
    """

    templates: tuple[Template, ...]
    rules: tuple[Rule, ...]

    def __post_init__(self) -> None:
        for name in ("templates", "rules"):
            count = len(getattr(self, name))
            if count != N_TEMPLATES:
                raise GenomeError(f"lsystem.{name}: expected {N_TEMPLATES}, got {count}")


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
    return Rule((*rule.products, Product(site, int(rng.integers(N_TEMPLATES)))))


def remove_product(rule: Rule, rng: np.random.Generator) -> Rule:
    """``rule`` without one random product (unchanged if it has none)."""
    if not rule.products:
        return rule
    index = int(rng.integers(len(rule.products)))
    return Rule(rule.products[:index] + rule.products[index + 1 :])


def retarget_product(rule: Rule, rng: np.random.Generator) -> Rule:
    """``rule`` with one random product grown as a different random symbol (unchanged if empty)."""
    if not rule.products:
        return rule
    index = int(rng.integers(len(rule.products)))
    old = rule.products[index]
    symbol = int(rng.integers(N_TEMPLATES - 1))  # uniform over the other 7 symbols
    if symbol >= old.symbol:
        symbol += 1
    products = list(rule.products)
    products[index] = replace(old, symbol=symbol)
    return Rule(tuple(products))


class LSystemEncoding:
    """The L-System encoding: 8 symbols, one rewrite rule each, developed level by level.

    Args:
        limits: depth (levels, root = 1; ``max_depth - 1`` rewrites) and module limits of growth.
    """

    name = "lsystem"

    def __init__(self, limits: Limits = DEFAULT_LIMITS) -> None:
        self.limits = limits

    def random_genome(self, rng: np.random.Generator) -> LSystemGenome:
        """8 random templates and 8 random rules.

        Args:
            rng: the only source of randomness.
        """
        templates = random_templates(rng)
        return LSystemGenome(templates, tuple(random_rule(rng) for _ in range(N_TEMPLATES)))

    def mutate(self, genome: LSystemGenome, rates: MutationRates, rng: np.random.Generator) -> LSystemGenome:
        """A mutated copy: every template once, then add/remove/retarget per rule with p = ``M``.

        Args:
            genome: left untouched.
            rates: ``morphology`` drives the shapes and the rules, ``controller`` the sine genes.
            rng: the only source of randomness.
        """
        templates = mutate_templates(genome.templates, rates, rng)
        rate = rates.morphology
        rules = []
        for old in genome.rules:
            rule = old
            for operator in (add_product, remove_product, retarget_product):
                if rng.random() < rate:
                    rule = operator(rule, rng)
            rules.append(rule)
        return LSystemGenome(templates, tuple(rules))

    def develop(self, genome: LSystemGenome) -> Blueprint:
        """Rewrite the axiom level by level, stopping at the depth and module limits."""
        symbols, parents, sites, children = _grow(genome.rules, self.limits)
        order: list[int] = []
        stack = [0]
        while stack:
            i = stack.pop()
            order.append(i)
            stack.extend(reversed(children[i]))
        position = {old: new for new, old in enumerate(order)}
        nodes = []
        for i in order:
            template = genome.templates[symbols[i]]
            parent = parents[i]
            nodes.append(
                Node(
                    template.module,
                    template.controller,
                    None if parent is None else position[parent],
                    sites[i],
                    symbols[i],
                )
            )
        return Blueprint(tuple(nodes), self.limits)

    def to_json(self, genome: LSystemGenome) -> dict[str, Any]:
        """JSON form: ``encoding``, ``version``, ``templates`` and ``rules`` (8 lists of products)."""
        return {
            "encoding": self.name,
            "version": LSYSTEM_VERSION,
            "templates": [t.to_dict() for t in genome.templates],
            "rules": [[p.to_dict() for p in rule.products] for rule in genome.rules],
        }

    def from_json(self, data: Any) -> LSystemGenome:
        """Parse the form written by :meth:`to_json`.

        Raises:
            GenomeError: a field is missing or malformed; the message names the field.
        """
        if not isinstance(data, Mapping):
            raise GenomeError("lsystem: expected a JSON object")
        for key in data:
            if key not in JSON_KEYS:
                raise GenomeError(f"lsystem: unknown key {key!r}{suggest(str(key), JSON_KEYS)}")
        if data.get("encoding") != self.name:
            raise GenomeError(f"lsystem.encoding: expected {self.name!r}, got {data.get('encoding')!r}")
        if data.get("version") != LSYSTEM_VERSION:
            raise GenomeError(
                f"lsystem.version: unsupported version {data.get('version')!r}; this reads {LSYSTEM_VERSION}"
            )
        templates = _templates_from_json(data.get("templates"))
        raw = data.get("rules")
        if not isinstance(raw, list) or len(raw) != N_TEMPLATES:
            raise GenomeError(f"lsystem.rules: expected a list of {N_TEMPLATES} rules, got {_shape(raw)}")
        rules = tuple(_rule_from_json(f"lsystem.rules[{k}]", rule) for k, rule in enumerate(raw))
        return LSystemGenome(templates, rules)

    def describe(self, genome: LSystemGenome) -> str:
        """For example ``lsystem: 9 modules, depth 4; rules 0>L3T1 1>- ...`` (site initial, symbol)."""
        blueprint = self.develop(genome)
        rules = " ".join(
            f"{k}>{''.join(f'{p.site.value[0].upper()}{p.symbol}' for p in rule.products) or '-'}"
            for k, rule in enumerate(genome.rules)
        )
        return f"lsystem: {len(blueprint)} modules, depth {blueprint.depth}; rules {rules}"


def _grow(
    rules: tuple[Rule, ...], limits: Limits
) -> tuple[list[int], list[int | None], list[Site | None], list[list[int]]]:
    """Nodes in creation order: their symbols, parents, sites and children."""
    symbols: list[int] = [AXIOM]
    parents: list[int | None] = [None]
    sites: list[Site | None] = [None]
    children: list[list[int]] = [[]]
    frontier = [0]
    for _ in range(limits.max_depth - 1):
        created = []
        for i in frontier:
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


def _rule_from_json(where: str, raw: Any) -> Rule:
    if not isinstance(raw, list):
        raise GenomeError(f"{where}: expected a list of products, got {_shape(raw)}")
    if len(raw) > MAX_PRODUCTS:
        raise GenomeError(f"{where}: {len(raw)} products exceed the {MAX_PRODUCTS} sites")
    products: list[Product] = []
    for j, item in enumerate(raw):
        at = f"{where}[{j}]"
        if not isinstance(item, Mapping):
            raise GenomeError(f"{at}: expected an object with 'site' and 'symbol'")
        for key in item:
            if key not in PRODUCT_KEYS:
                raise GenomeError(f"{at}: unknown key {key!r}{suggest(str(key), PRODUCT_KEYS)}")
        value = item.get("site")
        try:
            site = Site(value)
        except ValueError:
            hint = suggest(str(value), [s.value for s in Site])
            raise GenomeError(f"{at}.site: expected 'left', 'right' or 'top', got {value!r}{hint}") from None
        if any(p.site is site for p in products):
            raise GenomeError(f"{at}.site: site {site.value!r} already has a product in this rule")
        symbol = item.get("symbol")
        if isinstance(symbol, bool) or not isinstance(symbol, int) or not 0 <= symbol < N_TEMPLATES:
            raise GenomeError(f"{at}.symbol: expected an int in [0, {N_TEMPLATES - 1}], got {symbol!r}")
        products.append(Product(site, symbol))
    return Rule(tuple(products))


def _templates_from_json(raw: Any) -> tuple[Template, ...]:
    if not isinstance(raw, list) or len(raw) != N_TEMPLATES:
        raise GenomeError(f"lsystem.templates: expected a list of {N_TEMPLATES} templates, got {_shape(raw)}")
    out = []
    for i, item in enumerate(raw):
        where = f"lsystem.templates[{i}]"
        if not isinstance(item, Mapping):
            raise GenomeError(f"{where}: expected an object")
        for key in item:
            if key not in TEMPLATE_KEYS:
                raise GenomeError(f"{where}: unknown key {key!r}{suggest(str(key), TEMPLATE_KEYS)}")
        try:
            template = template_from_dict(dict(item))
        except BlueprintError as exc:
            raise GenomeError(where + str(exc).removeprefix("blueprint.nodes[0]")) from None
        kind = template_kind(i)
        if not isinstance(template.module, kind):
            got = template.module.type.value
            raise GenomeError(f"{where}.module.type: template {i} must be a {kind.type.value}, got {got!r}")
        _check_offset(where, template.module, template.controller)
        out.append(template)
    return tuple(out)


def _shape(value: Any) -> str:
    if value is None:
        return "nothing"
    return f"a list of {len(value)}" if isinstance(value, list) else f"a {type(value).__name__}"


def _check_offset(where: str, module: Module, controller: SineController) -> None:
    # Mutation keeps |offset| <= angle / 2; a genome outside that would change under rates of 0.
    bound = min(max_offset(module), math.pi)
    if abs(controller.offset) > bound:
        raise GenomeError(
            f"{where}.controller.offset: {controller.offset!r} is outside +-{bound:.6g} "
            "(half the module's side-site angle)"
        )
