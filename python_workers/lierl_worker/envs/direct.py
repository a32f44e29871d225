"""Task A, direct orientation control (SPEC §3 A): the state is an orientation, the action rotates it.

This module owns the task's dynamics, reward and observation encoding, in two forms that share one
batched core: `DirectOrientationVecEnv`, an SB3 `VecEnv` stepping n copies in one call each to the
orientation wheel (what training uses), and `DirectOrientationEnv`, the single gymnasium goal
environment registered as ``lierl/DirectOrientation-v0``. All orientation math is in the wheel.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import lierl_orientation as lo
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

PAPER_MAX_ANGLE = 0.1 * math.pi
PAPER_SUCCESS_THRESHOLD = 0.1  # rad, geodesic angle to the goal
PAPER_EPISODE_STEPS = 50
PAPER_TANGENT_SCALE = math.pi / math.sqrt(3.0)


def observation_bound(state_repr: str) -> float:
    """Per-component bound of the authors' observation encoding (tangent's norm is at most √3)."""
    return math.sqrt(3.0) if state_repr == "tangent" else 1.0


def goal_space(state_repr: str) -> spaces.Box:
    bound = observation_bound(state_repr)
    return spaces.Box(-bound, bound, shape=(lo.size(state_repr),), dtype=np.float32)


def action_space(action_repr: str) -> spaces.Box:
    """[-1, 1]^d, except quat_plus's w, which lives in [0, 1] (SPEC §2)."""
    size = lo.action_size(action_repr)
    low = -np.ones(size, dtype=np.float32)
    if action_repr == "quat_plus":
        low[3] = 0.0
    return spaces.Box(low, np.ones(size, dtype=np.float32), dtype=np.float32)


