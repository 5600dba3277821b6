"""Where rem2d-mj and the original part in flight (a study, not a test; docs/fidelity.md).

A vertical chain of 1, 2, 3, 5 and 7 boxes (1 x 0.8 m) on a 1 m root, every joint driven by
A = 1 rad, D = 1 rad, 5 rad/s (the motors saturate), free in the air for its first 13 control
steps. The root's angle after 13 steps is printed for:

* rem2d-mj as it is (MuJoCo's reduced coordinates, one 0.02 s step per control step);
* rem2d-mj with Box2D's position step emulated after each MuJoCo step: every module's centre and
  angle integrated along a straight chord from the step's start with its new velocity (Box2D
  integrates each body on its own), then Box2D's nonlinear Gauss-Seidel projection of the joint
  anchors (its revolute joint's position solver: up to 60 passes, stopping once every anchor is
  within 0.005 m), then the pose read back as root pose and joint angles; velocities unchanged.
  Joint limits and contacts are left out (nothing touches in these 13 steps). A slow Python
  prototype, for the study only;
* the original, when ``--original DIR --original-python PY`` are given, at its own step and with
  its step split in four.

Usage: python scripts/box2d_position_step_study.py [--original DIR --original-python PY]
"""

from __future__ import annotations

import argparse
import math
import sys

import mujoco
import numpy as np

from rem2d_mj import Blueprint, Node, Rectangle, SineController, Site, prepare
from rem2d_mj.episode import Root
from rem2d_mj.evaluation import evaluate
from rem2d_mj.mjcf import names
from rem2d_mj.servo import Servo

STEPS = 13  # control steps, all in the air
CHAINS = (1, 2, 3, 5, 7)  # joints
NGS_PASSES = 60  # Box2D's position iterations
LINEAR_SLOP = 0.005  # m: Box2D stops projecting once every anchor is this close


def chain(joints: int) -> Blueprint:
    """A vertical chain of ``joints`` boxes on a 1 m root, every motor saturating."""
    nodes = [Node(Rectangle(1.0, 1.0))] + [
        Node(
            Rectangle(1.0, 0.8), SineController(1.0, 1.0, 5.0, 1.0), parent=i, site=Site.TOP
        ) for i in range(joints)
    ]
    return Blueprint(tuple(nodes))


def _rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


