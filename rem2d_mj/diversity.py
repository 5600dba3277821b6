"""Morphological diversity: the paper's simplified tree edit distance and morphological map.

Every node of a blueprint is laid out in the plane as the original analysis did: the root at
(0, 0) with heading 0; a child of a node at depth ``d`` (root 0) is placed at unit distance with
heading ``parent + s * 2 pi / 2 ** (d + 1.5)`` (``s`` = the site's sign: left -1, top 0, right +1)
at position ``parent + (sin h, cos h)``. Only the sites matter: module types, sizes and
controllers do not.

The simplified tree edit distance (TED) counts insertions plus deletions (no substitutions)
between two trees: the number of node positions found in one layout but not the other. Positions
are matched through the path of site signs from the root, which is what equal positions mean
(the original compared float coordinates for equality). Per individual the paper sums its TED to
every other member of the population; the per-generation value is the mean of those sums.

The morphological coordinate of the paper's Figure 9 is the sum of the x and the sum of the y
coordinates of a blueprint's layout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rem2d_mj.blueprint import Blueprint

__all__ = [
    "layout",
    "morphological_coordinates",
    "population_ted",
    "sign_paths",
    "ted_matrix",
    "tree_edit_distance",
]


def _turn(depth: int) -> float:
    return 2.0 * math.pi / 2.0 ** (depth + 1.5)


def layout(blueprint: Blueprint) -> np.ndarray:
    """The (n, 2) node coordinates of ``blueprint`` in the original's TED layout."""
    n = len(blueprint)
    xy = np.zeros((n, 2))
    heading = np.zeros(n)
    for i in range(1, n):
        node = blueprint.nodes[i]
        p = node.parent
        assert p is not None and node.site is not None
        h = heading[p] + node.site.sign * _turn(blueprint.node_depth(p) - 1)
        heading[i] = h
        xy[i] = xy[p] + (math.sin(h), math.cos(h))
    return xy


def sign_paths(blueprint: Blueprint) -> frozenset[int]:
    """Each node's path of site signs from the root, coded as an integer (root = 1)."""
    codes = [1]
    for node in blueprint.nodes[1:]:
        codes.append(codes[node.parent] * 4 + node.site.sign + 2)  # type: ignore[index,union-attr]
    return frozenset(codes)


def tree_edit_distance(a: Blueprint, b: Blueprint) -> int:
    """The simplified TED between two blueprints: node insertions plus deletions."""
    return len(sign_paths(a) ^ sign_paths(b))


def ted_matrix(blueprints: Sequence[Blueprint]) -> np.ndarray:
    """Pairwise simplified TEDs of a population, an (n, n) int array (vectorised)."""
    sets = [sign_paths(b) for b in blueprints]
    index: dict[int, int] = {}
    for s in sets:
        for code in s:
            index.setdefault(code, len(index))
    member = np.zeros((len(sets), len(index)), dtype=np.float64)
    for row, s in enumerate(sets):
        member[row, [index[c] for c in s]] = 1.0
    sizes = member.sum(axis=1)
    shared = member @ member.T
    return np.rint(sizes[:, None] + sizes[None, :] - 2.0 * shared).astype(np.int64)


def population_ted(blueprints: Sequence[Blueprint]) -> np.ndarray:
    """Per individual, the sum of its simplified TEDs to every other individual."""
    if not blueprints:
        return np.zeros(0, dtype=np.int64)
    return ted_matrix(blueprints).sum(axis=1)


def morphological_coordinates(blueprint: Blueprint) -> tuple[float, float]:
    """The paper's Figure 9 coordinate: the sums of the layout's x and y coordinates."""
    xy = layout(blueprint)
    return float(xy[:, 0].sum()), float(xy[:, 1].sum())
