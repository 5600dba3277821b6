"""Hypothesis strategies for modules, controllers, blueprints, limits and mutation rates."""

from __future__ import annotations

import math

from hypothesis import strategies as st

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits, Node, preorder
from rem2d_mj.controller import AMPLITUDE_RANGE, FREQUENCY_RANGE, PHASE_RANGE, SineController
from rem2d_mj.encodings.templates import MutationRates
from rem2d_mj.modules import (
    DISC_ANGLE_RANGE,
    DISC_RADIUS_RANGE,
    RECT_ANGLE_RANGE,
    RECT_SIZE_RANGE,
    SITES,
    Disc,
    Rectangle,
)


def _in(bounds: tuple[float, float]) -> st.SearchStrategy[float]:
    return st.floats(bounds[0], bounds[1], allow_nan=False, allow_infinity=False)


rectangles = st.builds(Rectangle, _in(RECT_SIZE_RANGE), _in(RECT_SIZE_RANGE), _in(RECT_ANGLE_RANGE))
discs = st.builds(Disc, _in(DISC_RADIUS_RANGE), _in(DISC_ANGLE_RANGE))
modules = st.one_of(rectangles, discs)
controllers = st.builds(
    SineController, _in(AMPLITUDE_RANGE), _in(PHASE_RANGE), _in(FREQUENCY_RANGE),
    _in((-math.pi / 2, math.pi / 2))
)

seeds = st.integers(0, 2**32 - 1)
unit_floats = st.floats(0.0, 1.0)
mutation_rates = st.builds(MutationRates, controller=unit_floats, morphology=unit_floats, sigma=unit_floats)
# the default limits, small ones, a lone root and a wide tree
limit_choices = st.sampled_from((DEFAULT_LIMITS, Limits(3, 5), Limits(1, 1), Limits(2, 3), Limits(8, 40)))


@st.composite
def blueprints(draw: st.DrawFn, max_modules: int = 20, max_depth: int = 8) -> Blueprint:
    """A random valid blueprint within the limits, built in pre-order."""
    n_target = draw(st.integers(1, max_modules))
    root = Node(draw(modules), draw(controllers), template=draw(st.none() | st.integers(0, 7)))
    # grow a tree as nested lists, then serialise it in pre-order
    tree: list[tuple[int | None, object, Node]] = []  # (parent tree index, site, node)
    children: dict[int, list[int]] = {0: []}
    depth = {0: 1}
    tree.append((None, None, root))
    free = [(0, s) for s in SITES]
    while len(tree) < n_target and free:
        k = draw(st.integers(0, len(free) - 1))
        parent, site = free.pop(k)
        if depth[parent] >= max_depth:
            continue
        node = Node(draw(modules), draw(controllers), template=draw(st.none() | st.integers(0, 7)))
        idx = len(tree)
        tree.append((parent, site, node))
        children[parent].append(idx)
        children[idx] = []
        depth[idx] = depth[parent] + 1
        free.extend((idx, s) for s in SITES)
    order = preorder([children[i] for i in range(len(tree))])
    new_index = {old: new for new, old in enumerate(order)}
    nodes = []
    for old in order:
        parent, site, node = tree[old]
        nodes.append(
            # type: ignore[arg-type]
            Node(
                node.module,
                node.controller,
                parent=None if parent is None else new_index[parent],
                site=site,
                template=node.template,
            )
        )
    return Blueprint(tuple(nodes), Limits(max_depth, max_modules))


def random_blueprint(rng, max_modules: int = 20, max_depth: int = 8) -> Blueprint:
    """A random valid blueprint from a numpy generator (for bulk tests; not shrinkable)."""
    import numpy as np

    assert isinstance(rng, np.random.Generator)
    n_target = int(rng.integers(1, max_modules + 1))

    def module():
        if rng.random() < 0.5:
            return Rectangle(
                *rng.uniform(RECT_SIZE_RANGE[0], RECT_SIZE_RANGE[1], 2), rng.uniform(*RECT_ANGLE_RANGE)
            )
        return Disc(rng.uniform(*DISC_RADIUS_RANGE), rng.uniform(*DISC_ANGLE_RANGE))

    def controller():
        return SineController(rng.uniform(*AMPLITUDE_RANGE), rng.uniform(*PHASE_RANGE),
                              rng.uniform(*FREQUENCY_RANGE), rng.uniform(-math.pi / 2, math.pi / 2))

    parents: list[int | None] = [None]
    sites: list[object] = [None]
    depth = [1]
    free = [(0, s) for s in SITES]
    while len(parents) < n_target and free:
        parent, site = free.pop(int(rng.integers(len(free))))
        if depth[parent] >= max_depth:
            continue
        parents.append(parent)
        sites.append(site)
        depth.append(depth[parent] + 1)
        free.extend((len(parents) - 1, s) for s in SITES)
    children: dict[int, list[int]] = {i: [] for i in range(len(parents))}
    for i, p in enumerate(parents):
        if p is not None:
            children[p].append(i)
    order = preorder([children[i] for i in range(len(parents))])
    new = {old: k for k, old in enumerate(order)}
    nodes = [
        Node(
            module(),
            controller(),
            parent=None if parents[o] is None else new[parents[o]],
            site=sites[o],  # type: ignore[arg-type]
            template=int(rng.integers(8)),
        )
        for o in order
    ]
    return Blueprint(tuple(nodes), Limits(max_depth, max_modules))
