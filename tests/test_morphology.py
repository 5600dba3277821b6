"""Culling: modules built below the terrain are removed with their whole subtree."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings

from rem2d_mj.blueprint import Blueprint, Limits, Node
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.morphology import CULL_HEIGHT, PlacedModule, place
from tests.strategies import blueprints


def test_hanging_chain_is_culled_from_the_first_module_below() -> None:
    # a chain straight down from the root: the root's bottom is at 6.5; a 1 m box centred at 6.0
    # has 6.0 - sqrt(2) < 5 and is culled, and everything below it with it
    nodes = [Node(Rectangle(1.0, 1.0, math.pi))]  # side sites point straight down
    nodes.append(Node(Rectangle(1.0, 1.0), parent=0, site=Site.LEFT))
    nodes.append(Node(Disc(0.25), parent=1, site=Site.TOP))
    nodes.append(Node(Disc(0.25), parent=0, site=Site.TOP))
    m = place(Blueprint(tuple(nodes), Limits(8, 20)))
    assert m.expressed == (0, 3)
    assert m.culled == (1, 2)


def test_small_disc_below_root_survives_when_above_the_margin() -> None:
    nodes = (Node(Rectangle(0.5, 0.5, math.pi)), Node(Disc(0.25), parent=0, site=Site.LEFT))
    m = place(Blueprint(nodes))
    # site at 6.75, disc centre 6.5: 6.5 - 0.25 >= 5 -> kept
    assert m.expressed == (0, 1)


@settings(max_examples=100, deadline=None)
@given(blueprints())
def test_culling_removes_whole_subtrees(bp: Blueprint) -> None:
    m = place(bp)
    culled = set(m.culled)
    assert set(m.expressed) | culled == set(range(len(bp)))
    assert 0 in m.expressed
    for i in culled:
        assert set(bp.subtree(i)) <= culled
    for p in m.modules:
        assert p.z - p.node.module.cull_margin >= CULL_HEIGHT
        if p.parent is not None:
            assert p.parent in m.expressed


@settings(max_examples=60, deadline=None)
@given(blueprints())
def test_placed_modules_are_the_dataclass_own(bp: Blueprint) -> None:
    # place builds PlacedModule through its slots (faster than the frozen __init__): the same
    # instances, still frozen
    for p in place(bp).modules:
        fields = {f.name: getattr(p, f.name) for f in dataclasses.fields(PlacedModule)}
        again = PlacedModule(**fields)
        assert type(p) is PlacedModule and p == again and repr(p) == repr(again) and hash(p) == hash(again)
        with pytest.raises(dataclasses.FrozenInstanceError):
            p.x = 0.0  # type: ignore[misc]
