"""Direct encoding: the genome is the blueprint tree itself (paper, "Direct Encoding").

A :class:`DirectGenome` holds the tree of nodes (module, controller, template index, parent site)
in pre-order, plus the 8 template modules. The templates are never mutated: they only give a
newly added module its starting shape.

Mutation visits every node once, depth first, children before their parent's own operators:

1. each child is removed together with its whole subtree with probability ``M / 2 / n``;
   a child that stays is visited next (recursively);
2. each free site of the node gets a new child with probability ``M / n``, if the tree has fewer
   than ``max_modules`` nodes and the child would not break ``max_depth``. The child copies a
   uniformly drawn template's module and gets a brand new random controller; it is not mutated
   further in the pass that created it;
3. the node's shape is mutated with rate ``M`` and its controller with rate ``C`` (offset kept
   within half the node's own side-site angle).

``M`` is the morphological rate, ``C`` the controller rate and ``n`` the number of nodes in the
tree at the moment of the draw: it is updated as soon as a node is added or a subtree removed, so
the module limit holds at every step. A random genome is a copy of template 0 with a fresh random
controller, mutated 5 times with rates (0.5, 0.5, 0.5) as in the original code.

With ``closed_loop=True`` (beyond the paper) new controllers get random feedback gains and
controller mutation perturbs them too (see :mod:`rem2d_mj.encodings.templates`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits, Node, nodes_from_json
from rem2d_mj.controller import SineController
from rem2d_mj.encodings._json import check_genome_head, templates_from_json
from rem2d_mj.encodings.compat import Compat
from rem2d_mj.encodings.templates import (
    N_TEMPLATES,
    MutationRates,
    Template,
    TemplateSource,
    check_offset,
    mutate_controller,
    mutate_module,
    random_controller,
)
from rem2d_mj.errors import BlueprintError, GenomeError
from rem2d_mj.modules import SITES, Disc, Module, Site

__all__ = ["DIRECT_VERSION", "DirectEncoding", "DirectGenome"]

DIRECT_VERSION = 1
INITIAL_RATES = MutationRates(controller=0.5, morphology=0.5, sigma=0.5)  # the original's start
N_INITIAL_MUTATIONS = 5
REMOVE_FACTOR = 0.5  # removal takes a whole subtree, so half the add probability (paper)
JSON_KEYS = frozenset({"encoding", "version", "templates", "nodes"})


@dataclass(frozen=True, slots=True)
class DirectGenome:
    """A direct-encoding genome: the blueprint's nodes in pre-order and the 8 template modules.

    Args:
        nodes: the tree, root first, every parent before its children (as in a blueprint).
        templates: the 8 template modules (0-3 rectangles, 4-7 discs).

    Raises:
        GenomeError: there is no root or not exactly 8 templates.
    """

    nodes: tuple[Node, ...]
    templates: tuple[Template, ...]

    def __post_init__(self) -> None:
        if not self.nodes:
            raise GenomeError("a genome needs at least the root node", at=("direct", "nodes"))
        if len(self.templates) != N_TEMPLATES:
            raise GenomeError(
                f"direct.templates: expected {N_TEMPLATES} templates, got {len(self.templates)}"
            )


@dataclass(slots=True, kw_only=True)
class _Branch:
    """A mutable node with its children: the working form of the tree during one mutation."""

    module: Module
    controller: SineController
    template: int | None
    site: Site | None
    children: list[_Branch]

    def size(self) -> int:
        return 1 + sum(child.size() for child in self.children)


def _to_branches(nodes: tuple[Node, ...]) -> _Branch:
    branches = [
        _Branch(module=n.module, controller=n.controller, template=n.template, site=n.site, children=[])
        for n in nodes
    ]
    for node, branch in zip(nodes, branches, strict=True):
        if node.parent is not None:
            branches[node.parent].children.append(branch)
    return branches[0]


def _to_nodes(root: _Branch) -> tuple[Node, ...]:
    nodes: list[Node] = []
    stack: list[tuple[_Branch, int | None]] = [(root, None)]
    while stack:
        branch, parent = stack.pop()
        index = len(nodes)
        nodes.append(Node(
            branch.module, branch.controller, parent=parent, site=branch.site, template=branch.template
        ))
        stack.extend((child, index) for child in reversed(branch.children))
    return tuple(nodes)


class _Mutation:
    """One pass of the direct mutation over a tree; ``n`` is the live node count."""

    def __init__(
        self,
        root: _Branch,
        templates: tuple[Template, ...],
        rates: MutationRates,
        limits: Limits,
        rng: np.random.Generator,
        feedback: bool,
        compat: Compat,
    ) -> None:
        self.templates = templates
        self.rates = rates
        self.limits = limits
        self.rng = rng
        self.feedback = feedback
        self.compat = compat
        self.n = root.size()

    def visit(self, branch: _Branch, depth: int) -> None:
        rate, rng = self.rates.morphology, self.rng
        kept = []
        skip = False  # compat ``direct_iteration``: the original skips the item after a change
        for child in branch.children:
            if skip:
                kept.append(child)
                skip = False
                continue
            if rng.random() < rate * REMOVE_FACTOR / self.n:
                if depth == 1 and self.compat.direct_root_children:
                    kept.append(child)  # the original keeps a root child, unvisited this pass
                    continue
                self.n -= child.size()
                skip = self.compat.direct_iteration
            else:
                self.visit(child, depth + 1)
                kept.append(child)
        branch.children = kept
        if depth < self.limits.max_depth and not (
            self.compat.disc_leaves and isinstance(branch.module, Disc)
        ):
            taken = {child.site for child in kept}
            skip = False
            for site in SITES:
                if site in taken or self.n >= self.limits.max_modules:
                    continue
                if skip:
                    skip = False
                    continue
                if rng.random() < rate / self.n:
                    index = int(rng.integers(N_TEMPLATES))
                    module = self.templates[index].module
                    controller = random_controller(rng, module, feedback=self.feedback)
                    child = _Branch(
                        module=module, controller=controller, template=index, site=site, children=[]
                    )
                    branch.children.append(child)
                    self.n += 1
                    skip = self.compat.direct_iteration
        branch.module = mutate_module(branch.module, rate, self.rates.sigma, rng)
        branch.controller = mutate_controller(
            branch.controller,
            self.rates.controller,
            self.rates.sigma,
            rng,
            branch.module,
            feedback=self.feedback,
            doubling=self.compat.doubling_mutation,
        )


def from_blueprint(blueprint: Blueprint, templates: tuple[Template, ...]) -> DirectGenome:
    """The direct genome that is ``blueprint`` (with ``templates`` for modules added later).

    Every encoding develops into a blueprint, and the direct genome *is* a blueprint, so this
    turns any creature into a direct-encoding individual (hybrid runs switch encodings with it).
    """
    return DirectGenome(tuple(blueprint.nodes), tuple(templates))


class DirectEncoding:
    """The direct encoding: mutations act on the blueprint tree itself.

    Args:
        limits: depth (levels, root = 1) and module limits that mutation never breaks.
        closed_loop: evolve the controllers' feedback gains too (default off: the paper's open loop).
        compat: the original's behaviours to restore (:mod:`rem2d_mj.encodings.compat`; default none).
    """

    name = "direct"

    def __init__(
        self, limits: Limits = DEFAULT_LIMITS, *, closed_loop: bool = False, compat: Compat = Compat()
    ) -> None:
        self.limits = limits
        self.closed_loop = closed_loop
        self.compat = compat
        self._templates = TemplateSource.for_encoding(compat, feedback=closed_loop, network=False)

    def random_genome(self, rng: np.random.Generator) -> DirectGenome:
        """Template 0's module with a random controller, then 5 mutations at rates 0.5.

        Args:
            rng: the only source of randomness.
        """
        templates = self._templates.new(rng)
        module = templates[0].module
        root = Node(module, random_controller(rng, module, feedback=self.closed_loop), template=0)
        genome = DirectGenome((root,), templates)
        for _ in range(N_INITIAL_MUTATIONS):
            genome = self.mutate(genome, INITIAL_RATES, rng)
        return genome

    def mutate(self, genome: DirectGenome, rates: MutationRates, rng: np.random.Generator) -> DirectGenome:
        """A mutated copy of ``genome`` (remove subtree, add node, mutate shape and controller).

        Args:
            genome: left untouched.
            rates: ``morphology`` drives add/remove and shape genes, ``controller`` the sine genes.
            rng: the only source of randomness.
        """
        root = _to_branches(genome.nodes)
        _Mutation(
            root, genome.templates, rates, self.limits, rng, self.closed_loop, self.compat
        ).visit(root, 1)
        return DirectGenome(_to_nodes(root), genome.templates)

    def develop(self, genome: DirectGenome) -> Blueprint:
        """The genome's tree as a blueprint (the genome is the blueprint)."""
        return Blueprint(genome.nodes, self.limits)

    def to_json(self, genome: DirectGenome) -> dict[str, Any]:
        """JSON form: ``encoding``, ``version``, ``templates`` and the pre-order ``nodes``."""
        return {
            "encoding": self.name,
            "version": DIRECT_VERSION,
            "templates": [t.to_dict() for t in genome.templates],
            "nodes": [n.to_dict() for n in genome.nodes],
        }

    def from_json(self, data: Any) -> DirectGenome:
        """Parse the form written by :meth:`to_json`.

        Raises:
            GenomeError: a field is missing or malformed, or the tree breaks this encoding's limits;
                the message names the field.
        """
        data = check_genome_head(self.name, data, DIRECT_VERSION, JSON_KEYS)
        templates = templates_from_json("direct.templates", data.get("templates"))
        nodes = nodes_from_json(("direct", "nodes"), data.get("nodes"), self.limits, error=GenomeError)
        try:
            blueprint = Blueprint(nodes, self.limits)
        except BlueprintError as exc:  # the tree's own checks: at ("blueprint", "nodes", ...)
            raise exc.moved(GenomeError, ("direct", *exc.at[1:])) from None
        for i, node in enumerate(blueprint.nodes):
            check_offset(f"direct.nodes[{i}]", node.module, node.controller)
        return DirectGenome(blueprint.nodes, templates)

    def describe(self, genome: DirectGenome) -> str:
        """For example ``direct: 6 modules, depth 3 (4 rectangles, 2 discs)``."""
        blueprint = self.develop(genome)
        discs = sum(node.module.type == "disc" for node in blueprint)
        rectangles = len(blueprint) - discs
        size = f"{len(blueprint)} modules, depth {blueprint.depth}"
        return f"direct: {size} ({rectangles} rectangles, {discs} discs)"
