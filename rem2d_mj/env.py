"""A gymnasium environment over the rem2d-mj simulation.

## Description
A modular 2D creature, built from a blueprint, on the paper's course. Each step is one 50 Hz
control step (the physics substeps as in :mod:`rem2d_mj.simulation`). A vertical wall of death
moves right at 2 m/s from x = 0; the episode ends when it passes the creature's root module.

## Action Space
``Box(-MAX_TARGET, MAX_TARGET, (n_joints,))`` with ``MAX_TARGET = 1 + pi``: the target angle of
every joint (radians, about the build pose; the joints stop at +-pi/2), in motor order (the
expressed modules in blueprint order, root excluded). Each step commands the motors towards them
as the evaluation does (:mod:`rem2d_mj.servo`).

## Observation Space
``Box(-inf, inf, (2 n_joints + 6,))``: joint angles, joint speeds, then the root's x, z and
angle, then its x, z and angular velocity.

## Rewards
Forward progress: the change of the root's x during the step (m). Summed over an episode it is
the root's final x minus its start x (5 m).

## Starting State
The build pose of the blueprint at rest, root at (5, 7). Deterministic: the simulation has no
noise, so ``reset(seed=...)`` gives the same observation for every seed.

## Episode Termination
Terminated when the wall of death passes the root, the root runs past x = 100, or the state
becomes numerically invalid (``info["flags"]``). Truncated after ``max_steps`` (10,000) steps.

## Arguments
``blueprint`` (a :class:`~rem2d_mj.Blueprint`, a path to a blueprint JSON file, or ``None``
for a small built-in creature), ``config`` (:class:`~rem2d_mj.EvalConfig`), ``render_mode``
(``None`` or ``"rgb_array"``), ``width`` and ``height`` of rendered frames.

## Version History
* v0: first version.
"""

from __future__ import annotations

import math
import os
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from rem2d_mj.blueprint import Blueprint, Node, load_blueprint
from rem2d_mj.controller import MAX_TARGET, SineController
from rem2d_mj.evaluation import EvalConfig, prepare
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.servo import Servo
from rem2d_mj.simulation import route_mujoco_warnings, substeps_for

__all__ = ["ENV_ID", "Rem2dEnv", "default_blueprint", "register_envs"]

ENV_ID = "Rem2d-v0"


def default_blueprint() -> Blueprint:
    """A small three-module creature used when the environment gets no blueprint."""
    return Blueprint(
        (
            Node(Rectangle(0.8, 0.6, math.pi / 2), template=0),
            Node(Disc(0.35, math.pi / 2), SineController(0.8, 0.0, 3.0, 0.0), parent=0, site=Site.LEFT, template=4),
            Node(Rectangle(0.7, 0.5, math.pi / 2), SineController(0.8, 1.0, 3.0, 0.0), parent=0, site=Site.RIGHT, template=1),
        )
    )


class Rem2dEnv(gym.Env[np.ndarray, np.ndarray]):
    """The rem2d-mj creature as a gymnasium environment (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        blueprint: Blueprint | str | os.PathLike[str] | None = None,
        config: EvalConfig | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        if blueprint is None:
            blueprint = default_blueprint()
        elif not isinstance(blueprint, Blueprint):
            blueprint = load_blueprint(blueprint)
        self.blueprint = blueprint
        self.config = config or EvalConfig()
        self.render_mode = render_mode
        self._width, self._height = width, height
        route_mujoco_warnings()
        self._prepared = prepare(blueprint, self.config)
        self.model = self._prepared.model
        self.data = mujoco.MjData(self.model)
        self._substeps = substeps_for(self.model)
        root = self._prepared.morphology.modules[0]
        self._root0 = (root.x, root.z)
        self._servo = Servo.of(self.model)
        n = self._servo.n
        self._qadr = self._servo.hinge_qpos
        self._dadr = self.model.jnt_dofadr[self._servo.hinge_joint]
        self.action_space = gym.spaces.Box(-MAX_TARGET, MAX_TARGET, shape=(n,), dtype=np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(2 * n + 6,), dtype=np.float64)
        self._warnings = [
            self.data.warning[int(w)]
            for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
        ]
        self._renderer: mujoco.Renderer | None = None
        self._camera: Any = None
        self._step = 0
        self._wall = 0.0

    @property
    def root_x(self) -> float:
        """The root module's x (m)."""
        return self._root0[0] + float(self.data.qpos[0])

    def _observation(self) -> np.ndarray:
        q, v = self.data.qpos, self.data.qvel
        root = [self._root0[0] + q[0], self._root0[1] + q[1], q[2], v[0], v[1], v[2]]
        return np.concatenate([q[self._qadr], v[self._dadr], root]).astype(np.float64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Back to the build pose; ``seed`` only seeds ``np_random`` (the dynamics are noise-free)."""
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self._step = 0
        self._wall = 0.0
        return self._observation(), {"root_x": self.root_x, "wall_x": 0.0}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control step with joint targets ``action`` (clipped to the action space)."""
        sim = self.config.simulation
        before = self.root_x
        if self._servo.n:
            self._servo.drive(self.data, np.clip(np.asarray(action, dtype=np.float64), -MAX_TARGET, MAX_TARGET))
        self._step += 1
        flags: list[str] = []
        try:
            mujoco.mj_step(self.model, self.data, nstep=self._substeps)
        except mujoco.FatalError:
            flags.append("fatal_error")
        if any(w.number for w in self._warnings):
            flags.append("bad_state")
        x = self.root_x
        self._wall += sim.wall_speed  # a running sum, as in rem2d_mj.simulation
        wall = self._wall
        obs = self._observation()
        if not flags and not np.isfinite(obs).all():
            flags.append("non_finite")
        terminated = bool(flags) or wall > x or x < 0.0 or x > sim.bonus_x
        truncated = not terminated and self._step >= sim.max_steps
        reward = 0.0 if flags else x - before
        if flags:
            obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)
        return obs, float(reward), terminated, truncated, {"root_x": x, "wall_x": wall, "flags": flags}

    def render(self) -> np.ndarray | None:
        """An RGB frame (``render_mode="rgb_array"``) from the side camera, the wall drawn."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        from rem2d_mj import render as _render  # lazy: imports the GL backend

        if self._renderer is None:
            self._renderer = _render.make_renderer(self.model, self._width, self._height)
            self._camera = _render.follow_camera(*self._root0)
        wall_id = self.model.body("wall").mocapid[0]
        self.data.mocap_pos[wall_id] = [self._wall, 0.0, 0.0]
        mujoco.mj_kinematics(self.model, self.data)
        q = self.data.qpos
        self._renderer.update_scene(self.data, self._camera.follow(self._root0[0] + q[0], self._root0[1] + q[1]))
        return self._renderer.render()

    def close(self) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def register_envs() -> None:
    """Register ``Rem2d-v0`` with gymnasium (idempotent; also run by gymnasium's plugin hook)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="rem2d_mj.env:Rem2dEnv")


register_envs()
