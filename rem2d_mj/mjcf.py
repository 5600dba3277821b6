"""From placed modules and terrain to MuJoCo: an ``MjSpec`` built from the scene template.

The scene (options, defaults, materials, lights, the wall of death) is XML in
``mjcf_templates/scene.xml``. This module parses it once per process and adds the terrain twice:
as the ground the creatures touch, one box per straight run of the polyline with its top face on
the run (``terrain_{k}``, the original's chain of Box2D edges), and as the ground drawn, a
heightfield whose columns are exactly the terrain points (``terrain``, no contacts). A
heightfield alone would be the same surface, but MuJoCo collides with it prism by prism, and the
prisms' internal faces pushed resting modules sideways (a lone module dropped on the flat start
drifted by up to 0.5 m); the boxes have no internal faces on a straight run.

For each creature it copies that base spec and adds bodies, hinge joints and the joint motors
(:mod:`rem2d_mj.servo`): per joint a "clock" body ``m{i}_clock`` on the world with the joint
``m{i}_clock``, and the fixed tendon ``m{i}_servo`` (hinge minus clock) whose friction loss is
the motor's torque limit.

Everything in a creature's model that depends on the blueprint's values (rather than on its
structure) is in :func:`creature_parameters`; the evaluation's model cache writes exactly those
into a compiled model of the same structure.

Names come from :func:`names`: body ``m{i}`` (``i`` = blueprint index), geom ``m{i}_geom``, hinge
``m{i}_hinge``, root joints ``root_x``, ``root_z`` and ``root_rot`` (the names the episode reads
the root by, :data:`rem2d_mj.episode.ROOT_JOINTS`), plus ``terrain`` and ``wall``. Every creature
model can be written with :func:`to_xml` and re-loaded with ``mujoco.MjModel.from_xml_string``
(or opened in MuJoCo's viewer).
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple
from xml.etree import ElementTree

import mujoco
import numpy as np

from rem2d_mj.blueprint import N_TEMPLATES
from rem2d_mj.episode import ROOT_JOINTS
from rem2d_mj.modules import Disc, ModuleType, Rectangle
from rem2d_mj.morphology import Morphology
from rem2d_mj.terrain import Terrain, TerrainConfig, generate_terrain

__all__ = [
    "MODULE_THICKNESS",
    "CreatureParameters",
    "build_model",
    "build_spec",
    "creature_parameters",
    "names",
    "scene_timestep",
    "scene_xml_path",
    "to_xml",
]

MODULE_THICKNESS = 0.1  # m: half-thickness (along y) of the 2D modules' 3D geoms
TERRAIN_HALF_WIDTH = 1.0  # m: half-extent of the heightfield along y
TERRAIN_BASE = 1.0  # m: depth of the heightfield's solid base below its lowest point
GROUND_DEPTH = 0.5  # m: half-thickness of the ground boxes (below the surface; deeper than any step's travel)
VALLEY_OVERLAP = 0.2  # m: how far neighbouring ground boxes reach into each other at a valley
# the creature's trees (its root's and every clock's) never sleep: the scene enables MuJoCo's sleep
# flag only so that the static ground is posed once per MjData (mjcf_templates/scene.xml)
NEVER_SLEEP = mujoco.mjtSleepPolicy.mjSLEEP_NEVER
CLOCK_MASS = 1.0  # kg: a clock body's mass (it only turns about its own axis)
# kg m^2: a clock's inertia; the motor's reaction (<= 50 N m for 0.02 s) changes its speed by < 1e-3 rad/s
CLOCK_INERTIA = 1000.0
SCENE_FILE = "scene.xml"
DISC_QUAT = [math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0]  # a disc's cylinder: its axis (local z) along y


def scene_xml_path() -> Path:
    """The scene template: inside the installed package, or the checkout's ``mjcf_templates/``."""
    here = Path(__file__).resolve().parent
    for folder in (here / "mjcf_templates", here.parent / "mjcf_templates"):
        if (folder / SCENE_FILE).is_file():
            return folder / SCENE_FILE
    raise FileNotFoundError(f"{SCENE_FILE} not found next to {here}; is rem2d-mj installed correctly?")


