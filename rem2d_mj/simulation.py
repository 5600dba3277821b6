"""Stepping a compiled creature under its joint targets until its episode ends.

Control runs at the original's 50 Hz (``CONTROL_DT``); at the start of each control step the
joint motors are commanded towards that step's targets (:mod:`rem2d_mj.servo`) and the model
then takes ``substeps`` physics steps of its timestep (the model carries its timestep:
:func:`rem2d_mj.mjcf.build_spec` writes ``SimConfig.timestep`` into it). After each control step
the episode's rules are applied (:class:`rem2d_mj.episode.Episode`: the wall of death, the bonus
line, the step cap, and numerical trouble, which ends the evaluation with a flag;
:mod:`rem2d_mj.fitness` then gives it the failure fitness).

Open-loop creatures (the paper's) take their targets from precomputed chunks. Closed-loop ones
(feedback gains, see :mod:`rem2d_mj.controller`) add to each control step's sine what each joint
sensed at the end of the previous one (for the first, in the build pose): its angle, the root's
orientation, and whether the module it moves touches the ground, i.e. whether the module's geom is
in MuJoCo's contact list (modules collide with nothing but the terrain). That list is the one the
last physics substep found, at its start: contact is sensed one substep (0.01 s) late, which costs
nothing, where a fresh collision pass per control step would add about half the cost of a step. The
sensors and the rules read the state right after the physics step, before ``on_step``, so a hook
cannot change what they see, and reading them never changes the dynamics.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from rem2d_mj import _c_loop
from rem2d_mj._libmujoco import timers_off
from rem2d_mj.controller import CONTROL_DT, feedback_targets
from rem2d_mj.episode import (
    _RESET_WARNINGS,
    BONUS_X,
    CHECK_EVERY,
    MAX_ROOT_JUMP,
    MAX_SPEED,
    MAX_STEPS,
    WALL_SPEED,
    Episode,
    root_joints,
)
from rem2d_mj.errors import ConfigError
from rem2d_mj.impacts import (
    _STATE,
    MomentumRoot,
    Stepper,
    flight_rule,
    impact_rule,
    momentum_rule,
    step_plan,
    stepped_skin,
)
from rem2d_mj.servo import SERVO_GAIN, Servo

__all__ = [
    "BONUS_X",
    "MAX_SPEED",
    "WALL_SPEED",
    "LoopPlan",
    "SimConfig",
    "Trajectory",
    "loop_plan",
    "simulate",
]

# the reset warnings that flag a bad state, as the C loop reads them (one array for the process)
_C_WARNINGS = np.array([int(w) for w in _RESET_WARNINGS], dtype=np.intc)
_C_WARNINGS_ADDRESS = _C_WARNINGS.ctypes.data  # (the array lives as long as the module)
TARGET_CHUNK = 128  # control steps of targets computed at a time (most creatures die at ~125)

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


@dataclass(frozen=True, slots=True, eq=False)
class LoopPlan:
    """What the C loop (:mod:`rem2d_mj._c_loop`) needs of a model that its *structure* decides.

    Every model of one structure (``rem2d_mj._model_cache.structure``: the same expressed
    blueprint indices, parents and module shapes) has the same element addresses, motors and impact
    rule, so an :class:`~rem2d_mj.evaluation.Evaluator` makes a plan once per structure
    (:func:`loop_plan`) and hands it to :func:`simulate` for each creature of it, instead of looking
    all of it up again. Only the root's build x is read from each model. Not for two episodes at
    once: the plan holds the loop's scratch state.

    Attributes:
        config: the rules the plan was made under.
        setup: the C loop's settings (its ``x0`` is written for each model).
        buffers: the arrays ``setup`` points into.
        root_body: the root module's body id.
        ntendon: the model's tendons (one per motor), a check that a plan fits a model.
    """

    config: SimConfig
    setup: _c_loop.LoopSetup
    buffers: tuple[np.ndarray, ...]
    root_body: int
    ntendon: int


def loop_plan(model: mujoco.MjModel, config: SimConfig = SimConfig()) -> LoopPlan:
    """The :class:`LoopPlan` of ``model`` under ``config``'s rules (see there).

    Raises:
        ValueError: the model has no root joints.
    """
    qpos, _, body, x0, _ = root_joints(model)
    servo = Servo.of(model)
    rule_substeps, depth = impact_rule(model)
    skip, euler = step_plan(model)
    hinges = np.ascontiguousarray(servo.hinge_qpos, dtype=np.intc)
    clocks = np.ascontiguousarray(servo.clock_dof, dtype=np.intc)
    saved = np.empty(mujoco.mj_stateSize(model, _STATE))
    where = MomentumRoot(model) if momentum_rule(model) else None
    root_dofs = np.ascontiguousarray(where.dofs if where else (0, 0, 0), dtype=np.intc)
    bodies = np.ascontiguousarray(where.bodies if where else (), dtype=np.intc)
    setup = _c_loop.LoopSetup(
        nu=servo.n, nstep=substeps_for(model), substeps=rule_substeps, flight=flight_rule(model),
        skip=int(skip), euler=int(euler),
        state_sig=int(_STATE), x_adr=qpos[0], max_steps=config.max_steps,
        check_every=CHECK_EVERY, nwarnings=len(_C_WARNINGS), warnings=_C_WARNINGS_ADDRESS,
        hinge_qpos=hinges.ctypes.data, clock_dof=clocks.ctypes.data, state=saved.ctypes.data,
        gain=SERVO_GAIN, depth=depth, skin=stepped_skin(model), x0=x0, wall_speed=config.wall_speed,
        bonus_x=config.bonus_x, max_speed=MAX_SPEED, max_root_jump=MAX_ROOT_JUMP,
        momentum=int(where is not None), root_body=where.root if where else -1,
        root_hinge=where.hinge if where else -1, nbodies=len(bodies),
        root_dofs=root_dofs.ctypes.data, bodies=bodies.ctypes.data,
    )
    return LoopPlan(config, setup, (hinges, clocks, saved, root_dofs, bodies), body, model.ntendon)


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
        root_rot: ``qpos`` address of the root's hinge (:class:`rem2d_mj.episode.Root`).
        gains: ``(k_angle, k_contact, k_orient)`` per motor, shape (n, 3).
    """

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, servo: Servo, root_rot: int, gains: np.ndarray
    ) -> None:
        self._data = data
        self._root_rot = root_rot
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
        self._orientation = math.remainder(qpos.item(self._root_rot), 2.0 * math.pi)

    def __call__(self, open_loop: np.ndarray) -> np.ndarray:
        """The targets of one control step from its sine part, shape (n,)."""
        return feedback_targets(open_loop, self._gains, self._angles, self._contacts, self._orientation)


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
    root_x0: float | None = None,
    on_step: StepHook | None = None,
    gains: np.ndarray | None = None,
    plan: LoopPlan | None = None,
) -> Trajectory:
    """Run ``model`` from ``data``'s state until its episode ends (:class:`rem2d_mj.episode.Episode`).

    Args:
        model: the compiled creature (its root has the joints ``root_x``, ``root_z`` and
            ``root_rot``).
        data: state to start from (usually freshly made); it is advanced in place.
        targets: ``targets(start, n)`` gives the joint targets of control steps
            ``start … start + n - 1`` as an (n, n_motors) array; with ``gains``, their sine part.
        config: simulation settings.
        root_x0: the root's x where its x slide is 0; the root body's position in ``model``
            (its build position) when ``None``, and it must equal that one when given.
        on_step: called as ``on_step(k, data, wall_x)`` after control step ``k`` (for rendering
            and tests) unless the step was flagged; leave ``None`` for speed.
        gains: closed-loop feedback gains ``(k_angle, k_contact, k_orient)`` per motor, shape
            (n_motors, 3); ``None`` (the default) runs open loop on the precomputed targets.
        plan: ``model``'s :class:`LoopPlan` under ``config`` (made by :func:`loop_plan` for a model
            of its structure), which spares the C loop's look-ups; ``None`` makes them here.

    Raises:
        ValueError: ``root_x0`` is not the model's root position, the model has no root joints,
            or ``plan`` was made under other rules or for a model with other motors.
    """
    route_mujoco_warnings()
    if plan is not None and (
        plan.ntendon != model.ntendon or not (plan.config is config or plan.config == config)
    ):
        raise ValueError("simulate: the plan was made for another structure or under other rules")
    if root_x0 is not None and root_x0 != (x0 := root_joints(model)[3]):
        raise ValueError(f"simulate: root_x0 {root_x0!r} is not the model's root x {x0!r}")
    fast = _c_loop.loop() if on_step is None and (gains is None or not Servo.of(model).n) else None
    if fast is not None and fast.checked:  # no Episode: the C loop applies its rules (its timers off in C)
        return _c_loop_trajectory(fast, model, data, targets, plan or loop_plan(model, config))
    episode = Episode(model, data, config)
    with timers_off():  # data.timer is not needed here, and reading the clock costs ~2 us a step
        if fast is None:
            xs = _step_loop(model, data, targets, config.max_steps, episode, on_step, gains)
        else:
            xs = _checked_c_step_loop(fast, model, data, targets, config, episode)
    return Trajectory(xs[: episode.steps].copy(), episode.steps, episode.caught, episode.flags)


