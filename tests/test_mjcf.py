"""The MJCF generator: named elements, XML that reloads, planar joints, no module-module contacts."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
from hypothesis import given, settings

from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.controller import SineController
from rem2d_mj.evaluation import prepare
from rem2d_mj.mjcf import build_spec, scene_xml_path
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.morphology import place
from rem2d_mj.terrain import generate_terrain
from tests.strategies import blueprints

THREE = Blueprint(
    (
        Node(Rectangle(0.6, 1.0), template=0),
        Node(Disc(0.3), SineController(1.0, 0.0, 4.0, 0.0), parent=0, site=Site.LEFT, template=5),
        Node(Rectangle(0.9, 0.5), SineController(1.0, 0.5, 4.0, 0.3), parent=0, site=Site.TOP),
    )
)


def _names(model: mujoco.MjModel, obj: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(model, obj, i) for i in range(n)]


def test_every_element_is_named_and_names_match() -> None:
    model = prepare(THREE).model
    bodies = _names(model, mujoco.mjtObj.mjOBJ_BODY, model.nbody)
    assert bodies[1:] == ["wall", "m0", "m1", "m2"]
    assert None not in _names(model, mujoco.mjtObj.mjOBJ_GEOM, model.ngeom)
    assert _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt) == ["root_x", "root_z", "root_rot", "m1_hinge", "m2_hinge"]
    assert _names(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu) == ["m1_hinge", "m2_hinge"]
    assert model.geom("terrain").type == mujoco.mjtGeom.mjGEOM_HFIELD


def test_xml_reloads_from_a_file(tmp_path: Path) -> None:
    path = tmp_path / "creature.xml"
    path.write_text(build_spec(place(THREE)).to_xml())
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nbody == 5 and model.nu == 2
    assert np.allclose(model.body_mass[2:], [0.6, math.pi * 0.09, 0.45], atol=1e-5)


def test_planar_joints_limits_and_servo() -> None:
    model = prepare(THREE).model
    hinge = model.joint("m1_hinge")
    assert np.allclose(hinge.range, [-math.pi / 2, math.pi / 2])
    assert np.allclose(model.jnt_axis[model.joint("m1_hinge").id], [0, -1, 0])
    assert model.jnt_type[model.joint("root_x").id] == mujoco.mjtJoint.mjJNT_SLIDE
    act = model.actuator("m1_hinge")
    assert np.allclose(act.forcerange, [-50, 50])
    kp, kv = act.gainprm[0], -act.biasprm[2]
    assert kp / kv == np.float64(1.9)  # force = kv (1.9 (target - q) - qdot): the original's servo law
    assert model.opt.gravity[2] == -10


def test_heightfield_follows_the_terrain_polyline() -> None:
    model = prepare(THREE).model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    terrain = generate_terrain()
    xs = np.linspace(0.5, terrain.length - 0.5, 60)
    ray_z = []
    geomid = np.zeros(1, dtype=np.int32)
    for x in xs:
        d = mujoco.mj_ray(model, data, np.array([x, 0.0, 40.0]), np.array([0.0, 0.0, -1.0]),
                          np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8), 1, -1, geomid)
        ray_z.append(40.0 - d)
    assert np.allclose(ray_z, np.interp(xs, terrain.x, terrain.z), atol=1e-4)


def test_template_is_in_the_scene_folder() -> None:
    assert scene_xml_path().parent.name == "mjcf_templates"


@settings(max_examples=25, deadline=None)
@given(blueprints(max_modules=12))
def test_no_module_module_contacts(bp: Blueprint) -> None:
    prepared = prepare(bp)
    model = prepared.model
    data = mujoco.MjData(model)
    terrain = model.geom("terrain").id
    module_geoms = {model.geom(f"m{i}_geom").id for i in prepared.morphology.expressed}
    targets = prepared.targets(1, 100)
    for k in range(100):
        data.ctrl[:] = targets[k]
        mujoco.mj_step(model, data, nstep=2)
        for c in data.contact[: data.ncon]:
            pair = {int(c.geom1), int(c.geom2)}
            assert terrain in pair and len(pair & module_geoms) == 1
