"""The motors: the bound driver commands exactly what ``Servo.drive`` commands."""

from __future__ import annotations

import mujoco
import numpy as np

from rem2d_mj.evaluation import prepare
from rem2d_mj.servo import Servo
from tests.strategies import random_blueprint


def _pair(model: mujoco.MjModel, rng: np.random.Generator) -> tuple[mujoco.MjData, mujoco.MjData]:
    a, b = mujoco.MjData(model), mujoco.MjData(model)
    a.qpos[:] = b.qpos[:] = rng.normal(size=model.nq)
    return a, b


def test_the_driver_commands_what_drive_commands() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        model = prepare(random_blueprint(rng)).model
        servo = Servo.of(model)
        fields = (servo.hinge_joint, servo.hinge_qpos, servo.clock_dof)
        permuted = Servo(*(field[::-1].copy() for field in fields))
        for motors in (servo, permuted):  # consecutive addresses (slices) and not
            a, b = _pair(model, rng)
            drive = motors.driver(b)
            for _ in range(3):
                targets = rng.normal(size=motors.n)
                motors.drive(a, targets)
                drive(targets)
                np.testing.assert_array_equal(a.qvel, b.qvel)
                np.testing.assert_array_equal(a.userdata, b.userdata)
                a.qpos[:] = b.qpos[:] = rng.normal(size=model.nq)
