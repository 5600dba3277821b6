"""Stepping a compiled creature under its joint targets until the wall of death catches it.

Control runs at the original's 50 Hz (``CONTROL_DT``); at the start of each control step the
joint motors are commanded towards that step's targets (:mod:`rem2d_mj.servo`) and the model
then takes ``substeps`` physics steps of its timestep (the model carries its timestep:
:func:`rem2d_mj.mjcf.build_spec` writes ``SimConfig.timestep`` into it). The wall of death starts at x = 0 and
moves ``WALL_SPEED`` metres per control step *before* the physics step, summed step by step as in
the original (so after 125 steps it is at 5.0000000000000036, just past a motionless root); the
evaluation ends after the first control step at whose end the wall is past the root's centre, when
the root runs past ``BONUS_X``, or after ``max_steps`` control steps.

Numerical trouble is data: MuJoCo's bad-qpos/qvel/qacc and constraint-buffer warnings (on NaN or huge values,
after which MuJoCo silently resets the state), a root jump above ``MAX_ROOT_JUMP`` per control step, a speed
above ``MAX_SPEED`` (checked every ``CHECK_EVERY`` control steps) or a ``mujoco.FatalError`` end the
evaluation and set a flag; :mod:`rem2d_mj.fitness` then gives it the failure fitness.

Open-loop creatures (the paper's) take their targets from precomputed chunks. Closed-loop ones
(feedback gains, see :mod:`rem2d_mj.controller`) add to each control step's sine what each joint
sensed at the end of the previous one (for the first, in the build pose): its angle, the root's
orientation, and whether the module it moves touches the ground, i.e. whether the module's geom is
in MuJoCo's contact list (modules collide with nothing but the terrain). That list is the one the
last physics substep found, at its start: contact is sensed one substep (0.01 s) late, which costs
nothing, where a fresh collision pass per control step would add about half the cost of a step. The
sensors are read right after the physics step, before ``on_step``, so a hook cannot change them,
and reading them never changes the dynamics.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from rem2d_mj._libmujoco import timers_off
from rem2d_mj.controller import CONTROL_DT, feedback_targets
from rem2d_mj.errors import ConfigError
from rem2d_mj.servo import Servo

__all__ = [
    "BONUS_X",
    "MAX_SPEED",
    "WALL_SPEED",
    "SimConfig",
    "Trajectory",
    "has_reset_warning",
    "is_caught",
    "reset_warnings",
    "simulate",
    "state_flag",
]

WALL_SPEED = 0.04  # m per control step (2 m/s), the original's wall of death
BONUS_X = 100.0  # m: the original's ENV_LENGTH; past it the evaluation ends with a time bonus
MAX_STEPS = 10_000  # control steps: the original's EVALUATION_STEPS
MAX_SPEED = 1_000.0  # m/s or rad/s: any generalized velocity above this is an exploding state
MAX_ROOT_JUMP = 2.0  # m per control step (100 m/s): a larger root displacement is an explosion
TARGET_CHUNK = 128  # control steps of targets computed at a time (most creatures die at ~125)
CHECK_EVERY = 10  # control steps between checks of MuJoCo's warnings and the speeds
ROOT_ROT_QPOS = 2  # qpos index of the root's rotation hinge (after the x and z slides, as mjcf builds it)
_RESET_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)

TargetFn = Callable[[int, int], np.ndarray]
StepHook = Callable[[int, mujoco.MjData, float], None]


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Simulation settings.

    Args:
        timestep: physics step in s, a divisor of the 0.02 s control step; ``None`` keeps the
            scene template's value.
        max_steps: cap on control steps (the original: 10,000).
        wall_speed: wall-of-death speed in m per control step.
        bonus_x: root x past which the evaluation ends with a time bonus.
    """

    timestep: float | None = None
    max_steps: int = MAX_STEPS
    wall_speed: float = WALL_SPEED
    bonus_x: float = BONUS_X

    def __post_init__(self) -> None:
        if self.timestep is not None:
            if not (isinstance(self.timestep, (int, float)) and 0 < self.timestep <= CONTROL_DT):
                raise ConfigError(
                    f"config [simulation] timestep: expected a number in (0, {CONTROL_DT}], got "
                    f"{self.timestep!r}"
                )
            ratio = CONTROL_DT / self.timestep
            if abs(ratio - round(ratio)) > 1e-9:
                raise ConfigError(
                    f"config [simulation] timestep: {self.timestep!r} must divide the control step "
                    f"{CONTROL_DT} s"
                )
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ConfigError(f"config [simulation] max_steps: expected an int >= 1, got {self.max_steps!r}")
        for name in ("wall_speed", "bonus_x"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"config [simulation] {name}: expected a number, got {value!r}")


