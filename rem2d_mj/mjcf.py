"""From placed modules and terrain to MuJoCo: an ``MjSpec`` built from the scene template.

The scene (options, defaults, materials, lights, the wall of death) is XML in
``mjcf_templates/scene.xml``. This module parses it once per process, adds the terrain as a
heightfield whose columns are exactly the terrain points (so its surface is the original's
polyline), and for each creature copies that base spec and adds bodies, joints and actuators.

Names come from :func:`names`: body ``m{i}`` (``i`` = blueprint index), geom ``m{i}_geom``, hinge
and actuator ``m{i}_hinge``, root joints ``root_x``, ``root_z`` and ``root_rot``, plus
``terrain`` and ``wall``. Every creature model can be written with :func:`to_xml` and re-loaded
with ``mujoco.MjModel.from_xml_string`` (or opened in MuJoCo's viewer).
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from rem2d_mj.modules import Disc, Rectangle
from rem2d_mj.morphology import Morphology
from rem2d_mj.terrain import Terrain, TerrainConfig, generate_terrain

__all__ = ["MODULE_THICKNESS", "build_model", "build_spec", "names", "scene_xml_path", "to_xml"]

MODULE_THICKNESS = 0.1  # m: half-thickness (along y) of the 2D modules' 3D geoms
TERRAIN_HALF_WIDTH = 1.0  # m: half-extent of the heightfield along y
TERRAIN_BASE = 1.0  # m: depth of the heightfield's solid base below its lowest point
SCENE_FILE = "scene.xml"


def scene_xml_path() -> Path:
    """The scene template: inside the installed package, or the checkout's ``mjcf_templates/``."""
    here = Path(__file__).resolve().parent
    for folder in (here / "mjcf_templates", here.parent / "mjcf_templates"):
        if (folder / SCENE_FILE).is_file():
            return folder / SCENE_FILE
    raise FileNotFoundError(f"{SCENE_FILE} not found next to {here}; is rem2d-mj installed correctly?")


def names(index: int) -> dict[str, str]:
    """Element names of the module built from blueprint node ``index``."""
    body = f"m{index}"
    return {"body": body, "geom": f"{body}_geom", "joint": f"{body}_hinge", "actuator": f"{body}_hinge"}


def _quat(angle: float) -> list[float]:
    # planar angle (counter-clockwise in x-z as seen along +y) = rotation about -y
    return [math.cos(angle / 2), 0.0, -math.sin(angle / 2), 0.0]


@lru_cache(maxsize=8)
def _base_spec(terrain_config: TerrainConfig) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(scene_xml_path()))
    _add_terrain(spec, generate_terrain(terrain_config))
    return spec


def _add_terrain(spec: mujoco.MjSpec, terrain: Terrain) -> None:
    z = np.asarray(terrain.z)
    zmin, zmax = float(z.min()), float(z.max())
    span = max(zmax - zmin, 1e-6)
    hfield = spec.add_hfield()
    hfield.name = "terrain"
    hfield.nrow = 2
    hfield.ncol = len(z)
    half_length = (terrain.x[-1] - terrain.x[0]) / 2.0
    hfield.size = [half_length, TERRAIN_HALF_WIDTH, span, TERRAIN_BASE]
    hfield.userdata = list(np.tile((z - zmin) / span, 2))
    geom = spec.worldbody.add_geom(default=spec.find_default("terrain"))
    geom.name = "terrain"
    geom.type = mujoco.mjtGeom.mjGEOM_HFIELD
    geom.hfieldname = "terrain"
    geom.pos = [terrain.x[0] + half_length, 0.0, zmin]


def build_spec(morphology: Morphology, terrain_config: TerrainConfig = TerrainConfig()) -> mujoco.MjSpec:
    """A new ``MjSpec`` of the scene, the terrain and the creature of ``morphology``."""
    spec = _base_spec(terrain_config).copy()
    module_class = spec.find_default("module")
    bodies: dict[int, tuple[mujoco.MjsBody, float, float, float]] = {}
    for placed in morphology.modules:
        n = names(placed.index)
        if placed.parent is None:
            body = spec.worldbody.add_body(default=module_class)
            body.pos = [placed.x, 0.0, placed.z]
            for name, axis in (("root_x", [1, 0, 0]), ("root_z", [0, 0, 1])):
                joint = body.add_joint(default=module_class)
                joint.name, joint.type, joint.axis, joint.limited = name, mujoco.mjtJoint.mjJNT_SLIDE, axis, 0
                joint.armature = 0.0
            joint = body.add_joint(default=module_class)
            joint.name, joint.limited, joint.armature = "root_rot", 0, 0.0
        else:
            parent_body, px, pz, pangle = bodies[placed.parent]
            dx, dz = placed.x - px, placed.z - pz
            c, s = math.cos(-pangle), math.sin(-pangle)
            body = parent_body.add_body(default=module_class)
            body.pos = [c * dx - s * dz, 0.0, s * dx + c * dz]
            body.quat = _quat(placed.angle - pangle)
            joint = body.add_joint(default=module_class)
            joint.name = n["joint"]
            joint.pos = [0.0, 0.0, -placed.node.module.half_height]
            actuator = spec.add_actuator(default=module_class)
            actuator.name = n["actuator"]
            actuator.target = n["joint"]
            actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
        body.name = n["body"]
        module = placed.node.module
        body.mass = module.mass
        body.inertia = [module.inertia] * 3
        body.explicitinertial = True
        body.ipos = [0.0, 0.0, 0.0]
        geom = body.add_geom(default=module_class)
        geom.name = n["geom"]
        if isinstance(module, Rectangle):
            geom.type = mujoco.mjtGeom.mjGEOM_BOX
            geom.size = [module.width / 2, MODULE_THICKNESS, module.height / 2]
        else:
            assert isinstance(module, Disc)
            geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
            geom.size = [module.radius, MODULE_THICKNESS, 0.0]
            geom.quat = [math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0]  # cylinder axis along y
        template = placed.node.template
        geom.material = f"template{template}" if template is not None else module.type.value
        bodies[placed.index] = (body, placed.x, placed.z, placed.angle)
    return spec


def build_model(morphology: Morphology, terrain_config: TerrainConfig = TerrainConfig()) -> mujoco.MjModel:
    """Compile the creature of ``morphology`` on the terrain of ``terrain_config``."""
    return build_spec(morphology, terrain_config).compile()


def to_xml(spec: mujoco.MjSpec) -> str:
    """The MJCF text of ``spec`` (compiling it first if needed)."""
    return spec.to_xml()
