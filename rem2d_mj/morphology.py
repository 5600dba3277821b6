"""From a blueprint to placed modules: build poses, joint anchors and culling (numpy only).

The root is built at (ROOT_X, ROOT_Z) with angle 0. A child's bottom point (local -y extreme in
the original, local -z here) touches its parent's site and the child is turned along the site's
ray, so its local up axis points outward. A module whose build position is "below the terrain" is
not built, and neither is anything below it in the tree. The test is the original's: a rectangle
is culled when ``z_centre - sqrt(w^2 + h^2) < CULL_HEIGHT``, a disc when ``z_centre - r <
CULL_HEIGHT``, with the fixed start height 5.0 (the ground is flat at 5.0 for x <= 9.33 m).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields

from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.terrain import HEIGHT

__all__ = ["CULL_HEIGHT", "Morphology", "PlacedModule", "ROOT_X", "ROOT_Z", "place"]

ROOT_X = 5.0  # m: the original's root position
ROOT_Z = HEIGHT + 2.0  # m: 7.0, two metres above the flat start
CULL_HEIGHT = HEIGHT  # m: the original culls against the constant terrain height


@dataclass(frozen=True, slots=True, kw_only=True)
class PlacedModule:
    """A blueprint node in its build pose (world frame, x–z plane)."""

    index: int  # index of the node in the blueprint
    node: Node
    parent: int | None  # index (in the blueprint) of the parent, None for the root
    x: float
    z: float
    angle: float  # rad, counter-clockwise in the x–z plane
    joint_x: float  # the site where it hangs from its parent (= its bottom point)
    joint_z: float


@dataclass(frozen=True, slots=True)
class Morphology:
    """The expressed modules of a blueprint (parents first) and the indices that were culled."""

    blueprint: Blueprint
    modules: tuple[PlacedModule, ...]
    culled: tuple[int, ...]

    @property
    def expressed(self) -> tuple[int, ...]:
        """Blueprint indices of the modules that are built."""
        return tuple(m.index for m in self.modules)


def _placed_maker() -> Callable[[int, Node, int | None, float, float, float, float, float], PlacedModule]:
    """A positional maker of :class:`PlacedModule` for :func:`place` (a frozen dataclass's
    ``__init__`` sets each field through ``object.__setattr__``: ~4 us a module, ~1.5 us here,
    writing the slots through their descriptors); the instance is the dataclass's own."""
    setters = tuple(getattr(PlacedModule, f.name).__set__ for f in fields(PlacedModule))
    set_index, set_node, set_parent, set_x, set_z, set_angle, set_joint_x, set_joint_z = setters
    new = object.__new__

    def make(
        index: int, node: Node, parent: int | None, x: float, z: float, angle: float,
        joint_x: float, joint_z: float,
    ) -> PlacedModule:
        placed = new(PlacedModule)
        set_index(placed, index)
        set_node(placed, node)
        set_parent(placed, parent)
        set_x(placed, x)
        set_z(placed, z)
        set_angle(placed, angle)
        set_joint_x(placed, joint_x)
        set_joint_z(placed, joint_z)
        return placed

    return make


_placed = _placed_maker()


def _rotate(x: float, z: float, angle: float) -> tuple[float, float]:
    c, s = math.cos(angle), math.sin(angle)
    return c * x - s * z, s * x + c * z


def place(blueprint: Blueprint) -> Morphology:
    """Place every node of ``blueprint`` and cull the ones built below the terrain."""
    placed: dict[int, PlacedModule] = {}
    culled: list[int] = []
    root = blueprint.nodes[0]
    placed[0] = _placed(0, root, None, ROOT_X, ROOT_Z, 0.0, ROOT_X, ROOT_Z - root.module.half_height)
    for i in range(1, len(blueprint)):
        node = blueprint.nodes[i]
        parent = placed.get(node.parent)  # type: ignore[arg-type]
        if parent is None:  # an ancestor was culled
            culled.append(i)
            continue
        sx, sz, turn = parent.node.module.site(node.site)  # type: ignore[arg-type]
        dx, dz = _rotate(sx, sz, parent.angle)
        jx, jz = parent.x + dx, parent.z + dz
        angle = parent.angle + turn
        ux, uz = -math.sin(angle), math.cos(angle)  # the child's local up axis
        h = node.module.half_height
        cx, cz = jx + h * ux, jz + h * uz
        if cz - node.module.cull_margin < CULL_HEIGHT:
            culled.append(i)
            continue
        placed[i] = _placed(i, node, node.parent, cx, cz, angle, jx, jz)
    return Morphology(blueprint, tuple(placed[k] for k in sorted(placed)), tuple(culled))