@dataclass(frozen=True, slots=True)
class Trajectory:
    """What an evaluation needs from a simulation: the root's x after each control step.

    ``root_x[k]`` is the root's x at the end of control step ``k + 1``; ``caught`` says whether the
    wall of death ended it, ``flags`` names any numerical trouble.
    """

    root_x: np.ndarray
    steps: int
    caught: bool
    flags: tuple[str, ...] = field(default=())


def substeps_for(model: mujoco.MjModel) -> int:
    """Physics steps per control step for ``model``'s timestep."""
    return max(1, round(CONTROL_DT / model.opt.timestep))


class _Feedback:
    """Closed-loop targets: each joint's sine part plus its gains times what it sensed last.

    Construction senses the initial state (finding its contacts with ``mj_kinematics`` and
    ``mj_collision``, which ``mj_step`` recomputes anyway); :meth:`sense` reads the state after
    each physics step.

    Args:
        model: the compiled creature; motor ``j`` drives a hinge whose body has one geom.
        data: the state the sensors read.
        servo: the creature's motors.
        gains: ``(k_angle, k_contact, k_orient)`` per motor, shape (n, 3).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, servo: Servo, gains: np.ndarray) -> None:
        self._data = data
        self._gains = np.array(gains, dtype=np.float64)
        self._qpos = servo.hinge_qpos
        self._geoms = model.body_geomadr[model.jnt_bodyid[servo.hinge_joint]]
        self._touching = np.zeros(model.ngeom)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        self.sense()

    def sense(self) -> None:
        """Read the joint angles, the contacts MuJoCo last found and the root's orientation."""
        data, touching = self._data, self._touching
        touching.fill(0.0)
        if data.ncon:
            touching.put(data.contact.geom, 1.0)
        qpos = data.qpos
        self._angles = qpos.take(self._qpos)  # copies: the state moves on
        self._contacts = touching.take(self._geoms)
        self._orientation = math.remainder(qpos.item(ROOT_ROT_QPOS), 2.0 * math.pi)

    def __call__(self, open_loop: np.ndarray) -> np.ndarray:
        """The targets of one control step from its sine part, shape (n,)."""
        return feedback_targets(open_loop, self._gains, self._angles, self._contacts, self._orientation)


def reset_warnings(data: mujoco.MjData) -> list[mujoco.MjWarningStat]:
    """The counters of the MuJoCo warnings after which it resets the state (NaN or huge positions,
    speeds or accelerations, a full constraint buffer); views, so they stay current."""
    return [data.warning[int(w)] for w in _RESET_WARNINGS]


def has_reset_warning(warnings: Sequence[mujoco.MjWarningStat]) -> bool:
    """Whether any of the counters of :func:`reset_warnings` is set."""
    return any(w.number for w in warnings)


def state_flag(
    step: int, x: float, previous_x: float, qvel: np.ndarray, warnings: Sequence[mujoco.MjWarningStat]
) -> str | None:
    """The numerical trouble after control step ``step``, if any: ``bad_state`` or ``exploded``.

    MuJoCo's reset warnings and the speeds are checked every ``CHECK_EVERY`` control steps (their
    cost), the root's jump from ``previous_x`` to ``x`` (m) every step. The evaluation and the
    gymnasium environment both end an episode on it.
    """
    if step % CHECK_EVERY == 0:
        if has_reset_warning(warnings):
            return "bad_state"
        if np.abs(qvel).max(initial=0.0) > MAX_SPEED:
            return "exploded"
    if abs(x - previous_x) > MAX_ROOT_JUMP:
        return "exploded"
    return None


