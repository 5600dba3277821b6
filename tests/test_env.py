"""The gymnasium environments: registration, checkers, spaces, and the same episode as the evaluation."""

from __future__ import annotations

import runpy
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rem2d_mj.blueprint import Blueprint, Node, save_blueprint
from rem2d_mj.controller import MAX_TARGET, SineController
from rem2d_mj.env import (
    ENV_ID,
    JOINT_FEATURES,
    MAX_JOINTS,
    MORPH_ENV_ID,
    N_ROOT_VALUES,
    Rem2dEnv,
    Rem2dMorphEnv,
    default_blueprint,
    split_morph_observation,
)
from rem2d_mj.errors import Rem2dError
from rem2d_mj.evaluation import evaluate, prepare
from rem2d_mj.modules import Disc, Rectangle, Site

EXAMPLE = Path(__file__).parents[1] / "docs" / "examples" / "ppo_morph.py"


def chain(n: int) -> Blueprint:
    """A root with ``n`` modules stacked on its top site."""
    nodes = [Node(Rectangle(0.6, 0.6, 1.0))]
    for i in range(n):
        nodes.append(Node(Disc(0.3, 1.0), SineController(0.9, 0.1 * i, 4.0, 0.3), parent=i, site=Site.TOP))
    return Blueprint(tuple(nodes))


def run_episode(env: Rem2dEnv, act) -> tuple[list[float], list[float]]:  # noqa: ANN001
    """Root x and reward of every step until the episode ends; ``act(k)`` is step k's call."""
    xs, rewards = [], []
    k = 0
    while True:
        k += 1
        _, reward, terminated, truncated, info = act(k)
        xs.append(info["root_x"])
        rewards.append(reward)
        if terminated or truncated:
            return xs, rewards


@pytest.mark.parametrize("env", [Rem2dEnv(render_mode="rgb_array"), Rem2dMorphEnv(render_mode="rgb_array"),
                                 Rem2dMorphEnv([chain(2), chain(4)], reset_noise_scale=0.1,
                                               random_terrain=True)],
                         ids=["Rem2d", "Rem2dMorph", "Rem2dMorph-noise-terrain"])
def test_gymnasium_env_checker_passes(env: Rem2dEnv) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the checker's advice on unbounded boxes
        check_env(env, skip_render_check=env.render_mode is None)


def test_make_works_in_a_fresh_interpreter_and_import_stays_cheap() -> None:
    code = (
        "import sys, gymnasium as gym\n"
        "env = gym.make('rem2d_mj:Rem2d-v0'); obs, _ = env.reset(seed=0)\n"
        "morph = gym.make('rem2d_mj:Rem2dMorph-v0'); m, _ = morph.reset(seed=0)\n"
        "print(obs.shape[0], m.shape[0], env.spec.id, morph.spec.id)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == [
        str(4 * 2 + N_ROOT_VALUES), str(len(JOINT_FEATURES) * MAX_JOINTS + 3 + N_ROOT_VALUES), ENV_ID,
        MORPH_ENV_ID
    ]
    lazy = (
        "import sys, rem2d_mj, gymnasium as gym; "
        "print('rem2d_mj.env' in sys.modules, 'Rem2d-v0' in gym.registry)"
    )
    assert subprocess.run(
        [sys.executable, "-c", lazy], capture_output=True, text=True, check=True
    ).stdout.split() == ["False", "True"]


def test_makes_from_a_blueprint_file(tmp_path: Path) -> None:
    save_blueprint(default_blueprint(), tmp_path / "b.json")
    env = gym.make(ENV_ID, blueprint=str(tmp_path / "b.json"))
    obs, info = env.reset(seed=1)
    assert obs.shape == env.observation_space.shape == (4 * 2 + N_ROOT_VALUES,)
    assert info["root_x"] == pytest.approx(5.0)


def test_spaces_are_float32_and_actions_normalised() -> None:
    env = Rem2dEnv(chain(3))
    assert env.action_space.dtype == env.observation_space.dtype == np.float32
    assert env.action_space.shape == (3,)
    assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)
    obs, _ = env.reset()
    assert obs.dtype == np.float32


def test_sine_targets_reproduce_the_evaluation_bit_for_bit() -> None:
    bp = default_blueprint()
    env = Rem2dEnv(bp)
    targets = prepare(bp).targets
    env.reset()
    xs, rewards = run_episode(env, lambda k: env.step_targets(targets(k, 1)[0]))
    result = evaluate(bp)
    assert len(xs) == result.steps
    assert xs[-2] == result.fitness  # the last x before the wall passed the root
    assert sum(rewards) == pytest.approx(xs[-1] - 5.0)


def test_normalised_sine_actions_follow_the_evaluation() -> None:
    bp = chain(3)
    env = Rem2dEnv(bp)
    targets = prepare(bp).targets
    env.reset()
    xs, _ = run_episode(env, lambda k: env.step(targets(k, 1)[0] / MAX_TARGET))
    result = evaluate(bp)
    assert len(xs) == result.steps
    assert xs[-2] == pytest.approx(result.fitness, abs=1e-9)  # the scaling costs an ulp per target


