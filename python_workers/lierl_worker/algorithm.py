"""The paper's DDPG+HER (and TD3) as small subclasses of SB3's: exploration mix and time accounting.

SB3 has no knob for the authors' exploration (per sample: with probability 1 − p add N(0, σ), with
probability p replace the action by a uniform one, then clip), so `_sample_action` is overridden.
`train` is wrapped to measure the wall seconds spent in gradient updates (SPEC §5 "train time").
"""

from __future__ import annotations

import time

import numpy as np
from stable_baselines3 import DDPG, TD3


class PaperExploration:
    """Mixin: the authors' Gaussian/uniform exploration mix and a train-time counter."""

    noise_sigma: float = 0.2
    noise_uniform_prob: float = 0.3
    train_seconds: float = 0.0

    def configure_exploration(self, sigma: float, uniform_prob: float, seed: int) -> None:
        self.noise_sigma = sigma
        self.noise_uniform_prob = uniform_prob
        self.exploration_rng = np.random.default_rng(seed)
        self.train_seconds = 0.0

    def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
        rng = self.exploration_rng
        shape = (n_envs, *self.action_space.shape)
        uniform = rng.uniform(-1.0, 1.0, shape).astype(np.float32)
        if self.num_timesteps < learning_starts:
            scaled = uniform
        else:
            policy_action, _ = self.predict(self._last_obs, deterministic=True)
            greedy = self.policy.scale_action(policy_action)
            noisy = greedy + rng.normal(0.0, self.noise_sigma, shape).astype(np.float32)
            replace = rng.random((n_envs, 1)) < self.noise_uniform_prob
            scaled = np.clip(np.where(replace, uniform, noisy), -1.0, 1.0)
        # Scaled actions live in [-1, 1]; unscaling maps quat_plus's w onto [0, 1].
        return self.policy.unscale_action(scaled), scaled

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        start = time.perf_counter()
        super().train(gradient_steps, batch_size)
        self.train_seconds += time.perf_counter() - start


class PaperDDPG(PaperExploration, DDPG):
    pass


class PaperTD3(PaperExploration, TD3):
    pass


ALGORITHM_CLASSES = {"ddpg": PaperDDPG, "td3": PaperTD3}