@lru_cache(maxsize=1)
def scene_timestep() -> float:
    """The scene template's physics step (s): what ``SimConfig(timestep=None)`` simulates with."""
    return float(mujoco.MjSpec.from_file(str(scene_xml_path())).option.timestep)


def names(index: int) -> dict[str, str]:
    """Element names of the module built from blueprint node ``index``."""
    body = f"m{index}"
    return {
        "body": body,
        "geom": f"{body}_geom",
        "joint": f"{body}_hinge",
        "clock": f"{body}_clock",
        "servo": f"{body}_servo",
    }


def _quat(angle: float) -> list[float]:
    # planar angle (counter-clockwise in x-z as seen along +y) = rotation about -y
    return [math.cos(angle / 2), 0.0, -math.sin(angle / 2), 0.0]


@lru_cache(maxsize=8)
def _base_spec(terrain_config: TerrainConfig) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(scene_xml_path()))
    _add_terrain(spec, generate_terrain(terrain_config))
    return spec


def _add_terrain(spec: mujoco.MjSpec, terrain: Terrain) -> None:
    _add_ground(spec, terrain)
    _add_surface(spec, terrain)


def _add_ground(spec: mujoco.MjSpec, terrain: Terrain) -> None:
    """One box per straight run of the polyline, its top face on the run.

    At a valley (the polyline turns upwards) the two boxes are lengthened into each other, by up
    to ``VALLEY_OVERLAP``, below their neighbour's surface: otherwise a wedge between their end faces
    opens under the corner, and a module pressed into it meets the end faces' sideways normals.
    """
    ground = spec.find_default("terrain")
    corners = terrain.corners()
    runs = [
        (terrain.x[a], terrain.z[a], terrain.x[b], terrain.z[b]) for a,
        b in zip(corners[:-1], corners[1:], strict=True)
    ]
    angles = [math.atan2(zb - za, xb - xa) for xa, za, xb, zb in runs]
    lengths = [math.hypot(xb - xa, zb - za) for xa, za, xb, zb in runs]

    def overlap(k: int, j: int) -> float:  # how far run k reaches into its neighbour j at a valley
        if not 0 <= j < len(runs) or (angles[max(k, j)] - angles[min(k, j)]) <= 0.0:
            return 0.0
        return min(VALLEY_OVERLAP, 0.5 * lengths[j])

    for k, (xa, za, xb, zb) in enumerate(runs):
        angle = angles[k]
        ux, uz = math.cos(angle), math.sin(angle)  # along the run
        nx, nz = -uz, ux  # the run's upward normal
        back, ahead = overlap(k, k - 1), overlap(k, k + 1)
        half = (lengths[k] + back + ahead) / 2.0
        shift = (ahead - back) / 2.0
        geom = spec.worldbody.add_geom(default=ground)
        geom.name = f"terrain_{k}"
        geom.size = [half, TERRAIN_HALF_WIDTH, GROUND_DEPTH]
        geom.pos = [
            (xa + xb) / 2.0 + shift * ux - GROUND_DEPTH * nx,
            0.0,
            (za + zb) / 2.0 + shift * uz - GROUND_DEPTH * nz,
        ]
        geom.quat = _quat(angle)


def _add_surface(spec: mujoco.MjSpec, terrain: Terrain) -> None:
    """The drawn ground: a heightfield whose columns are the terrain points."""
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
    geom = spec.worldbody.add_geom(default=spec.find_default("terrain_surface"))
    geom.name = "terrain"
    geom.type = mujoco.mjtGeom.mjGEOM_HFIELD
    geom.hfieldname = "terrain"
    geom.pos = [terrain.x[0] + half_length, 0.0, zmin]


