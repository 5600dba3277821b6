"""Tests of the direct encoding (rem2d_mj/encodings/direct.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits, Node
from rem2d_mj.controller import SineController
from rem2d_mj.encodings.direct import DirectEncoding, DirectGenome
from rem2d_mj.encodings.templates import MutationRates, random_templates
from rem2d_mj.errors import GenomeError
from rem2d_mj.modules import Rectangle, Site
from tests.encodings._helpers import DELETE, edit

STRUCTURE_ONLY = MutationRates(controller=0.0, morphology=1.0, sigma=0.0)

# (parent, site) of nodes 1.. of a hand-made tree, in pre-order:
# 0 -> left 1 (-> left 2 (-> top 3), top 4), right 5 (-> right 6), top 7
TREE = (
    (0, Site.LEFT),
    (1, Site.LEFT),
    (2, Site.TOP),
    (1, Site.TOP),
    (0, Site.RIGHT),
    (5, Site.RIGHT),
    (0, Site.TOP),
)


def _tagged_genome(seed: int = 0) -> DirectGenome:
    """The TREE genome; node ``i`` is a rectangle of width 0.6 + 0.01 i, so it can be told apart."""
    nodes = [Node(Rectangle(0.6, 0.6, 1.0), SineController(), template=0)]
    for i, (parent, site) in enumerate(TREE, start=1):
        module = Rectangle(0.6 + 0.01 * i, 0.6, 1.0)
        nodes.append(Node(module, SineController(), parent=parent, site=site, template=0))
    return DirectGenome(tuple(nodes), random_templates(np.random.default_rng(seed)))


def _tag(node: Node) -> int | None:
    """The original index of a TREE node, or None for a node added by mutation."""
    module = node.module
    if isinstance(module, Rectangle) and module.height == 0.6 and module.angle == 1.0:
        return round((module.width - 0.6) / 0.01)
    return None


def test_random_genome_starts_from_template_zero() -> None:
    encoding = DirectEncoding(Limits(1, 1))  # no room to grow: the root alone is left
    genome = encoding.random_genome(np.random.default_rng(3))
    assert len(genome.nodes) == 1
    root = genome.nodes[0]
    assert root.template == 0
    assert isinstance(root.module, Rectangle)


@pytest.mark.parametrize("seed", range(20))
def test_add_grows_a_lone_root(seed: int) -> None:
    encoding = DirectEncoding()
    templates = random_templates(np.random.default_rng(seed))
    root = Node(templates[0].module, templates[0].controller, template=0)
    child = encoding.mutate(DirectGenome((root,), templates), STRUCTURE_ONLY, np.random.default_rng(seed))
    assert 2 <= len(child.nodes) <= 4  # the first site is taken with p = M / 1 = 1
    for node in child.nodes[1:]:
        assert node.parent == 0
        assert node.template is not None
        assert node.module == templates[node.template].module  # a fresh copy, not yet mutated


def test_add_stops_at_the_limits() -> None:
    genome = _tagged_genome()  # 8 nodes, depth 4
    for limits in (Limits(8, 8), Limits(4, 40)):
        encoding = DirectEncoding(limits)
        for seed in range(50):
            child = encoding.mutate(genome, STRUCTURE_ONLY, np.random.default_rng(seed))
            blueprint = encoding.develop(child)
            assert len(blueprint) <= limits.max_modules
            assert blueprint.depth <= limits.max_depth


@pytest.mark.parametrize("seed", range(100))
def test_removal_takes_whole_subtrees(seed: int) -> None:
    encoding = DirectEncoding(Limits(8, 40))
    genome = _tagged_genome(seed)
    child = encoding.mutate(genome, STRUCTURE_ONLY, np.random.default_rng(seed))
    tags = [_tag(node) for node in child.nodes]
    kept = {tag for tag in tags if tag is not None}
    for tag, node in zip(tags, child.nodes, strict=False):
        if tag is not None and tag > 0:
            parent, site = TREE[tag - 1]
            assert node.parent is not None and tags[node.parent] == parent
            assert node.site is site
    for tag in range(1, len(TREE) + 1):
        if tag not in kept:
            descendants = Blueprint(genome.nodes, Limits(8, 40)).subtree(tag)
            assert kept.isdisjoint(descendants)


def test_children_of_the_root_can_be_removed() -> None:
    encoding = DirectEncoding(Limits(8, 40))
    genome = _tagged_genome()
    lost = set()
    for seed in range(200):
        child = encoding.mutate(genome, STRUCTURE_ONLY, np.random.default_rng(seed))
        lost |= {1, 5, 7} - {_tag(node) for node in child.nodes}
    assert lost == {1, 5, 7}


@pytest.mark.parametrize("seed", range(10))
def test_every_node_is_visited(seed: int) -> None:
    encoding = DirectEncoding()
    genome = _tagged_genome(seed)
    rates = MutationRates(controller=1.0, morphology=0.0, sigma=0.5)
    child = encoding.mutate(genome, rates, np.random.default_rng(seed))
    assert [_tag(node) for node in child.nodes] == list(range(len(genome.nodes)))
    for old, new in zip(genome.nodes, child.nodes, strict=False):
        assert new.controller != old.controller


def test_random_genomes_vary_in_size() -> None:
    encoding = DirectEncoding()
    rng = np.random.default_rng(2020)
    sizes = [len(encoding.random_genome(rng).nodes) for _ in range(1000)]
    assert sum(size == 1 for size in sizes) < 500
    assert len(set(sizes)) >= 4
    assert max(sizes) <= DEFAULT_LIMITS.max_modules


def test_describe_names_the_size() -> None:
    encoding = DirectEncoding()
    text = encoding.describe(_tagged_genome())
    assert text.startswith("direct: 8 modules, depth 4")


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("templates", 7), DELETE, "direct.templates"),
        (("templates", 2, "module", "width"), 3.0, "direct.templates[2].module.width"),
        (("templates", 5, "module", "type"), "rectangle", "direct.templates[5].module"),
        (("templates", 1, "module", "angle"), 0.2, "direct.templates[1].controller.offset"),
        (("templates", 1, "colour"), "red", "direct.templates[1]: unknown key 'colour'"),
        (("nodes",), DELETE, "direct.nodes"),
        (("nodes",), [], "direct.nodes"),
        (("nodes", 1, "site"), "lft", "direct.nodes[1].site"),
        (("nodes", 2, "parent"), 5, "direct.nodes[2].parent"),
        (("nodes", 4, "site"), "left", "direct.nodes[4].site: site 'left' of node 1 is already taken"),
        (("nodes", 0, "controller", "amplitude"), DELETE, "direct.nodes[0].controller.amplitude"),
        (("nodes", 4, "controller", "offset"), 0.9, "direct.nodes[4].controller.offset"),
        (("nodes", 4, "module", "type"), "disk", "direct.nodes[4].module.type"),
    ],
)
def test_bad_json_names_the_field(path: tuple[str | int, ...], value: object, field: str) -> None:
    encoding = DirectEncoding()
    data = json.loads(json.dumps(encoding.to_json(_tagged_genome())))
    edit(data, path, value)
    with pytest.raises(GenomeError) as info:
        encoding.from_json(data)
    message = str(info.value)
    assert message.startswith(field)
    assert "\n" not in message


def test_json_beyond_the_limits_is_rejected() -> None:
    data = DirectEncoding().to_json(_tagged_genome())
    with pytest.raises(GenomeError, match=r"^direct\.nodes: 8 modules exceed the limit of 5"):
        DirectEncoding(Limits(8, 5)).from_json(data)
