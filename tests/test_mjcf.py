"""The MJCF generator: named elements, XML that reloads, planar joints, no module-module contacts."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
from hypothesis import given, settings

from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.controller import SineController
from rem2d_mj.evaluation import evaluate, prepare
from rem2d_mj.mjcf import build_spec, scene_xml_path
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.morphology import place
from rem2d_mj.servo import Servo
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
    assert bodies[1:] == ["wall", "m0", "m1", "m2", "m1_clock", "m2_clock"]
    assert None not in _names(model, mujoco.mjtObj.mjOBJ_GEOM, model.ngeom)
    assert _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt) == [
        "root_x", "root_z", "root_rot", "m1_hinge", "m2_hinge", "m1_clock", "m2_clock"
    ]
    assert _names(model, mujoco.mjtObj.mjOBJ_TENDON, model.ntendon) == ["m1_servo", "m2_servo"]
    assert model.nu == 0  # the motors are constraints (rem2d_mj.servo), not actuators
    assert model.geom("terrain").type == mujoco.mjtGeom.mjGEOM_HFIELD


def test_xml_reloads_from_a_file(tmp_path: Path) -> None:
    path = tmp_path / "creature.xml"
    path.write_text(build_spec(place(THREE)).to_xml())
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nbody == 7 and model.ntendon == 2
    assert np.allclose(model.body_mass[2:5], [0.6, math.pi * 0.09, 0.45], atol=1e-5)


def test_planar_joints_limits_and_motors() -> None:
    model = prepare(THREE).model
    hinge = model.joint("m1_hinge")
    assert np.allclose(hinge.range, [-math.pi / 2, math.pi / 2])
    assert np.allclose(model.jnt_axis[model.joint("m1_hinge").id], [0, -1, 0])
    assert model.jnt_type[model.joint("root_x").id] == mujoco.mjtJoint.mjJNT_SLIDE
    servo = model.tendon("m1_servo")
    assert model.tendon_frictionloss[servo.id] == 50.0  # the original's maximum motor torque
    adr = model.tendon_adr[servo.id]
    assert [model.wrap_objid[adr], model.wrap_objid[adr + 1]] == [hinge.id, model.joint("m1_clock").id]
    assert list(model.wrap_prm[adr : adr + 2]) == [1.0, -1.0]
    assert model.body("m1_clock").parentid[0] == 0  # on the world: its reaction never reaches the creature
    assert model.opt.gravity[2] == -10 and model.opt.timestep == 0.02


def test_ground_boxes_and_drawn_heightfield_follow_the_terrain_polyline() -> None:
    model = prepare(THREE).model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    terrain = generate_terrain()
    xs = np.linspace(0.01, terrain.length - 0.01, 400)
    geomid = np.zeros(1, dtype=np.int32)
    for group in (0, 3):  # 0: the drawn heightfield, 3: the ground boxes the creature touches
        groups = np.zeros(6, dtype=np.uint8)
        groups[group] = 1
        ray_z = [
            40.0 - mujoco.mj_ray(
                model, data, np.array([x, 0.0, 40.0]), np.array([0.0, 0.0, -1.0]), groups, 1, -1, geomid
            )
            for x in xs
        ]
        assert np.allclose(ray_z, np.interp(xs, terrain.x, terrain.z), atol=1e-4 if group == 0 else 1e-9)
    boxes = [i for i in range(model.ngeom) if model.geom(i).name.startswith("terrain_")]
    assert len(boxes) == len(terrain.corners()) - 1  # one per straight run: the flat start is one box
    assert all(
        model.geom_contype[i] == 1 for i in boxes
    ) and model.geom_contype[model.geom("terrain").id] == 0


def test_lone_modules_rest_flat_on_the_start() -> None:
    # dropped from the start height with a still controller, every lone module lands flat, stays
    # where it fell and scores 5.0 (the original: exactly 5.0); a heightfield pushed some sideways
    shapes = [
        Rectangle(w, h) for w in (0.5, 0.75, 1.0) for h in (0.5, 0.76, 1.0)
    ] + [Disc(r) for r in (0.25, 0.375, 0.5)]
    for shape in shapes:
        bp = Blueprint((Node(shape),))
        model = prepare(bp).model
        data = mujoco.MjData(model)
        mujoco.mj_step(model, data, nstep=300)
        assert abs(data.qpos[0]) < 1e-3 and abs(data.qpos[2]) < 0.01, shape
        assert abs(evaluate(bp).fitness - 5.0) < 1e-3, shape


def test_template_is_in_the_scene_folder() -> None:
    assert scene_xml_path().parent.name == "mjcf_templates"


@settings(max_examples=25, deadline=None)
@given(blueprints(max_modules=12))
def test_no_module_module_contacts(bp: Blueprint) -> None:
    prepared = prepare(bp)
    model = prepared.model
    data = mujoco.MjData(model)
    ground = {i for i in range(model.ngeom) if model.geom(i).name.startswith("terrain_")}
    module_geoms = {model.geom(f"m{i}_geom").id for i in prepared.morphology.expressed}
    servo = Servo.of(model)
    targets = prepared.targets(1, 100)
    for k in range(100):
        servo.drive(data, targets[k])
        mujoco.mj_step(model, data)
        for c in data.contact[: data.ncon]:
            pair = {int(c.geom1), int(c.geom2)}
            assert len(pair & ground) == 1 and len(pair & module_geoms) == 1
