"""The episode, once: the wall of death, when an evaluation ends, numerical trouble, the root's pose.

The evaluation (:func:`rem2d_mj.simulation.simulate`), the gymnasium environment
(:mod:`rem2d_mj.env`) and the renderer (:mod:`rem2d_mj.render`) all drive one :class:`Episode`,
in the spirit of dm_control's split of a task from its physics: :class:`Root` reads the root
module's state through the names of its joints (resolved to addresses once per model),
:class:`Episode` applies the rules after every control step, and :class:`Wall` draws the wall of
death where the episode has it. Whoever steps the physics tells the
episode when a step is done (:meth:`Episode.end_step`) or failed (:meth:`Episode.fail`), and
when the loop has ended (:meth:`Episode.finish`).

The rules are the original's. The wall of death starts at x = 0 and moves ``wall_speed`` metres
per control step, summed step by step (so after 125 steps it is at 5.0000000000000036, just past
a motionless root). An episode is over after the first control step at whose end the wall is
past the root's x (or the root is behind x = 0): it is *caught*; or when the root runs past
``bonus_x``; or, *truncated*, after ``max_steps`` control steps.

Numerical trouble is data, not an exception: MuJoCo's bad-qpos/qvel/qacc and constraint-buffer
warnings (raised on NaN or huge values, after which MuJoCo silently resets the state) flag
``bad_state``; a generalized speed above ``MAX_SPEED`` (both checked every ``CHECK_EVERY``
control steps, their cost) or a root jump above ``MAX_ROOT_JUMP`` in one control step (checked
every step) flag ``exploded``; a ``mujoco.FatalError`` in a step flags ``fatal_error``. A flag
ends the episode at once, and the step it was found in does not count; when an episode ends
without one, the warnings are read once more (:meth:`Episode.finish`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import mujoco
import numpy as np

__all__ = [
    "BONUS_X",
    "CHECK_EVERY",
    "MAX_ROOT_JUMP",
    "MAX_SPEED",
    "MAX_STEPS",
    "ROOT_JOINTS",
    "WALL_BODY",
    "WALL_SPEED",
    "Episode",
    "EpisodeRules",
    "Root",
    "Wall",
    "has_reset_warning",
    "reset_warnings",
    "root_joints",
]

WALL_SPEED = 0.04  # m per control step (2 m/s), the original's wall of death
BONUS_X = 100.0  # m: the original's ENV_LENGTH; past it the evaluation ends with a time bonus
MAX_STEPS = 10_000  # control steps: the original's EVALUATION_STEPS
MAX_SPEED = 1_000.0  # m/s or rad/s: any generalized velocity above this is an exploding state
MAX_ROOT_JUMP = 2.0  # m per control step (100 m/s): a larger root displacement is an explosion
CHECK_EVERY = 10  # control steps between checks of MuJoCo's warnings and the speeds
ROOT_JOINTS = ("root_x", "root_z", "root_rot")  # the root's x slide, z slide and hinge (rem2d_mj.mjcf)
WALL_BODY = "wall"  # the wall of death's mocap body (mjcf_templates/scene.xml): drawn, never touched
_RESET_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)


class EpisodeRules(Protocol):
    """The settings an episode follows (:class:`rem2d_mj.simulation.SimConfig` has them)."""

    @property
    def max_steps(self) -> int:
        """Cap on control steps."""
        ...

    @property
    def wall_speed(self) -> float:
        """Wall-of-death speed in m per control step."""
        ...

    @property
    def bonus_x(self) -> float:
        """Root x (m) past which the episode ends with a time bonus."""
        ...


def reset_warnings(data: mujoco.MjData) -> list[mujoco.MjWarningStat]:
    """The counters of the MuJoCo warnings after which it resets the state (NaN or huge positions,
    speeds or accelerations, a full constraint buffer); views, so they stay current."""
    return [data.warning[int(w)] for w in _RESET_WARNINGS]


def has_reset_warning(warnings: Sequence[mujoco.MjWarningStat]) -> bool:
    """Whether any of the counters of :func:`reset_warnings` is set."""
    return any(w.number for w in warnings)


def root_joints(
    model: mujoco.MjModel,
) -> tuple[tuple[int, ...], tuple[int, ...], int, float, float]:
    """Where a model keeps its root's state: the ``qpos`` and ``qvel`` addresses of the joints
    :data:`ROOT_JOINTS`, the root's body id and its build x and z (its body's position in the
    model, where the slides are 0). Every reader of the root (:class:`Root`, the batched path)
    resolves it here.

    Raises:
        ValueError: the model lacks one of the root joints.
    """
    ids = []
    for name in ROOT_JOINTS:
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if joint < 0:
            raise ValueError(
                f"model: no joint {name!r}; a creature's root has the joints {', '.join(ROOT_JOINTS)}"
            )
        ids.append(joint)
    body = int(model.jnt_bodyid[ids[0]])
    x0, _, z0 = model.body_pos[body].tolist()
    return tuple(model.jnt_qposadr[ids].tolist()), tuple(model.jnt_dofadr[ids].tolist()), body, x0, z0


class Root:
    """The root module's pose and velocity in one ``MjData``, read through its joints' names.

    The joints :data:`ROOT_JOINTS` are looked up with ``mujoco.mj_name2id``, which reads the
    model's own names (a wrapper reused for another model of the same sizes keeps stale names in
    the bindings' by-name views), and their addresses are kept. The root's build position is its
    body's position in the model, where the slides are 0.

    Args:
        model: a compiled creature (any model with the three root joints on one body).
        data: the state to read; ``mj_resetData`` on it keeps the reader valid.

    Raises:
        ValueError: the model lacks one of the root joints.

    Attributes:
        body: body id of the root module.
        x0: the root's x where its x slide is 0 (m).
        z0: the root's z where its z slide is 0 (m).
        qpos: ``qpos`` addresses of the x slide, the z slide and the hinge.
        dof: ``qvel`` addresses of the same joints.
    """

    __slots__ = ("_data", "body", "dof", "qpos", "x0", "z0")

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self._data = data
        self.qpos, self.dof, self.body, self.x0, self.z0 = root_joints(model)

    def x(self) -> float:
        """The root's x (m)."""
        return self.x0 + self._data.qpos.item(self.qpos[0])

    def position(self) -> tuple[float, float]:
        """The root's (x, z) (m)."""
        qpos = self._data.qpos
        return self.x0 + qpos.item(self.qpos[0]), self.z0 + qpos.item(self.qpos[1])

    def angle(self) -> float:
        """The root's rotation from its build pose (rad, not wrapped)."""
        return self._data.qpos.item(self.qpos[2])

    def velocity(self) -> tuple[float, float, float]:
        """The root's x and z speeds (m/s) and angular velocity (rad/s)."""
        qvel = self._data.qvel
        return qvel.item(self.dof[0]), qvel.item(self.dof[1]), qvel.item(self.dof[2])


