"""gymnasium environments over the rem2d-mj simulation: one creature, or any creature of a set.

## Description
A modular 2D creature, built from a blueprint, on the paper's course. Each step is one 50 Hz
control step (the physics substeps as in :mod:`rem2d_mj.simulation`). A vertical wall of death
moves right at 2 m/s from x = 0; the episode ends when it passes the creature's root module, by
the evaluation's own rules: the environment drives the same :class:`rem2d_mj.episode.Episode` as
:func:`rem2d_mj.simulate`.

``Rem2d-v0`` (:class:`Rem2dEnv`) has spaces sized by its blueprint's joints. ``Rem2dMorph-v0``
(:class:`Rem2dMorphEnv`) is morphology-conditioned: its spaces have room for ``max_joints``
joints (20), padded and masked, with each joint's module described in the observation, so
creatures of different shapes share one policy and one vector environment.

## Action Space
``Box(-1, 1, (n,), float32)``: the target angle of every joint, as a fraction of ``MAX_TARGET``
(``1 + pi`` rad, the largest target of a sine controller; the joints stop at +-pi/2 about the
build pose), in motor order (the expressed modules in blueprint order, root excluded). Each
step commands the motors towards ``action * MAX_TARGET`` as the evaluation does
(:mod:`rem2d_mj.servo`). ``Rem2dMorph-v0`` takes ``max_joints`` values and ignores the padding.
:meth:`Rem2dEnv.step_targets` takes targets in radians.

## Observation Space
``Box(-inf, inf, (4 n + 11,), float32)`` for ``Rem2d-v0``, with no absolute x: the joint
angles (n, rad), the joint speeds (n, rad/s), each moving module's centre relative to the
root's (x and z per joint, 2 n, m), the root's sin and cos of its angle, its x, z and angular
velocity, the distance from the wall of death to the root (m; the episode ends when it drops
below 0), and the ground's height relative to the root at ``TERRAIN_PROBES`` (m ahead of the
root; ``-OFF_COURSE_DEPTH`` where the course has no ground).

``Rem2dMorph-v0``: ``Box(-inf, inf, (11 max_joints + 14,), float32)``: a table of
``max_joints`` rows of :data:`JOINT_FEATURES` (row ``j`` is motor ``j``; ``mask`` is 1 for a
joint and 0 for padding, whose row is all 0), then the root module's :data:`ROOT_FEATURES`,
then the 11 root, wall and terrain values above. :func:`split_morph_observation` cuts it into
these parts.

## Rewards
Forward progress: the change of the root's x during the step (m). Summed over an episode it is
the root's final x minus its start x (5 m). 0 for a step that ends in numerical trouble.

## Starting State
The build pose of the blueprint at rest, root at (5, 7). With ``reset_noise_scale = s > 0``,
every joint angle and speed gets uniform noise in [-s, s] (angles kept within the joint limits).
With ``random_terrain``, each episode draws its terrain seed; ``Rem2dMorph-v0`` with several
blueprints draws one per episode. Every draw comes from ``np_random``, seeded by
``reset(seed=...)``; with neither option the start is the same for every seed.

## Episode Termination
Terminated when the wall of death passes the root, the root runs past ``bonus_x`` (100 m), or
the state becomes numerically invalid (``info["flags"]``: ``bad_state``, ``exploded``,
``fatal_error``), as in :func:`rem2d_mj.evaluate`. Truncated after ``max_steps`` (10,000).

## Arguments
``blueprint`` (a :class:`~rem2d_mj.Blueprint`, a path to a blueprint JSON file, or ``None``
for a small built-in creature; ``Rem2dMorph-v0`` also takes a list of them), ``config``
(:class:`~rem2d_mj.EvalConfig`), ``render_mode`` (``None`` or ``"rgb_array"``), ``width`` and
``height`` of rendered frames (pixels), ``reset_noise_scale`` (rad and rad/s, default 0),
``random_terrain`` (default ``False``: the config's terrain seed), and for ``Rem2dMorph-v0``
``max_joints`` (default 20). ``reset(options={"terrain_seed": k})`` picks a terrain seed.

## Version History
* v0: actions in [-1, 1] and float32 spaces; observations without the root's absolute x, with
  the wall's distance, positions relative to the root and the ground ahead; reset noise, terrain
  seeds per episode; the morphology-conditioned ``Rem2dMorph-v0``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from typing import Any, TypeAlias

import gymnasium as gym
import mujoco
import numpy as np

from rem2d_mj._registration import ENV_ID, MORPH_ENV_ID, register_envs
from rem2d_mj.blueprint import Blueprint, Node, load_blueprint
from rem2d_mj.controller import JOINT_LIMIT, MAX_TARGET, SineController
from rem2d_mj.episode import Episode, Wall
from rem2d_mj.errors import Rem2dError
from rem2d_mj.evaluation import EvalConfig, prepare
from rem2d_mj.impacts import Stepper
from rem2d_mj.mjcf import names
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.servo import Servo
from rem2d_mj.simulation import route_mujoco_warnings, substeps_for
from rem2d_mj.terrain import generate_terrain

__all__ = [
    "ENV_ID",
    "JOINT_FEATURES",
    "MAX_JOINTS",
    "MORPH_ENV_ID",
    "ROOT_FEATURES",
    "Rem2dEnv",
    "Rem2dMorphEnv",
    "default_blueprint",
    "register_envs",
    "split_morph_observation",
]

TERRAIN_PROBES = (0.0, 1.0, 2.0, 3.0, 4.0)  # m ahead of the root where the ground height is observed
OFF_COURSE_DEPTH = 10.0  # m: the ground height observed (below the root) where the course has none
N_ROOT_VALUES = 6 + len(TERRAIN_PROBES)  # sin, cos, vx, vz, angular velocity, wall distance, ground
MAX_JOINTS = 20  # joints Rem2dMorph-v0 has room for (the default module limit, 20, has 19)
JOINT_FEATURES = ("mask", "angle", "speed", "x", "z", "disc", "width", "height", "site", "depth", "parent")
ROOT_FEATURES = ("disc", "width", "height")
TERRAIN_SEEDS = 2**31  # per-episode terrain seeds are drawn from [0, TERRAIN_SEEDS)
BlueprintSource: TypeAlias = Blueprint | str | os.PathLike[str]  # a blueprint, or its file


def default_blueprint() -> Blueprint:
    """A small three-module creature used when the environment gets no blueprint."""
    return Blueprint(
        (
            Node(Rectangle(0.8, 0.6, math.pi / 2), template=0),
            Node(
                Disc(0.35, math.pi / 2), SineController(0.8, 0.0, 3.0, 0.0), parent=0, site=Site.LEFT,
                template=4
            ),
            Node(
                Rectangle(0.7, 0.5, math.pi / 2), SineController(0.8, 1.0, 3.0, 0.0), parent=0,
                site=Site.RIGHT, template=1
            ),
        )
    )


def _as_blueprint(item: Blueprint | str | os.PathLike[str]) -> Blueprint:
    return item if isinstance(item, Blueprint) else load_blueprint(item)


def _shape(module: Rectangle | Disc) -> tuple[float, float, float]:
    """(is disc, width, height) of a module (m; a disc's extent is its diameter)."""
    if isinstance(module, Disc):
        return (1.0, 2.0 * module.radius, 2.0 * module.radius)
    return (0.0, module.width, module.height)


class Rem2dEnv(gym.Env[np.ndarray, np.ndarray]):
    """The rem2d-mj creature as a gymnasium environment (see the module docstring).

    Raises:
        Rem2dError: a bad argument (a blueprint file that does not load, a negative noise scale).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        blueprint: BlueprintSource | Sequence[BlueprintSource] | None = None,
        config: EvalConfig | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        *,
        reset_noise_scale: float = 0.0,
        random_terrain: bool = False,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise Rem2dError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        if isinstance(reset_noise_scale, bool) or not (
            isinstance(
                reset_noise_scale, (int, float)
            ) and math.isfinite(reset_noise_scale) and reset_noise_scale >= 0
        ):
            raise Rem2dError(f"reset_noise_scale: expected a number >= 0, got {reset_noise_scale!r}")
        self.blueprints = self._blueprints(blueprint)
        self.config = config or EvalConfig()
        self.render_mode = render_mode
        self.reset_noise_scale = float(reset_noise_scale)
        self.random_terrain = bool(random_terrain)
        self._width, self._height = width, height
        self._renderer: mujoco.Renderer | None = None
        self._camera: Any = None
        route_mujoco_warnings()
        self._build(0, self.config.terrain.seed)
        self.action_space, self.observation_space = self._spaces()

    def _blueprints(self, blueprint: Any) -> tuple[Blueprint, ...]:
        """The blueprint argument as a tuple (one blueprint here)."""
        if blueprint is None:
            return (default_blueprint(),)
        if isinstance(blueprint, (list, tuple)):
            raise Rem2dError(
                f"{ENV_ID}: blueprint: expected one blueprint, got {len(blueprint)}; use {MORPH_ENV_ID} for "
                "several"
            )
        return (_as_blueprint(blueprint),)

    def _spaces(self) -> tuple[gym.spaces.Box, gym.spaces.Box]:
        n = self._servo.n
        actions = gym.spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        observations = gym.spaces.Box(-np.inf, np.inf, shape=(4 * n + N_ROOT_VALUES,), dtype=np.float32)
        return actions, observations

    def _build(self, index: int, terrain_seed: int) -> None:
        """Compile blueprint ``index`` on the terrain of ``terrain_seed`` and look up its elements."""
        config = self.config
        if terrain_seed != config.terrain.seed:
            config = dataclasses.replace(
                config, terrain=dataclasses.replace(config.terrain, seed=terrain_seed)
            )
        self.close()
        self.blueprint = self.blueprints[index]
        self._index, self._terrain_seed = index, terrain_seed
        self._prepared = prepare(self.blueprint, config)
        self.model = self._prepared.model
        self.data = mujoco.MjData(self.model)
        self._stepper = Stepper(self.model, self.data, substeps_for(self.model))
        self._episode = Episode(self.model, self.data, config.simulation)
        self._wall = Wall(self.model)
        self._servo = Servo.of(self.model)
        model = self.model
        self._hinge_dof = model.jnt_dofadr[self._servo.hinge_joint]
        modules = self._prepared.morphology.modules
        self._bodies = np.array([model.body(names(m.index)["body"]).id for m in modules[1:]], dtype=np.int64)
        self._terrain = generate_terrain(config.terrain)

    @property
    def root_x(self) -> float:
        """The root module's x (m), as the evaluation computes it."""
        return self._episode.root.x()

    @property
    def wall_x(self) -> float:
        """The wall of death's x (m)."""
        return self._episode.wall_x

    def _parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles (n,), joint speeds (n,), module centres relative to the root (n, 2), and
        the root, wall and terrain values (``N_ROOT_VALUES``,)."""
        model, data = self.model, self.data
        mujoco.mj_kinematics(model, data)  # body positions of this state (mj_step leaves the previous ones)
        root = self._episode.root
        x, z = root.position()
        relative = data.xpos[self._bodies][:, [0, 2]] - [x, z]
        ground = np.interp(
            x + np.asarray(TERRAIN_PROBES), self._terrain.x, self._terrain.z, left=np.nan, right=np.nan
        )
        ground = np.where(np.isnan(ground), -OFF_COURSE_DEPTH, ground - z)
        angle = root.angle()
        dx, dz, dangle = root.velocity()
        values = np.concatenate([[math.sin(angle), math.cos(angle), dx, dz, dangle, x - self.wall_x], ground])
        return data.qpos[self._servo.hinge_qpos], data.qvel[self._hinge_dof], relative, values

    def _observation(self) -> np.ndarray:
        angles, speeds, relative, values = self._parts()
        obs = np.concatenate([angles, speeds, relative.ravel(), values])
        return np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)

    def _info(self, flags: list[str]) -> dict[str, Any]:
        return {
            "root_x": self.root_x, "wall_x": self.wall_x, "flags": flags, "terrain_seed": self._terrain_seed
        }

    def _choose(self, options: dict[str, Any] | None) -> tuple[int, int]:
        """The blueprint index and terrain seed of a new episode (drawn from ``np_random``)."""
        seed = self.config.terrain.seed
        if options and "terrain_seed" in options:
            seed = options["terrain_seed"]
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise Rem2dError(f"reset options terrain_seed: expected an int >= 0, got {seed!r}")
        elif self.random_terrain:
            seed = int(self.np_random.integers(TERRAIN_SEEDS))
        index = int(self.np_random.integers(len(self.blueprints))) if len(self.blueprints) > 1 else 0
        return index, int(seed)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Back to the build pose (with noise, terrain and blueprint drawn as configured)."""
        super().reset(seed=seed)
        index, terrain_seed = self._choose(options)
        if (index, terrain_seed) != (self._index, self._terrain_seed):
            self._build(index, terrain_seed)
        mujoco.mj_resetData(self.model, self.data)
        if self.reset_noise_scale > 0 and self._servo.n:
            s, n = self.reset_noise_scale, self._servo.n
            qadr = self._servo.hinge_qpos
            self.data.qpos[qadr] = np.clip(self.np_random.uniform(-s, s, n), -JOINT_LIMIT, JOINT_LIMIT)
            self.data.qvel[self._hinge_dof] = self.np_random.uniform(-s, s, n)
        mujoco.mj_forward(self.model, self.data)
        self._episode.restart()
        return self._observation(), self._info([])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control step towards the joint targets ``action * MAX_TARGET`` (``action`` clipped to ±1)."""
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        return self.step_targets(MAX_TARGET * self._motor_values(action))

    def _motor_values(self, action: np.ndarray) -> np.ndarray:
        """The action's values for the creature's motors, in motor order."""
        return action

    def step_targets(self, targets: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control step towards joint ``targets`` in radians (motor order, not clipped).

        :meth:`step` scales its action to these; given the blueprint's own sine targets
        (:meth:`rem2d_mj.evaluation.Prepared.targets`) this reproduces :func:`rem2d_mj.evaluate`
        bit for bit.
        """
        episode = self._episode
        before = episode.x
        if self._servo.n:
            self._servo.drive(self.data, np.asarray(targets, dtype=np.float64))
        try:
            self._stepper()
        except mujoco.FatalError:
            episode.fail()
        else:
            episode.end_step()
        if episode.is_over or episode.is_truncated:
            episode.finish()  # the evaluation's check after its last step
        reward = 0.0 if episode.flags else episode.x - before
        terminated = episode.is_over
        truncated = episode.is_truncated and not terminated
        return self._observation(), float(reward), terminated, truncated, self._info(list(episode.flags))

    def render(self) -> np.ndarray | None:
        """An RGB frame (``render_mode="rgb_array"``) from the side camera, the wall drawn."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        from rem2d_mj import render as _render  # lazy: imports the GL backend

        root = self._episode.root
        if self._renderer is None:
            self._renderer = _render.make_renderer(self.model, self._width, self._height)
            self._camera = _render.follow_camera(root.x0, root.z0)
        self._wall.show(self.data, self._episode.wall_x)
        mujoco.mj_kinematics(self.model, self.data)
        self._renderer.update_scene(self.data, self._camera.follow(*root.position()))
        return self._renderer.render()

    def close(self) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class Rem2dMorphEnv(Rem2dEnv):
    """``Rem2d-v0`` with fixed-size, masked spaces for any creature (see the module docstring).

    Args:
        blueprint: one blueprint (or file) or a list of them, one drawn per episode.
        max_joints: the joints the spaces have room for.
        **kwargs: as :class:`Rem2dEnv`.

    Raises:
        Rem2dError: a blueprint has more than ``max_joints`` joints, or the list is empty.
    """

    def __init__(
        self,
        blueprint: BlueprintSource | Sequence[BlueprintSource] | None = None,
        config: EvalConfig | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        *,
        max_joints: int = MAX_JOINTS,
        reset_noise_scale: float = 0.0,
        random_terrain: bool = False,
    ) -> None:
        if isinstance(max_joints, bool) or not isinstance(max_joints, int) or max_joints < 1:
            raise Rem2dError(f"{MORPH_ENV_ID}: max_joints: expected an int >= 1, got {max_joints!r}")
        self.max_joints = max_joints
        super().__init__(
            blueprint, config, render_mode, width, height,
            reset_noise_scale=reset_noise_scale, random_terrain=random_terrain,
        )

    def _blueprints(self, blueprint: Any) -> tuple[Blueprint, ...]:
        if blueprint is None:
            return (default_blueprint(),)
        items = tuple(blueprint) if isinstance(blueprint, (list, tuple)) else (blueprint,)
        if not items:
            raise Rem2dError(f"{MORPH_ENV_ID}: blueprint: expected at least one blueprint, got an empty list")
        return tuple(_as_blueprint(b) for b in items)

    def _spaces(self) -> tuple[gym.spaces.Box, gym.spaces.Box]:
        size = len(JOINT_FEATURES) * self.max_joints + len(ROOT_FEATURES) + N_ROOT_VALUES
        actions = gym.spaces.Box(-1.0, 1.0, shape=(self.max_joints,), dtype=np.float32)
        return actions, gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)

    def _build(self, index: int, terrain_seed: int) -> None:
        super()._build(index, terrain_seed)
        if self._servo.n > self.max_joints:
            raise Rem2dError(
                f"{MORPH_ENV_ID}: blueprint {index} has {self._servo.n} joints; max_joints is "
                f"{self.max_joints}"
            )
        modules = self._prepared.morphology.modules
        slot = {m.index: k for k, m in enumerate(modules)}  # 0 = the root, k = motor k - 1
        table = np.zeros((self.max_joints, len(JOINT_FEATURES)))
        for j, placed in enumerate(modules[1:]):
            node = placed.node
            table[j, 5:8] = _shape(node.module)
            table[j, 8] = node.site.sign if node.site is not None else 0.0
            table[j, 9] = self.blueprint.node_depth(placed.index) - 1
            table[j, 10] = slot.get(node.parent, 0) if node.parent is not None else 0
        table[: self._servo.n, 0] = 1.0
        self._table = table
        self._root_features = np.array(_shape(modules[0].node.module))

    def _motor_values(self, action: np.ndarray) -> np.ndarray:
        return action[: self._servo.n]

    def _observation(self) -> np.ndarray:
        angles, speeds, relative, values = self._parts()
        n = self._servo.n
        table = self._table.copy()
        table[:n, 1], table[:n, 2], table[:n, 3:5] = angles, speeds, relative
        obs = np.concatenate([table.ravel(), self._root_features, values])
        return np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)

    def _info(self, flags: list[str]) -> dict[str, Any]:
        return {**super()._info(flags), "blueprint": self._index, "joints": self._servo.n}


def split_morph_observation(obs: np.ndarray, max_joints: int = MAX_JOINTS) -> dict[str, np.ndarray]:
    """A ``Rem2dMorph-v0`` observation (or a batch, shape (..., size)) cut into its parts.

    Returns:
        ``joints`` (..., max_joints, len(JOINT_FEATURES)), ``mask`` (..., max_joints),
        ``root`` (..., len(ROOT_FEATURES)) and ``state`` (..., 11): the root, wall and terrain values.
    """
    obs = np.asarray(obs)
    cut = len(JOINT_FEATURES) * max_joints
    joints = obs[..., :cut].reshape(*obs.shape[:-1], max_joints, len(JOINT_FEATURES))
    return {
        "joints": joints,
        "mask": joints[..., 0],
        "root": obs[..., cut : cut + len(ROOT_FEATURES)],
        "state": obs[..., cut + len(ROOT_FEATURES) :],
    }