def _step_loop(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    targets: TargetFn,
    max_steps: int,
    episode: Episode,
    on_step: StepHook | None,
    gains: np.ndarray | None,
) -> np.ndarray:
    """Step until ``episode`` ends; the root's x after each control step (the flagged one unset)."""
    substeps = substeps_for(model)
    servo = Servo.of(model)
    nu = servo.n
    xs = np.empty(max_steps, dtype=np.float64)
    chunk = np.empty((0, nu))
    chunk_start = 1
    chunk_end = 0  # last control step of the current chunk of targets
    feedback = None if gains is None or not nu else _Feedback(model, data, servo, episode.root.qpos[2], gains)
    drive = servo.driver(data) if nu else None
    step_fn, end_step = Stepper(model, data, substeps), episode.end_step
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
            step_fn()
        except mujoco.FatalError:
            episode.fail()
            break
        if feedback is not None:
            feedback.sense()
        ended = end_step()
        if episode.flags:
            break
        xs[step - 1] = episode.x
        if on_step is not None:
            on_step(step, data, episode.wall_x)
        if ended:
            break
    episode.finish()
    return xs


def _c_chunks(
    fast: _c_loop.CLoop, model: mujoco.MjModel, data: mujoco.MjData, targets: TargetFn, plan: LoopPlan
) -> tuple[_c_loop.LoopState, np.ndarray]:
    """The C loop over chunks of targets from ``data``'s state (a fresh episode) to the episode's
    end: its final state and the root's x after each control step."""
    setup, max_steps = plan.setup, plan.config.max_steps
    x0 = setup.x0 = model.body_pos.item(3 * plan.root_body)  # the root's build x
    state = _c_loop.LoopState(step=0, x=x0 + data.qpos.item(setup.x_adr), wall_x=0.0, last_time=math.nan)
    xs = np.empty(max_steps, dtype=np.float64)
    while True:
        step = state.step + 1
        chunk = targets(step, min(TARGET_CHUNK, max_steps - step + 1))
        chunk = np.ascontiguousarray(chunk, dtype=np.float64).reshape(len(chunk), setup.nu)
        if fast.run_chunk(model, data, setup, state, chunk, xs):
            return state, xs