class Episode:
    """One episode of a creature on the course under the rules (see the module docstring).

    Args:
        model: the compiled creature.
        data: its state, advanced by whoever drives the episode; the episode starts from it.
        rules: the wall's speed, the bonus line and the step cap.

    Attributes:
        root: the root's reader.
        step: control steps ended so far (the flagged one included).
        x: the root's x after the last control step that counted (m; the start x before any).
        wall_x: the wall of death's x (m).
        flags: numerical trouble (one of ``bad_state``, ``exploded``, ``fatal_error``), or ``()``.
        caught: whether the wall of death ended the episode.
        is_over: whether the episode has ended: caught, past ``bonus_x`` or flagged.
        is_truncated: whether it reached ``max_steps`` control steps without being over.
    """

    __slots__ = (
        "_bonus_x",
        "_max_steps",
        "_qpos",
        "_qvel",
        "_wall_speed",
        "_warnings",
        "_x0",
        "_x_adr",
        "caught",
        "flags",
        "is_over",
        "is_truncated",
        "root",
        "step",
        "wall_x",
        "x",
    )

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, rules: EpisodeRules) -> None:
        self.root = Root(model, data)
        self._qpos, self._qvel = data.qpos, data.qvel
        self._x_adr, self._x0 = self.root.qpos[0], self.root.x0
        self._warnings = reset_warnings(data)
        self._wall_speed, self._bonus_x, self._max_steps = rules.wall_speed, rules.bonus_x, rules.max_steps
        self.restart()

    def restart(self) -> None:
        """Start again from the state ``data`` holds now (after ``mj_resetData``, say)."""
        self.step = 0
        self.x = self.root.x()
        self.wall_x = 0.0
        self.flags: tuple[str, ...] = ()
        self.caught = self.is_over = self.is_truncated = False

    @property
    def steps(self) -> int:
        """Control steps that count: all that ended, but a flagged one."""
        return self.step - 1 if self.flags else self.step

    def end_step(self) -> bool:
        """Apply the rules after a control step's physics; whether the episode ended with it.

        On numerical trouble the step is flagged and ``x`` and the wall stay where they were.
        Otherwise ``x`` is the root's new x, the wall moves on and the episode is over when the wall
        has passed the root or the root the bonus line, truncated at the step cap.
        """
        step = self.step = self.step + 1
        x = self._x0 + self._qpos.item(self._x_adr)
        if step % CHECK_EVERY == 0:
            if has_reset_warning(self._warnings):
                return self._flag("bad_state")
            if np.abs(self._qvel).max(initial=0.0) > MAX_SPEED:
                return self._flag("exploded")
        if abs(x - self.x) > MAX_ROOT_JUMP:
            return self._flag("exploded")
        self.x = x
        wall = self.wall_x = self.wall_x + self._wall_speed  # a running sum, as the original's
        if wall > x or x < 0.0:
            self.caught = self.is_over = True
        elif x > self._bonus_x:
            self.is_over = True
        elif step >= self._max_steps:
            self.is_truncated = True
        return self.is_over or self.is_truncated

    def fail(self, flag: str = "fatal_error") -> bool:
        """End the episode on a control step whose physics failed, instead of :meth:`end_step`.

        ``fatal_error`` for a step that raised ``mujoco.FatalError``; a caller that writes the
        state itself after MuJoCo's checks may find other trouble (``bad_state``). The step counts
        as ended, and flagged; returns ``True``: the episode is over.
        """
        self.step += 1
        return self._flag(flag)

    def _flag(self, flag: str) -> bool:
        self.flags = (flag,)
        self.is_over = True
        return True

    def finish(self) -> None:
        """The last check of an episode that ended without a flag: MuJoCo's reset warnings.

        They are read only every ``CHECK_EVERY`` steps while it runs; one raised since flags the
        episode now (and its last step no longer counts).
        """
        if not self.flags and has_reset_warning(self._warnings):
            self._flag("bad_state")


class Wall:
    """The drawn wall of death: the mocap body :data:`WALL_BODY`, found by its name once.

    It has no contacts and no mass, so the dynamics never see it; the episode's ``wall_x`` is
    the wall, and this only draws it there.

    Args:
        model: a compiled creature; one without the wall has nothing to draw.
    """

    __slots__ = ("_mocap",)

    def __init__(self, model: mujoco.MjModel) -> None:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, WALL_BODY)
        self._mocap = int(model.body_mocapid[body]) if body >= 0 else -1

    def show(self, data: mujoco.MjData, wall_x: float) -> None:
        """Put the wall at ``wall_x`` (m) in ``data``; it moves at the next ``mj_kinematics``."""
        if self._mocap >= 0:
            data.mocap_pos[self._mocap] = [wall_x, 0.0, 0.0]
