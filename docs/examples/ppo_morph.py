"""PPO (stable-baselines3) on Rem2dMorph-v0: one policy, one vector environment, several creatures.

    pip install stable-baselines3            # brings torch; rem2d-mj itself does not need it
    python docs/examples/ppo_morph.py        # a few thousand steps: shows it runs, not a gait

Each sub-environment holds a different random blueprint; their spaces are the same because the
morphology-conditioned environment pads every creature to 20 joints and describes each joint's
module in the observation (docs: the module docstring of rem2d_mj.env).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from rem2d_mj import get_encoding

N_ENVS = 4
TIMESTEPS = 4096
SEED = 0


def blueprints(n: int, seed: int) -> list:
    """``n`` random direct-encoding blueprints with at least one joint."""
    encoding = get_encoding("direct")
    rng = np.random.default_rng(seed)
    found = []
    while len(found) < n:
        blueprint = encoding.develop(encoding.random_genome(rng))
        if len(blueprint) > 1:
            found.append(blueprint)
    return found


def vector_env(creatures: list, seed: int):  # noqa: ANN201 (stable-baselines3's VecEnv)
    """One sub-environment per creature, each recording its episodes' returns."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make(blueprint):  # noqa: ANN001, ANN202
        return lambda: Monitor(
            gym.make("rem2d_mj:Rem2dMorph-v0", blueprint=blueprint, reset_noise_scale=0.05)
        )

    env = DummyVecEnv([make(b) for b in creatures])
    env.seed(seed)
    return env


def main(timesteps: int = TIMESTEPS, n_envs: int = N_ENVS, seed: int = SEED) -> float:
    """Train PPO for ``timesteps`` steps; returns the mean return of the episodes it finished (m)."""
    from stable_baselines3 import PPO

    env = vector_env(blueprints(n_envs, seed), seed)
    n_steps = max(16, timesteps // (4 * n_envs))  # four rollouts
    model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=min(64, n_steps * n_envs), seed=seed)
    model.learn(total_timesteps=timesteps)
    env.close()
    returns = [episode["r"] for episode in model.ep_info_buffer]
    return float(np.mean(returns)) if returns else float("nan")


if __name__ == "__main__":
    print(f"mean return of the finished episodes: {main():.3f} m")
