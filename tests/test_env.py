"""The gymnasium environment: env checker, registration, and the same trajectory as the evaluation."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rem2d_mj.blueprint import save_blueprint
from rem2d_mj.env import ENV_ID, Rem2dEnv, default_blueprint
from rem2d_mj.evaluation import evaluate, prepare


def test_env_checker_passes() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the checker's advice on unbounded boxes
        check_env(Rem2dEnv(render_mode="rgb_array"), skip_render_check=False)


def test_registered_and_makes_from_a_blueprint_file(tmp_path: Path) -> None:
    save_blueprint(default_blueprint(), tmp_path / "b.json")
    env = gym.make(ENV_ID, blueprint=str(tmp_path / "b.json"))
    obs, info = env.reset(seed=1)
    assert obs.shape == env.observation_space.shape == (2 * 2 + 6,)
    assert info["root_x"] == pytest.approx(5.0)


def test_sine_targets_in_the_env_reproduce_the_evaluation() -> None:
    bp = default_blueprint()
    env = Rem2dEnv(bp)
    targets = prepare(bp).targets
    env.reset()
    xs, rewards = [], []
    k = 0
    while True:
        k += 1
        obs, reward, terminated, truncated, info = env.step(targets(k, 1)[0])
        xs.append(info["root_x"])
        rewards.append(reward)
        if terminated or truncated:
            break
    result = evaluate(bp)
    assert len(xs) == result.steps
    assert xs[-2] == result.fitness  # bit for bit: the last x before the wall passed the root
    assert sum(rewards) == pytest.approx(xs[-1] - 5.0)


def test_render_gives_frames() -> None:
    env = Rem2dEnv(render_mode="rgb_array", width=64, height=48)
    env.reset()
    frame = env.render()
    assert frame is not None and frame.shape == (48, 64, 3) and frame.std() > 0
    env.close()


def test_actions_are_clipped_and_observations_finite() -> None:
    env = Rem2dEnv()
    env.reset()
    for _ in range(20):
        obs, *_ = env.step(np.full(env.action_space.shape, 10.0))
    assert np.isfinite(obs).all()
    assert np.all(np.abs(obs[:2]) <= np.pi / 2 + 0.05)  # joint limits hold