class Box2DPositionStep:
    """Box2D's position update (chord integration + joint-anchor projection) for one creature."""

    def __init__(self, prepared) -> None:
        self.model = model = prepared.model
        self.modules = modules = prepared.morphology.modules
        order = {pm.index: k for k, pm in enumerate(modules)}
        self.body = [model.body(names(pm.index)["body"]).id for pm in modules]
        self.parent = [None if pm.parent is None else order[pm.parent] for pm in modules]
        self.inv_mass = [1.0 / pm.node.module.mass for pm in modules]
        self.inv_inertia = [1.0 / pm.node.module.inertia for pm in modules]
        self.anchor_parent, self.anchor_child = [None], [None]  # in each body's own frame (x, z)
        for k, pm in enumerate(modules[1:], start=1):
            parent = modules[self.parent[k]]
            offset = np.array([pm.joint_x - parent.x, pm.joint_z - parent.z])
            self.anchor_parent.append(_rot(-parent.angle) @ offset)
            self.anchor_child.append(np.array([0.0, -pm.node.module.half_height]))
        self.build_angle = [pm.angle for pm in modules]
        self.hinge_qpos = Servo.of(model).hinge_qpos
        self.root_qpos = Root(model, mujoco.MjData(model)).qpos  # x slide, z slide, hinge
        self.scratch = mujoco.MjData(model)
        self.velocity = np.zeros(6)

    def apply(self, data: mujoco.MjData, qpos_before: np.ndarray) -> None:
        """Replace the pose MuJoCo's step gave by Box2D's, from the step's start and new velocities."""
        model, scratch, h = self.model, self.scratch, self.model.opt.timestep
        scratch.qpos[:], scratch.qvel[:] = qpos_before, data.qvel
        mujoco.mj_kinematics(model, scratch)
        mujoco.mj_comPos(model, scratch)
        mujoco.mj_comVel(model, scratch)
        centre = np.array([[scratch.xpos[b][0], scratch.xpos[b][2]] for b in self.body])
        # unwrapped angles down the tree (atan2 of the frames wraps at +-pi, and a hinge angle read
        # back from wrapped angles jumps by 2 pi: on whole evaluations that threw creatures off)
        angle = np.empty(len(self.body))
        angle[0] = qpos_before[self.root_qpos[2]]  # the root is built at angle 0
        for k in range(1, len(self.body)):
            a = self.parent[k]
            hinge = qpos_before[self.hinge_qpos[k - 1]]
            angle[k] = angle[a] + self.build_angle[k] - self.build_angle[a] + hinge
        for k, b in enumerate(self.body):  # each body on its own chord
            mujoco.mj_objectVelocity(model, scratch, mujoco.mjtObj.mjOBJ_BODY, b, self.velocity, 0)
            centre[k] += h * self.velocity[[3, 5]]
            angle[k] -= h * self.velocity[1]  # planar angles turn about -y
        for sweep in range(NGS_PASSES):
            worst = 0.0
            for k in range(1, len(self.modules)):
                a = self.parent[k]
                ra, rb = _rot(angle[a]) @ self.anchor_parent[k], _rot(angle[k]) @ self.anchor_child[k]
                gap = centre[k] + rb - centre[a] - ra
                worst = max(worst, float(np.hypot(*gap)))
                ma, mb, ia, ib = self.inv_mass[a], self.inv_mass[k], self.inv_inertia[a], self.inv_inertia[k]
                off = -ia * ra[1] * ra[0] - ib * rb[1] * rb[0]
                k_matrix = np.array([[ma + mb + ia * ra[1] ** 2 + ib * rb[1] ** 2, off],
                                     [off, ma + mb + ia * ra[0] ** 2 + ib * rb[0] ** 2]])
                impulse = -np.linalg.solve(k_matrix, gap)
                centre[a] -= ma * impulse
                angle[a] -= ia * (ra[0] * impulse[1] - ra[1] * impulse[0])
                centre[k] += mb * impulse
                angle[k] += ib * (rb[0] * impulse[1] - rb[1] * impulse[0])
            if sweep > 0 and worst <= LINEAR_SLOP:
                break
        root = self.modules[0]
        data.qpos[list(self.root_qpos)] = centre[0][0] - root.x, centre[0][1] - root.z, angle[0]
        for k in range(1, len(self.modules)):
            a = self.parent[k]
            built = self.build_angle[k] - self.build_angle[a]
            data.qpos[self.hinge_qpos[k - 1]] = angle[k] - angle[a] - built
        mujoco.mj_forward(model, data)


def rem2d_root_angle(blueprint: Blueprint, box2d_position_step: bool) -> float:
    prepared = prepare(blueprint)
    model = prepared.model
    data = mujoco.MjData(model)
    root = Root(model, data)
    if not box2d_position_step:
        angles: list[float] = []
        evaluate(blueprint, on_step=lambda k, d, w: angles.append(float(d.qpos[root.qpos[2]])))
        return angles[STEPS - 1]
    servo, targets = Servo.of(model), prepared.targets(1, STEPS)
    position_step = Box2DPositionStep(prepared)
    for k in range(STEPS):
        before = data.qpos.copy()
        servo.drive(data, targets[k])
        mujoco.mj_step(model, data)
        position_step.apply(data, before)
    return root.angle()


def original_root_angles(blueprints: list[Blueprint], folder: str, python: str, substeps: int) -> list[float]:
    from transfer_check import Original  # scripts/ is on sys.path when this runs as a script

    results, _ = Original(folder, python).evaluate([b.to_dict() for b in blueprints], "--trajectory",
                                                   "--substeps", str(substeps))
    return [r["root_angle"][STEPS - 1] for r in results]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--original", help="the original's ModularER_2D folder")
    parser.add_argument("--original-python", default=sys.executable)
    args = parser.parse_args(argv)
    blueprints = [chain(n) for n in CHAINS]
    columns = {
        "rem2d-mj": [rem2d_root_angle(b, False) for b in blueprints],
        "rem2d-mj + Box2D position step": [rem2d_root_angle(b, True) for b in blueprints],
    }
    if args.original:
        columns["original"] = original_root_angles(blueprints, args.original, args.original_python, 1)
        columns["original, step / 4"] = original_root_angles(
            blueprints, args.original, args.original_python, 4
        )
    print(f"root angle (rad) after {STEPS} control steps in the air")
    print(f"{'joints':>6}  " + "  ".join(f"{name:>30}" for name in columns))
    for i, n in enumerate(CHAINS):
        print(f"{n:>6}  " + "  ".join(f"{values[i]:>30.3f}" for values in columns.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