def test_observation_holds_the_wall_distance_and_relative_positions() -> None:
    env = Rem2dEnv(chain(2))
    obs, info = env.reset()
    n = 2
    assert obs[4 * n + 5] == pytest.approx(info["root_x"] - info["wall_x"])  # 5 m at the start
    rel = obs[2 * n : 4 * n].reshape(n, 2)
    assert rel[0] == pytest.approx([0.0, 0.6], abs=1e-6) and rel[1][1] > rel[0][1]  # stacked on the top site
    assert obs[4 * n + 6] == pytest.approx(-2.0)  # the flat start is 2 m below the root
    for _ in range(60):
        obs, _, _, _, info = env.step(np.ones(n))
    assert obs[4 * n + 5] == pytest.approx(info["root_x"] - info["wall_x"], abs=1e-5)
    assert not np.any(np.isclose(obs, info["root_x"]))  # no absolute x


def test_actions_are_clipped_and_joint_limits_hold() -> None:
    env = Rem2dEnv()
    env.reset()
    for _ in range(20):
        obs, *_ = env.step(np.full(env.action_space.shape, 10.0))
    assert np.isfinite(obs).all()
    assert np.all(np.abs(obs[:2]) <= np.pi / 2 + 0.05)


def test_reset_noise_and_terrain_are_off_by_default_and_seeded() -> None:
    plain = Rem2dEnv(chain(2))
    assert np.array_equal(plain.reset(seed=1)[0], plain.reset(seed=2)[0])
    noisy = Rem2dEnv(chain(2), reset_noise_scale=0.2, random_terrain=True)
    a, info_a = noisy.reset(seed=1)
    b, info_b = noisy.reset(seed=2)
    c, info_c = noisy.reset(seed=1)
    assert not np.array_equal(a, b) and np.array_equal(a, c)
    assert info_a["terrain_seed"] == info_c["terrain_seed"] != info_b["terrain_seed"]
    assert noisy.reset(options={"terrain_seed": 4})[1]["terrain_seed"] == 4
    assert plain.reset()[1]["terrain_seed"] == 4  # the config's course


def test_morph_env_pads_masks_and_describes_the_joints() -> None:
    env = Rem2dMorphEnv(chain(3))
    obs, info = env.reset()
    assert env.action_space.shape == (MAX_JOINTS,) and info["joints"] == 3
    parts = split_morph_observation(obs)
    assert parts["mask"].tolist() == [1.0] * 3 + [0.0] * (MAX_JOINTS - 3)
    assert not parts["joints"][3:].any()
    disc, width, depth, parent = (JOINT_FEATURES.index(k) for k in ("disc", "width", "depth", "parent"))
    assert parts["joints"][:3, disc].tolist() == [1.0, 1.0, 1.0]
    assert parts["joints"][:3, width] == pytest.approx([0.6] * 3)
    assert parts["joints"][:3, depth].tolist() == [1.0, 2.0, 3.0]
    assert parts["joints"][:3, parent].tolist() == [0.0, 1.0, 2.0]  # 0 = the root, k = joint k - 1
    assert parts["root"] == pytest.approx([0.0, 0.6, 0.6])
    padded = np.zeros(MAX_JOINTS)
    padded[:3] = 0.5
    a = env.step(padded)[0]
    env.reset()
    padded[3:] = -1.0  # the padding is ignored
    assert np.array_equal(a, env.step(padded)[0])


def test_one_vector_env_holds_different_blueprints() -> None:
    vec = gym.vector.SyncVectorEnv(
        [
            lambda: gym.make(MORPH_ENV_ID, blueprint=chain(1)),
            lambda: gym.make(MORPH_ENV_ID, blueprint=chain(4))
        ]
    )
    obs, info = vec.reset(seed=0)
    assert obs.shape == (2, vec.single_observation_space.shape[0]) and info["joints"].tolist() == [1, 4]
    for _ in range(5):
        obs, *_ = vec.step(vec.action_space.sample())
    assert np.isfinite(obs).all()
    vec.close()


def test_morph_env_draws_a_blueprint_per_episode() -> None:
    env = Rem2dMorphEnv([chain(1), chain(2), chain(3)])
    seen = {env.reset(seed=s)[1]["joints"] for s in range(12)}
    assert seen == {1, 2, 3}
    assert env.reset(seed=5)[1]["joints"] == env.reset(seed=5)[1]["joints"]


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Rem2dEnv([chain(1), chain(2)]), "use Rem2dMorph-v0"),
        (lambda: Rem2dMorphEnv(chain(3), max_joints=2), "3 joints; max_joints is 2"),
        (lambda: Rem2dEnv(reset_noise_scale=-1), "reset_noise_scale"),
        (lambda: Rem2dEnv(render_mode="human"), "render_mode"),
    ],
)
def test_bad_arguments_are_one_line_errors(make, message: str) -> None:  # noqa: ANN001
    with pytest.raises(Rem2dError, match=message):
        make()


def test_render_gives_frames() -> None:
    env = Rem2dEnv(render_mode="rgb_array", width=64, height=48)
    env.reset()
    frame = env.render()
    assert frame is not None and frame.shape == (48, 64, 3) and frame.std() > 0
    env.close()


def test_stable_baselines3_checker_and_the_ppo_example() -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        sb3_check_env(Rem2dEnv(chain(2)))
        sb3_check_env(Rem2dMorphEnv([chain(1), chain(3)], reset_noise_scale=0.05))
    example = runpy.run_path(str(EXAMPLE), run_name="example")
    # trains end to end (nan: no episode ended)
    assert isinstance(example["main"](timesteps=128, n_envs=2), float)
