"""The simplified tree edit distance and the morphological coordinates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.diversity import (
    layout,
    morphological_coordinates,
    population_ted,
    ted_matrix,
    tree_edit_distance,
)
from rem2d_mj.modules import Disc, Rectangle, Site
from tests.strategies import blueprints

zss = pytest.importorskip("zss")


def tree(*edges: tuple[int, Site]) -> Blueprint:
    nodes = [Node(Rectangle())] + [Node(Disc(), parent=p, site=s) for p, s in edges]
    return Blueprint(tuple(nodes))


def test_layout_matches_the_original() -> None:
    bp = tree((0, Site.LEFT), (1, Site.TOP), (0, Site.RIGHT))
    xy = layout(bp)
    h1 = -2 * math.pi / 2**1.5  # a child at depth 1 is turned by s * 2 pi / 2^1.5 = 2.22 rad
    assert xy[1] == pytest.approx([math.sin(h1), math.cos(h1)])
    assert xy[2] == pytest.approx(xy[1] + [math.sin(h1), math.cos(h1)])  # top keeps the heading
    assert xy[3] == pytest.approx([-math.sin(h1), math.cos(h1)])


def test_hand_worked_distances() -> None:
    root = tree()
    a = tree((0, Site.LEFT), (1, Site.TOP))
    b = tree((0, Site.LEFT), (0, Site.RIGHT))
    assert tree_edit_distance(root, root) == 0
    assert tree_edit_distance(root, a) == 2  # insert two nodes
    assert tree_edit_distance(a, b) == 2  # delete the grandchild, insert the right child
    # types, sizes and controllers do not matter, only the sites
    c = Blueprint((Node(Disc(0.4)), Node(Rectangle(1.0, 1.0), parent=0, site=Site.LEFT),
                   Node(Rectangle(), parent=1, site=Site.TOP)))
    assert tree_edit_distance(a, c) == 0
    assert list(population_ted([root, a, b])) == [2 + 2, 2 + 2, 2 + 2]


@settings(max_examples=60, deadline=None)
@given(blueprints(max_modules=10), blueprints(max_modules=10), blueprints(max_modules=10))
def test_is_a_metric(a: Blueprint, b: Blueprint, c: Blueprint) -> None:
    ab, bc, ac = tree_edit_distance(a, b), tree_edit_distance(b, c), tree_edit_distance(a, c)
    assert tree_edit_distance(a, a) == 0
    assert ab == tree_edit_distance(b, a)
    assert ac <= ab + bc
    assert (ab == 0) == (set(map(tuple, np.round(layout(a), 9))) == set(map(tuple, np.round(layout(b), 9))))


@settings(max_examples=30, deadline=None)
@given(st.lists(blueprints(max_modules=8), min_size=1, max_size=6))
def test_matrix_equals_pairwise(pop: list[Blueprint]) -> None:
    m = ted_matrix(pop)
    for i, a in enumerate(pop):
        for j, b in enumerate(pop):
            assert m[i, j] == tree_edit_distance(a, b)


def _zss_tree(bp: Blueprint, i: int = 0) -> zss.Node:
    node = zss.Node(bp.nodes[i].site.value if bp.nodes[i].site else "root")
    for c in sorted(bp.children(i), key=lambda k: bp.nodes[k].site.sign):  # type: ignore[union-attr]
        node.addkid(_zss_tree(bp, c))
    return node


@settings(max_examples=40, deadline=None)
@given(blueprints(max_modules=8))
def test_agrees_with_zhang_shasha_when_one_tree_contains_the_other(bp: Blueprint) -> None:
    # deleting leaves one by one gives a sub-tree: then insertions/deletions are all an edit needs,
    # and the general tree edit distance (unit costs, labels = sites) must agree
    leaves = list(bp.leaves())
    if leaves == [0]:
        return
    keep = [i for i in range(len(bp)) if i != leaves[-1]]
    index = {old: new for new, old in enumerate(keep)}
    sub = Blueprint(tuple(
        Node(bp.nodes[i].module, parent=None if bp.nodes[i].parent is None else index[bp.nodes[i].parent],
             site=bp.nodes[i].site) for i in keep
    ))
    general = zss.simple_distance(_zss_tree(bp), _zss_tree(sub))
    assert tree_edit_distance(bp, sub) == general == 1


def test_morphological_coordinates_sum_the_layout() -> None:
    bp = tree((0, Site.LEFT), (0, Site.TOP))
    x, y = morphological_coordinates(bp)
    xy = layout(bp)
    assert (x, y) == pytest.approx((xy[:, 0].sum(), xy[:, 1].sum()))
    assert y == pytest.approx(math.cos(2 * math.pi / 2**1.5) + 1.0)
