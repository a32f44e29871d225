"""What every task's batched goal environment shares: the task parameters with their checks, the
orientation spaces (the rotation action box, the goal box in the observation encoding), and the SB3
`VecEnv` plumbing over a batched core (seeding, the per-env methods HER calls, attributes).

A task provides a core (n copies as arrays, with `compute_reward(achieved, desired)`, `seed`, and the
parameters set by `TaskParameters.init_task`) and a VecEnv subclass of `BatchedGoalVecEnv` that
implements `_reset_all` and `step_wait`.
"""

from __future__ import annotations

from typing import Any

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import lierl_orientation as lo
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


def paper_env(task: str) -> dict[str, Any]:
    """The paper's env settings of `task` (max_angle, success_threshold, episode_steps, tangent_scale),
    as lierl writes them into job_schema.json: an env built by hand defaults to what a job file holds."""
    from lierl_worker.job import PAPER_DEFAULTS

    return dict(PAPER_DEFAULTS[task]["env"])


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


def check_representations(state_repr: str, action_repr: str) -> None:
    if state_repr not in lo.REPRESENTATIONS:
        raise ValueError(f"unknown state_repr {state_repr!r} (known: {', '.join(lo.REPRESENTATIONS)})")
    if action_repr not in lo.ACTION_REPRESENTATIONS:
        raise ValueError(f"unknown action_repr {action_repr!r} (known: {', '.join(lo.ACTION_REPRESENTATIONS)})")


class TaskParameters:
    """The parameters every task takes (SPEC §2–3), checked and stored on the core."""

    render_mode = None  # nothing to render; SB3 asks

    def init_task(
        self, n: int, state_repr: str, action_repr: str, max_angle: float, success_threshold: float,
        episode_steps: int, tangent_scale: float, action_mode: str = "rel", quat_sign: str = "continuous",
    ) -> None:
        check_representations(state_repr, action_repr)
        if action_mode not in lo.ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r} (known: {', '.join(lo.ACTION_MODES)})")
        if quat_sign not in lo.QUAT_SIGNS:
            raise ValueError(f"unknown quat_sign {quat_sign!r} (known: {', '.join(lo.QUAT_SIGNS)})")
        self.action_mode = action_mode
        self.quat_sign = quat_sign
        self.n = n
        self.state_repr = state_repr
        self.action_repr = action_repr
        self.max_angle = float(max_angle)
        self.success_threshold = float(success_threshold)
        self.episode_steps = int(episode_steps)
        self.tangent_scale = float(tangent_scale)


class BatchedGoalVecEnv(VecEnv):
    """SB3 VecEnv over a batched core `self.core`; subclasses implement `_reset_all` and `step_wait`."""

    core: Any

    def _reset_all(self):
        raise NotImplementedError

    def reset(self):
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        if seed is not None:
            self.core.seed(seed)
        self._reset_seeds()
        return self._reset_all()

    def step_async(self, actions) -> None:
        self._actions = actions

    def _autoreset(self, obs: dict, done, infos: list[dict]) -> dict:
        """Reset the copies whose episode ended (`done`), keeping their final observation in their
        infos (SB3's convention), and return the observations with theirs replaced by fresh ones."""
        finished = np.flatnonzero(done)
        if len(finished):
            for i in finished:
                infos[i]["terminal_observation"] = {key: value[i].copy() for key, value in obs.items()}
                infos[i]["TimeLimit.truncated"] = True
            self.core.reset(finished)
            fresh = self.core.observation()
            for key in obs:
                obs[key][finished] = fresh[key][finished]
        return obs

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.core, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.core, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        # HER recomputes rewards of relabelled goals through the first env's compute_reward; every copy
        # shares the core, so one vectorised call answers for all.
        if method_name == "compute_reward":
            reward = self.core.compute_reward(method_args[0], method_args[1])
            return [reward] * len(list(self._get_indices(indices)))
        raise AttributeError(f"{type(self).__name__} has no per-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


class SingleGoalEnv(gym.Env):
    """One environment over a core of one copy, for users who want a plain gymnasium env (the MuJoCo
    tasks' ``gymnasium.make`` entry points). Subclasses set `core_class`, `make_spaces` and `step`."""

    metadata = {"render_modes": []}
    core_class: type

    def make_spaces(self, state_repr: str, action_repr: str):
        raise NotImplementedError

    def __init__(self, **task: Any):
        self.core = self.core_class(1, **task)
        self.observation_space, self.action_space = self.make_spaces(self.core.state_repr, self.core.action_repr)

    def _obs(self) -> dict[str, np.ndarray]:
        return {key: value[0] for key, value in self.core.observation().items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.core.rng = self.np_random
        self.core.reset()
        return self._obs(), {}

    def compute_reward(self, achieved_goal, desired_goal, info):
        reward = self.core.compute_reward(achieved_goal, desired_goal)
        return reward if np.ndim(achieved_goal) > 1 else float(reward)