def is_caught(x: float, wall_x: float) -> bool:
    """Whether the wall of death at ``wall_x`` has passed the root at ``x`` (or it fell off the start)."""
    return wall_x > x or x < 0.0


def route_mujoco_warnings() -> None:
    """Send MuJoCo's warning messages to the ``rem2d_mj.simulation`` logger (debug level).

    By default MuJoCo prints them and appends them to ``MUJOCO_LOG.TXT`` in the working directory;
    here they are already counted in ``data.warning`` and flag the evaluation. An application's
    own handler, if set first, is left alone.
    """
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(logging.getLogger("rem2d_mj.simulation").debug)


def simulate(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    targets: TargetFn,
    config: SimConfig = SimConfig(),
    *,
    root_x0: float,
    on_step: StepHook | None = None,
    gains: np.ndarray | None = None,
) -> Trajectory:
    """Run ``model`` from ``data``'s state until the wall of death passes the root.

    Args:
        model: the compiled creature (its first joints are the root's x slide, z slide and
            rotation hinge).
        data: state to start from (usually freshly made); it is advanced in place.
        targets: ``targets(start, n)`` gives the joint targets of control steps
            ``start … start + n - 1`` as an (n, n_motors) array; with ``gains``, their sine part.
        config: simulation settings.
        root_x0: the root's x when the x slide is 0 (its build position).
        on_step: called as ``on_step(k, data, wall_x)`` after control step ``k`` (for rendering
            and tests); leave ``None`` for speed.
        gains: closed-loop feedback gains ``(k_angle, k_contact, k_orient)`` per motor, shape
            (n_motors, 3); ``None`` (the default) runs open loop on the precomputed targets.
    """
    route_mujoco_warnings()
    with timers_off():  # data.timer is not needed here, and reading the clock costs ~2 us a step
        return _step_loop(model, data, targets, config, root_x0, on_step, gains)


def _step_loop(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    targets: TargetFn,
    config: SimConfig,
    root_x0: float,
    on_step: StepHook | None,
    gains: np.ndarray | None,
) -> Trajectory:
    substeps = substeps_for(model)
    servo = Servo.of(model)
    nu = servo.n
    xs = np.empty(config.max_steps, dtype=np.float64)
    qpos, qvel = data.qpos, data.qvel
    warnings = reset_warnings(data)
    flags: list[str] = []
    caught = False
    chunk = np.empty((0, nu))
    chunk_start = 1
    chunk_end = 0  # last control step of the current chunk of targets
    wall_speed, bonus_x, max_steps = config.wall_speed, config.bonus_x, config.max_steps
    wall = 0.0
    feedback = None if gains is None or not nu else _Feedback(model, data, servo, gains)
    drive = servo.driver(data) if nu else None
    step_fn = mujoco.mj_step
    step = 0
    previous_x = root_x0 + qpos.item(0)
    for step in range(1, max_steps + 1):
        if step > chunk_end:
            chunk_start = step
            chunk = targets(step, min(TARGET_CHUNK, max_steps - step + 1))
            chunk_end = step + len(chunk) - 1
        if feedback is not None and drive is not None:  # drive is not None whenever feedback is not
            drive(feedback(chunk[step - chunk_start]))
        elif drive is not None:
            drive(chunk[step - chunk_start])
        try:
            step_fn(model, data, substeps)
        except mujoco.FatalError:
            flags.append("fatal_error")
            break
        if feedback is not None:
            feedback.sense()
        x = root_x0 + qpos.item(0)
        flag = state_flag(step, x, previous_x, qvel, warnings)
        if flag is not None:
            flags.append(flag)
            break
        previous_x = x
        xs[step - 1] = x
        wall += wall_speed  # a running sum, as the original's (125 steps: 5.0000000000000036)
        if on_step is not None:
            on_step(step, data, wall)
        if is_caught(x, wall):
            caught = True
            break
        if x > bonus_x:
            break
    if not flags and has_reset_warning(warnings):
        flags.append("bad_state")
    n = step if not flags else step - 1
    return Trajectory(xs[:n].copy(), n, caught, tuple(flags))