class DirectOrientationCore:
    """n copies of task A as arrays: orientations and goals as (n, 4) quaternions (x, y, z, w)."""

    render_mode = None  # nothing to render; SB3 asks

    def __init__(
        self,
        n: int,
        state_repr: str = "tangent",
        action_repr: str = "tangent",
        max_angle: float = PAPER_MAX_ANGLE,
        success_threshold: float = PAPER_SUCCESS_THRESHOLD,
        episode_steps: int = PAPER_EPISODE_STEPS,
        tangent_scale: float = PAPER_TANGENT_SCALE,
    ):
        if state_repr not in lo.REPRESENTATIONS:
            raise ValueError(f"unknown state_repr {state_repr!r} (known: {', '.join(lo.REPRESENTATIONS)})")
        if action_repr not in lo.ACTION_REPRESENTATIONS:
            raise ValueError(
                f"unknown action_repr {action_repr!r} (known: {', '.join(lo.ACTION_REPRESENTATIONS)})"
            )
        self.n = n
        self.state_repr = state_repr
        self.action_repr = action_repr
        self.max_angle = float(max_angle)
        self.success_threshold = float(success_threshold)
        self.episode_steps = int(episode_steps)
        self.tangent_scale = float(tangent_scale)
        self.bound = observation_bound(state_repr)
        self.state = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (n, 1))
        self.goal = self.state.copy()
        self.t = np.zeros(n, dtype=np.int64)
        self.rng = np.random.default_rng()

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def _random_quats(self, k: int) -> np.ndarray:
        return lo.random_quat(k, int(self.rng.integers(2**63 - 1)))

    def reset(self, index: np.ndarray | slice = slice(None)) -> None:
        k = len(self.t[index])
        self.state[index] = self._random_quats(k)
        self.goal[index] = self._random_quats(k)
        self.t[index] = 0

    def encode(self, quats: np.ndarray) -> np.ndarray:
        obs = lo.from_quat(quats, self.state_repr, observation=True).astype(np.float32)
        return np.clip(obs, -self.bound, self.bound, out=obs)

    def observation(self) -> dict[str, np.ndarray]:
        current = self.encode(self.state)
        return {"observation": current, "achieved_goal": current.copy(), "desired_goal": self.encode(self.goal)}

    def reward_from_quats(self, state: np.ndarray, goal: np.ndarray) -> np.ndarray:
        angle = lo.distance(state, goal)
        return np.where(angle <= self.success_threshold, 0.0, -1.0).astype(np.float32)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """Sparse reward decoded from the observation encoding, so HER relabelling works."""
        achieved = lo.to_quat(np.asarray(achieved_goal, dtype=np.float64), self.state_repr, observation=True)
        desired = lo.to_quat(np.asarray(desired_goal, dtype=np.float64), self.state_repr, observation=True)
        return self.reward_from_quats(achieved, desired)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply one action per copy; return (reward, angle to goal, truncated)."""
        actions = np.asarray(actions, dtype=np.float64).reshape(self.n, -1)
        self.state = lo.apply_action(
            self.state, actions, self.action_repr, self.max_angle, tangent_scale=self.tangent_scale
        )
        self.t += 1
        angle = lo.distance(self.state, self.goal)
        reward = np.where(angle <= self.success_threshold, 0.0, -1.0).astype(np.float32)
        return reward, angle, self.t >= self.episode_steps


class DirectOrientationVecEnv(VecEnv):
    """n parallel task-A environments stepped in one batched call; autoreset keeps the final observation."""

    def __init__(self, n_envs: int, **task: Any):
        self.core = DirectOrientationCore(n_envs, **task)
        obs_space = spaces.Dict(
            {
                "observation": goal_space(self.core.state_repr),
                "achieved_goal": goal_space(self.core.state_repr),
                "desired_goal": goal_space(self.core.state_repr),
            }
        )
        super().__init__(n_envs, obs_space, action_space(self.core.action_repr))
        self._actions: np.ndarray | None = None

    def reset(self):
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        if seed is not None:
            self.core.seed(seed)
        self._reset_seeds()
        self.core.reset()
        return self.core.observation()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        reward, angle, truncated = self.core.step(self._actions)
        obs = self.core.observation()
        infos: list[dict[str, Any]] = [
            {"is_success": bool(r == 0.0), "angle": float(a)} for r, a in zip(reward, angle)
        ]
        done = truncated.copy()
        if done.any():
            finished = np.flatnonzero(done)
            for i in finished:
                infos[i]["terminal_observation"] = {key: value[i].copy() for key, value in obs.items()}
                infos[i]["TimeLimit.truncated"] = True
            self.core.reset(finished)
            fresh = self.core.observation()
            for key in obs:
                obs[key][finished] = fresh[key][finished]
        return obs, reward, done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.core, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.core, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        if method_name == "compute_reward":
            achieved, desired = method_args[0], method_args[1]
            reward = self.core.compute_reward(achieved, desired)
            return [reward] * len(list(self._get_indices(indices)))
        raise AttributeError(f"DirectOrientationVecEnv has no per-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


class DirectOrientationEnv(gym.Env):
    """One task-A environment: ``gymnasium.make("lierl/DirectOrientation-v0", state_repr=..., action_repr=...)``.

    Observations are dicts (``observation``, ``achieved_goal``, ``desired_goal``), each the orientation
    in the state representation's observation encoding. Episodes truncate after ``episode_steps``
    steps and never terminate.
    """

    metadata = {"render_modes": []}

    def __init__(self, **task: Any):
        self.core = DirectOrientationCore(1, **task)
        self.observation_space = spaces.Dict(
            {
                "observation": goal_space(self.core.state_repr),
                "achieved_goal": goal_space(self.core.state_repr),
                "desired_goal": goal_space(self.core.state_repr),
            }
        )
        self.action_space = action_space(self.core.action_repr)

    def _obs(self) -> dict[str, np.ndarray]:
        return {key: value[0] for key, value in self.core.observation().items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.core.rng = self.np_random
        self.core.reset()
        return self._obs(), {}

    def step(self, action):
        reward, angle, truncated = self.core.step(np.asarray(action)[None])
        info = {"is_success": bool(reward[0] == 0.0), "angle": float(angle[0])}
        return self._obs(), float(reward[0]), False, bool(truncated[0]), info

    def compute_reward(self, achieved_goal, desired_goal, info):
        reward = self.core.compute_reward(achieved_goal, desired_goal)
        return reward if np.ndim(achieved_goal) > 1 else float(reward)