_TEMPLATE_MATERIALS = tuple(f"template{t}" for t in range(N_TEMPLATES))  # a template's material
# the columns of CreatureParameters.table: body pos, body quat, joint pos, mass, inertia, geom size
_POS, _QUAT, _JOINT, _MASS, _INERTIA, _SIZE, _COLUMNS = 0, 3, 7, 10, 11, 14, 17


class CreatureParameters(NamedTuple):
    """The values :func:`build_spec` gives the creature's elements: all that depends on the blueprint.

    One row per expressed module, in ``Morphology.modules`` order (the root first). The numeric
    fields are views into one array, ``table``.

    Attributes:
        body_pos: shape (n, 3): each body's position in its parent's frame (m).
        body_quat: shape (n, 4): each body's orientation in its parent's frame (the root's is
            the identity, which the spec leaves at its default).
        joint_pos: shape (n, 3): each hinge's anchor in its body's frame (m; the root's row is
            unused: its joints are at its centre).
        mass: shape (n,): kg.
        inertia: shape (n, 3): the diagonal inertia (kg m^2).
        geom_size: shape (n, 3): a box's half-extents, or a cylinder's radius, half-length, 0 (m).
        is_disc: shape (n,): whether the module is a disc (a cylinder geom turned by
            ``DISC_QUAT``) rather than a rectangle (a box).
        material: each geom's material.
        table: shape (n, 17), C-contiguous: the numeric fields side by side, in the order above
            (pos 3, quat 4, joint pos 3, mass 1, inertia 3, size 3).
    """

    body_pos: np.ndarray
    body_quat: np.ndarray
    joint_pos: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    geom_size: np.ndarray
    is_disc: np.ndarray
    material: tuple[str, ...]
    table: np.ndarray


