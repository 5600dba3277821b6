"""The joint motors: the original's Box2D velocity servo, driven once per control step.

The original drives every joint with Box2D's revolute motor: before each physics step it sets the
motor's speed to ``SERVO_GAIN * (target - angle)`` rad/s, and Box2D's solver then applies any
torque up to ``MAX_TORQUE`` that makes the joint turn at that speed (a velocity constraint with a
bounded impulse). A MuJoCo actuator cannot do that: its force is computed before the step and
clipped there, so a stiff velocity servo with a 50 N m limit chatters from +50 to -50 N m on light
modules, and a soft one lags behind heavy ones.

So the motor is a constraint here too (``mjcf_templates/scene.xml``, classes ``servo`` and
``clock``): each hinge shares a fixed tendon with a "clock" joint on a separate heavy body, and the
tendon's friction loss, ``MAX_TORQUE``, makes the solver hold the hinge's speed equal to the
clock's unless that takes more torque. :meth:`Servo.drive` sets the clocks' speeds from the
targets and the hinge angles at the start of each control step, where the original sets
``motorSpeed``; the speeds are held for the control step's substeps, as Box2D holds them for its
one step. The targets are the controllers' outputs as they are (the joint's limits stop the
joint, as in the original; a target past a limit makes the motor push into it).

The targets of the current control step are kept in ``data.userdata`` (one per joint, in motor
order), so hooks and viewers can read what the joints were told.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["MAX_TORQUE", "SERVO_GAIN", "Servo"]

SERVO_GAIN = 1.9  # 1/s: commanded joint speed per radian of target error (the original's P gain)
MAX_TORQUE = 50.0  # N m: the motor's torque limit (the friction loss of each servo tendon)


@dataclass(frozen=True, slots=True)
class Servo:
    """The motors of one compiled creature, in motor order (the expressed modules but the root).

    Attributes:
        hinge_joint: joint id of each motor's hinge.
        hinge_qpos: ``qpos`` address of each motor's hinge.
        clock_dof: ``qvel`` address of each motor's clock joint.
    """

    hinge_joint: np.ndarray
    hinge_qpos: np.ndarray
    clock_dof: np.ndarray

    @classmethod
    def of(cls, model: mujoco.MjModel) -> Servo:
        """The motors of ``model``: each servo tendon wraps its hinge (first) and its clock."""
        adr = model.tendon_adr
        hinges = model.wrap_objid[adr]
        clocks = model.wrap_objid[adr + 1]
        return cls(hinges.copy(), model.jnt_qposadr[hinges].copy(), model.jnt_dofadr[clocks].copy())

    @property
    def n(self) -> int:
        """Number of motors."""
        return len(self.hinge_qpos)

    def angles(self, data: mujoco.MjData) -> np.ndarray:
        """The hinges' angles (rad, 0 in the build pose), a copy."""
        return data.qpos[self.hinge_qpos]

    def drive(self, data: mujoco.MjData, targets: np.ndarray) -> None:
        """Command the motors towards ``targets`` (rad) for the next control step."""
        data.userdata[: self.n] = targets
        data.qvel[self.clock_dof] = SERVO_GAIN * (targets - data.qpos[self.hinge_qpos])

    def driver(self, data: mujoco.MjData) -> Callable[[np.ndarray], None]:
        """:meth:`drive` bound to ``data``: the same numbers, with less Python per call.

        The views of ``data`` are taken once, and where the hinges' angles (the clocks' speeds)
        are consecutive in ``qpos`` (``qvel``), as they are when the blueprint is in pre-order,
        they are read (written) as one slice.
        """
        n = self.n
        commanded = data.userdata[:n]
        qpos, qvel, hinges, clocks = data.qpos, data.qvel, self.hinge_qpos, self.clock_dof
        angles, speeds = _slice(qpos, hinges), _slice(qvel, clocks)
        error = np.empty(n)

        def drive(targets: np.ndarray) -> None:
            commanded[:] = targets
            np.subtract(targets, qpos[hinges] if angles is None else angles, out=error)
            if speeds is None:
                qvel[clocks] = SERVO_GAIN * error
            else:
                np.multiply(SERVO_GAIN, error, out=speeds)

        return drive


def _slice(array: np.ndarray, index: np.ndarray) -> np.ndarray | None:
    """``array[index]`` as a view when ``index`` is a run of consecutive addresses, else ``None``."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return array[index[0] : index[0] + len(index)]
    return None
