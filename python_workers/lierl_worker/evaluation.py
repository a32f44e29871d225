"""Noise-free evaluation (SPEC §5): success rate, mean reward per step and mean final angle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Evaluation:
    success_rate: float  # fraction of episodes with reward 0 at their last step
    mean_reward: float  # mean reward per step over all episodes
    mean_final_angle: float  # rad, geodesic angle to the goal at the last step


def evaluate(model, make_env, episodes: int, episode_steps: int, seed: int, n_envs: int = 32) -> Evaluation:
    """Run `episodes` deterministic episodes on fresh environments from `make_env(n)`."""
    n = min(n_envs, episodes)
    env = make_env(n)
    env.seed(seed)
    successes, rewards, angles = [], [], []
    remaining = episodes
    while remaining > 0:
        obs = env.reset()
        episode_rewards = np.zeros((episode_steps, n), dtype=np.float64)
        for t in range(episode_steps):
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, _, infos = env.step(action)
            episode_rewards[t] = reward
        take = min(n, remaining)
        last_angles = np.array([info["angle"] for info in infos])
        successes.append(episode_rewards[-1, :take] == 0.0)
        rewards.append(episode_rewards[:, :take].ravel())
        angles.append(last_angles[:take])
        remaining -= take
    env.close()
    return Evaluation(
        success_rate=float(np.concatenate(successes).mean()),
        mean_reward=float(np.concatenate(rewards).mean()),
        mean_final_angle=float(np.concatenate(angles).mean()),
    )