def creature_parameters(morphology: Morphology) -> CreatureParameters:
    """The blueprint-dependent values of the creature of ``morphology`` (see :class:`CreatureParameters`)."""
    # this runs at every evaluation: one flat list of the rows
    frames: dict[int, tuple[float, float, float]] = {}
    flat: list[float] = []
    extend = flat.extend
    is_disc, material = [], []
    for placed in morphology.modules:
        module = placed.node.module
        parent = placed.parent
        if parent is None:
            extend((placed.x, 0.0, placed.z, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        else:
            px, pz, pangle = frames[parent]
            dx, dz = placed.x - px, placed.z - pz
            c, s = math.cos(-pangle), math.sin(-pangle)
            extend((c * dx - s * dz, 0.0, s * dx + c * dz, *_quat(placed.angle - pangle),
                    0.0, 0.0, -module.half_height))
        inertia = module.inertia
        if isinstance(module, Rectangle):
            extend((module.mass, inertia, inertia, inertia, module.width / 2, MODULE_THICKNESS,
                    module.height / 2))
            is_disc.append(False)
        else:
            assert isinstance(module, Disc)
            extend((module.mass, inertia, inertia, inertia, module.radius, MODULE_THICKNESS, 0.0))
            is_disc.append(True)
        template = placed.node.template
        material.append(_TEMPLATE_MATERIALS[template] if template is not None else module.type.value)
        frames[placed.index] = (placed.x, placed.z, placed.angle)
    table = np.array(flat, dtype=np.float64).reshape(len(is_disc), _COLUMNS)
    return CreatureParameters(
        table[:, _POS:_QUAT], table[:, _QUAT:_JOINT], table[:, _JOINT:_MASS], table[:, _MASS],
        table[:, _INERTIA:_SIZE], table[:, _SIZE:_COLUMNS], np.array(is_disc, dtype=bool), tuple(material),
        table,
    )


def build_spec(
    morphology: Morphology, terrain_config: TerrainConfig = TerrainConfig(), *, timestep: float | None = None
) -> mujoco.MjSpec:
    """A new ``MjSpec`` of the scene, the terrain and the creature of ``morphology``.

    ``timestep`` (s) replaces the template's physics step in the model's options; ``None`` keeps it.
    """
    spec = _base_spec(terrain_config).copy()
    if timestep is not None:
        spec.option.timestep = timestep
    module_class = spec.find_default("module")
    clock_class = spec.find_default("clock")
    servo_class = spec.find_default("servo")
    shape_class = {shape: spec.find_default(shape.value) for shape in ModuleType}
    bodies: dict[int, mujoco.MjsBody] = {}
    values = creature_parameters(morphology)
    for k, placed in enumerate(morphology.modules):
        n = names(placed.index)
        if placed.parent is None:
            body = spec.worldbody.add_body(default=module_class)
            body.sleep = NEVER_SLEEP
            body.pos = values.body_pos[k].tolist()
            root_x, root_z, root_rot = ROOT_JOINTS
            for name, axis in ((root_x, [1, 0, 0]), (root_z, [0, 0, 1])):
                joint = body.add_joint(default=module_class)
                joint.name, joint.type, joint.axis, joint.limited = name, mujoco.mjtJoint.mjJNT_SLIDE, axis, 0
            joint = body.add_joint(default=module_class)
            joint.name, joint.limited = root_rot, 0
        else:
            body = bodies[placed.parent].add_body(default=module_class)
            body.pos = values.body_pos[k].tolist()
            body.quat = values.body_quat[k].tolist()
            joint = body.add_joint(default=module_class)
            joint.name = n["joint"]
            joint.pos = values.joint_pos[k].tolist()
            _add_motor(spec, n, clock_class, servo_class)
        body.name = n["body"]
        body.mass = float(values.mass[k])
        body.inertia = values.inertia[k].tolist()
        body.explicitinertial = True
        body.ipos = [0.0, 0.0, 0.0]
        geom = body.add_geom(default=shape_class[placed.node.module.type])
        geom.name = n["geom"]
        geom.size = values.geom_size[k].tolist()
        if values.is_disc[k]:
            geom.quat = DISC_QUAT  # cylinder axis along y
        geom.material = values.material[k]
        bodies[placed.index] = body
    spec.nuserdata = len(morphology.modules) - 1  # the joint targets (rem2d_mj.servo)
    return spec


def _add_motor(
    spec: mujoco.MjSpec, n: dict[str, str], clock_class: mujoco.MjsDefault, servo_class: mujoco.MjsDefault
) -> None:
    """The clock body and the friction tendon that make the hinge ``n["joint"]`` a velocity motor."""
    clock = spec.worldbody.add_body(default=clock_class)
    clock.sleep = NEVER_SLEEP
    clock.name = n["clock"]
    clock.mass = CLOCK_MASS
    clock.inertia = [CLOCK_INERTIA] * 3
    clock.explicitinertial = True
    clock.ipos = [0.0, 0.0, 0.0]  # (the XML writer leaves out an inertial without a position)
    joint = clock.add_joint(default=clock_class)
    joint.name = n["clock"]
    tendon = spec.add_tendon(default=servo_class)
    tendon.name = n["servo"]
    tendon.wrap_joint(n["joint"], 1.0)
    tendon.wrap_joint(n["clock"], -1.0)


def build_model(
    morphology: Morphology, terrain_config: TerrainConfig = TerrainConfig(), *, timestep: float | None = None
) -> mujoco.MjModel:
    """Compile the creature of ``morphology`` on the terrain of ``terrain_config``."""
    return build_spec(morphology, terrain_config, timestep=timestep).compile()


def to_xml(spec: mujoco.MjSpec) -> str:
    """The MJCF text of ``spec`` with every number at full precision.

    ``MjSpec.to_xml`` writes numbers with 6 significant digits, so a creature reloaded from its
    XML is not the one that was simulated (positions off by up to 1e-5 m, enough to change a
    chaotic gait's fitness). Here each numeric attribute it wrote is replaced by the shortest
    decimal that reads back as the spec's own double (as many values as MuJoCo wrote, so its
    abbreviations keep their meaning); the XML then compiles to exactly the spec's model.
    """
    root = ElementTree.fromstring(spec.to_xml())
    _exact_numbers(root, spec)
    ElementTree.indent(root, space="  ")
    return ElementTree.tostring(root, encoding="unicode") + "\n"


# XML attribute -> MjSpec field, where the names differ (same name otherwise)
_SPEC_FIELD = {
    "solreflimit": "solref_limit",
    "solimplimit": "solimp_limit",
    "solreffriction": "solref_friction",
    "solimpfriction": "solimp_friction",
    "elevation": "userdata",
}
_POSE_DEFAULTS = {
    tag: (("pos", np.zeros(3)), ("quat", np.array([1.0, 0.0, 0.0, 0.0]))) for tag in ("body", "geom")
}
_DIRECTIONS = ("dir", "axis")  # attributes MuJoCo normalises (the raw spec value means the same)
_INERTIAL_FIELD = {"pos": "ipos", "quat": "iquat", "mass": "mass", "diaginertia": "inertia"}


def _all_close(a: list[float], b: list[float], tolerance: float = 1e-5) -> bool:
    """``np.allclose(a, b, rtol=tolerance, atol=tolerance)`` on two lists of floats, in plain Python
    (numpy's costs more than the comparison on a few numbers; a few thousand per model here)."""
    return all(x == y or abs(x - y) <= tolerance + tolerance * abs(y) for x, y in zip(a, b, strict=True))


def _exact_numbers(root: ElementTree.Element, spec: mujoco.MjSpec) -> None:
    lookup = {
        "body": spec.body, "geom": spec.geom, "joint": spec.joint, "fixed": spec.tendon,
        "hfield": spec.hfield, "numeric": spec.numeric, "light": spec.light,
    }

    def patch(element: ElementTree.Element, obj: object, fields: dict[str, str] | None = None) -> None:
        for attr, text in element.attrib.items():
            name = fields.get(attr) if fields is not None else _SPEC_FIELD.get(attr, attr)
            if name is None or not hasattr(obj, name):
                continue
            value = getattr(obj, name)
            parts = text.split()
            try:
                written = [float(p) for p in parts]
            except ValueError:
                continue
            exact = np.atleast_1d(np.asarray(value, dtype=np.float64)) if not isinstance(value, str) else None
            if exact is None or exact.size < len(written):
                continue
            compared = exact[: len(written)]
            if attr in _DIRECTIONS and np.linalg.norm(compared) > 0:  # written normalised
                compared = compared / np.linalg.norm(compared)
            if not _all_close(compared.tolist(), written):
                continue  # not the field that was written (or not a number): leave it
            values = exact[: len(written)].tolist()
            if any(p.lstrip("-").isdigit() for p in parts) and values == written:
                continue  # integers, written exactly
            element.set(attr, " ".join(repr(v) for v in values))

    def walk(element: ElementTree.Element, default_class: str | None) -> None:
        tag = element.tag
        if tag == "default":
            default_class = element.get("class", "main")
        elif default_class is not None and tag in (
            "geom", "joint", "tendon", "site", "mesh", "material", "pair"
        ):
            patch(element, getattr(spec.find_default(default_class), tag))
        elif tag == "option":
            patch(element, spec.option)
        elif tag in lookup and element.get("name"):
            obj = lookup[tag](element.get("name"))
            for attr, identity in _POSE_DEFAULTS.get(tag, ()):
                # MuJoCo leaves out a pose that rounds to the identity (a 1e-200 tilt); put it back
                value = np.asarray(getattr(obj, attr), dtype=np.float64)
                if attr not in element.attrib and not np.array_equal(value, identity):
                    element.set(attr, " ".join(repr(float(v)) for v in value))
            patch(element, obj)
            if tag == "body":
                for child in element:
                    if child.tag == "inertial":
                        patch(child, lookup["body"](element.get("name")), _INERTIAL_FIELD)
        for child in element:
            walk(child, default_class)

    walk(root, None)
