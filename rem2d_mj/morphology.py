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
from dataclasses import dataclass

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


def _rotate(x: float, z: float, angle: float) -> tuple[float, float]:
    c, s = math.cos(angle), math.sin(angle)
    return c * x - s * z, s * x + c * z


def place(blueprint: Blueprint) -> Morphology:
    """Place every node of ``blueprint`` and cull the ones built below the terrain."""
    placed: dict[int, PlacedModule] = {}
    culled: list[int] = []
    root = blueprint.nodes[0]
    placed[0] = PlacedModule(
        index=0, node=root, parent=None, x=ROOT_X, z=ROOT_Z, angle=0.0,
        joint_x=ROOT_X, joint_z=ROOT_Z - root.module.half_height,
    )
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
        placed[i] = PlacedModule(
            index=i, node=node, parent=node.parent, x=cx, z=cz, angle=angle, joint_x=jx, joint_z=jz
        )
    return Morphology(blueprint, tuple(placed[k] for k in sorted(placed)), tuple(culled))
