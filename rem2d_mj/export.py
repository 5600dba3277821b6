"""A creature as a triangle mesh: its expressed modules in the build pose, written as GLB or STL.

Each expressed module becomes the solid of its MJCF geom (:mod:`rem2d_mj.mjcf`): a rectangle a box
of ``width`` x ``2 MODULE_THICKNESS`` x ``height``, a disc a cylinder of ``radius`` and length
``2 MODULE_THICKNESS`` along y. It sits where :func:`rem2d_mj.morphology.place` builds it, in the
world frame of the simulation (metres, x forward, z up; the root's centre at (5, 0, 7)), so the
mesh lines up with the creature's MJCF model. Culled modules are left out, as in the model.

The format follows the file's suffix. GLB keeps one node per module, named like its MJCF body
(``m{i}``, ``i`` the blueprint index, with geometry ``m{i}_geom``) and coloured like its MJCF
material (viridis by template index, read from the scene template); as glTF specifies, y is up
in the file (the simulation's z; its y becomes -z), so viewers show the creature standing. STL
has no names or colours and keeps the simulation's frame (z up, as slicers expect). Modules
overlap at their joints (each child's bottom point lies on its parent's site), so their solids
summed are not a closed surface: the STL is their union by default (manifold3d's boolean
engine through trimesh), a watertight mesh whose volume is that of the creature; with
``union=False`` it is the modules' solids side by side, as GLB keeps them.
"""

from __future__ import annotations

import math
import os
from functools import lru_cache
from pathlib import Path
from typing import Final, cast

import mujoco
import numpy as np
import trimesh

from rem2d_mj.atomic import atomic_path
from rem2d_mj.blueprint import Blueprint
from rem2d_mj.errors import RenderError
from rem2d_mj.mjcf import MODULE_THICKNESS, names, scene_xml_path
from rem2d_mj.modules import Disc, Rectangle
from rem2d_mj.morphology import PlacedModule, place

__all__ = [
    "DISC_SECTIONS",
    "MESH_FORMATS",
    "Z_UP_TO_Y_UP",
    "creature_scene",
    "creature_solid",
    "export_mesh",
    "mesh_format",
    "module_mesh",
]

DISC_SECTIONS = 64  # facets around a disc's rim: its volume is 0.16 % below the true cylinder's
MESH_FORMATS = {".glb": "glb", ".stl": "stl"}  # file suffix -> trimesh file type
_DISC_AXIS_TO_Y = np.array(  # trimesh's cylinders lie along z; a disc's axis is y
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
Z_UP_TO_Y_UP = np.array(  # the simulation's frame (z up) to glTF's (y up): (x, y, z) -> (x, z, -y)
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
BOOLEAN_ENGINE: Final = "manifold"  # trimesh's engine for the STL union (the manifold3d package)


@lru_cache(maxsize=1)
def _material_colours() -> dict[str, tuple[int, ...]]:
    """The scene template's material colours as 8-bit RGBA, by material name."""
    spec = mujoco.MjSpec.from_file(str(scene_xml_path()))
    return {m.name: tuple(round(255 * float(c)) for c in m.rgba) for m in spec.materials}


def _pose(placed: PlacedModule) -> np.ndarray:
    """The 4 x 4 world transform of a module's centre (its planar angle turns x towards z)."""
    c, s = math.cos(placed.angle), math.sin(placed.angle)
    return np.array(
        [[c, 0.0, -s, placed.x], [0.0, 1.0, 0.0, 0.0], [s, 0.0, c, placed.z], [0.0, 0.0, 0.0, 1.0]]
    )


def module_mesh(placed: PlacedModule) -> trimesh.Trimesh:
    """The solid of one placed module in its module frame (centre at the origin), coloured.

    The colour is the module's MJCF material: ``template{t}`` for template index ``t``, else the
    neutral colour of its shape.
    """
    module = placed.node.module
    if isinstance(module, Rectangle):
        mesh = trimesh.creation.box(extents=(module.width, 2.0 * MODULE_THICKNESS, module.height))
    else:
        assert isinstance(module, Disc)
        mesh = trimesh.creation.cylinder(
            radius=module.radius, height=2.0 * MODULE_THICKNESS, sections=DISC_SECTIONS
        )
        mesh.apply_transform(_DISC_AXIS_TO_Y)
    template = placed.node.template
    material = f"template{template}" if template is not None else module.type.value
    mesh.visual.face_colors = _material_colours()[material]
    return mesh


def creature_scene(blueprint: Blueprint, *, y_up: bool = False) -> trimesh.Scene:
    """The expressed modules of ``blueprint`` in the build pose, one named, coloured node each.

    In the simulation's frame (z up), or glTF's (y up) with ``y_up``.
    """
    scene = trimesh.Scene()
    frame = Z_UP_TO_Y_UP if y_up else np.eye(4)
    for placed in place(blueprint).modules:
        n = names(placed.index)
        scene.add_geometry(
            module_mesh(placed), node_name=n["body"], geom_name=n["geom"], transform=frame @ _pose(placed)
        )
    return scene


def creature_solid(blueprint: Blueprint, *, union: bool = True) -> trimesh.Trimesh:
    """``blueprint``'s expressed modules in the build pose as one mesh (the simulation's frame, z up).

    With ``union`` (the default) it is their boolean union, watertight; modules that meet only at
    a joint's point stay separate shells of it. Without, the modules' solids side by side.
    """
    solids = [module_mesh(p).apply_transform(_pose(p)) for p in place(blueprint).modules]
    if union and len(solids) > 1:
        return cast(trimesh.Trimesh, trimesh.boolean.union(solids, engine=BOOLEAN_ENGINE))
    return cast(trimesh.Trimesh, trimesh.util.concatenate(solids))


def mesh_format(path: str | os.PathLike[str]) -> str:
    """The trimesh file type for ``path``'s suffix; :class:`RenderError` if it is neither .glb nor .stl."""
    path = Path(path)
    file_type = MESH_FORMATS.get(path.suffix.lower())
    if file_type is None:
        raise RenderError(f"{path}: unknown mesh format {path.suffix!r}; use .glb or .stl")
    return file_type


def export_mesh(blueprint: Blueprint, path: str | os.PathLike[str], *, union: bool = True) -> None:
    """Write ``blueprint``'s expressed modules in the build pose to ``path`` (atomically).

    Args:
        blueprint: the creature.
        path: a ``.glb`` (named, coloured nodes, y up) or ``.stl`` (one uncoloured mesh, z up) file.
        union: for STL, write the modules' union (watertight); ``False`` writes their solids as
            they are, overlapping at the joints. GLB always keeps one solid per module.

    Raises:
        RenderError: the suffix is neither ``.glb`` nor ``.stl``.
    """
    path = Path(path)
    if mesh_format(path) == "stl":
        data = creature_solid(blueprint, union=union).export(file_obj=None, file_type="stl")
    else:
        data = creature_scene(blueprint, y_up=True).export(file_type="glb")
    with atomic_path(path) as tmp:
        tmp.write_bytes(cast(bytes, data))