def _c_loop_trajectory(
    fast: _c_loop.CLoop, model: mujoco.MjModel, data: mujoco.MjData, targets: TargetFn, plan: LoopPlan
) -> Trajectory:
    """The episode in C (:mod:`rem2d_mj._c_loop`) from ``data``'s state, its trajectory read from
    the loop's final state: the Python loop's numbers, without an :class:`Episode`."""
    state, xs = _c_chunks(fast, model, data, targets, plan)
    flags = (_c_loop.FLAGS[state.flag],) if state.flag else ()
    steps = state.step - 1 if flags else state.step
    return Trajectory(xs[:steps].copy(), steps, bool(state.caught), flags)


def _c_step_loop(
    fast: _c_loop.CLoop,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    targets: TargetFn,
    config: SimConfig,
    episode: Episode,
) -> np.ndarray:
    """:func:`_step_loop` for an open-loop creature without a hook, in C (:mod:`rem2d_mj._c_loop`):
    the same numbers, and ``episode`` (fresh) left as the Python loop leaves it (for the C loop's
    first-episode check, which compares the two)."""
    state, xs = _c_chunks(fast, model, data, targets, loop_plan(model, config))
    episode.step, episode.x, episode.wall_x = state.step, state.x, state.wall_x
    episode.flags = (_c_loop.FLAGS[state.flag],) if state.flag else ()
    episode.caught, episode.is_over, episode.is_truncated = bool(state.caught), bool(state.over), bool(
        state.truncated
    )  # (the C loop has made Episode.finish's last check of the warnings)
    return xs


def _checked_c_step_loop(
    fast: _c_loop.CLoop,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    targets: TargetFn,
    config: SimConfig,
    episode: Episode,
) -> np.ndarray:
    """The C loop's first episode in a process, run by the Python loop on a copy of the state too:
    used from now on if the two agree in every number, else turned off (with a warning) and the
    Python loop's result kept."""
    twin = mujoco.MjData(model)
    mujoco.mj_copyData(twin, model, data)
    twin_episode = Episode(model, twin, config)
    expected = _step_loop(model, twin, targets, config.max_steps, twin_episode, None, None)
    xs = _c_step_loop(fast, model, data, targets, config, episode)
    fields = ("step", "x", "wall_x", "flags", "caught", "is_over", "is_truncated")
    steps = episode.steps
    same = (
        all(getattr(episode, f) == getattr(twin_episode, f) for f in fields)
        and xs[:steps].tobytes() == expected[:steps].tobytes()
        and all(
            getattr(data, f).tobytes() == getattr(twin, f).tobytes() for f in ("qpos", "qvel", "act", "qacc")
        )
        and data.time == twin.time
    )
    if same:
        fast.checked = True
        return xs
    _c_loop.disable(f"its first episode differs from the Python loop's ({fast.path})")
    mujoco.mj_copyData(data, model, twin)
    for f in fields:
        setattr(episode, f, getattr(twin_episode, f))
    return expected
