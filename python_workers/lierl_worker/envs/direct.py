"""Task A, direct orientation control (SPEC §3 A): the state is an orientation, the action rotates it.

This module owns the task's spaces and its Python faces, in two forms that share one batched core:
`DirectOrientationVecEnv`, an SB3 `VecEnv` stepping n copies in a single call to the orientation
wheel's `DirectOrientationBatch` (action map, truncation, reward, autoreset and observation encoding
all in Rust; what training uses), and `DirectOrientationEnv`, the single gymnasium goal environment
registered as ``lierl/DirectOrientation-v0`` (the same core with n = 1, no autoreset). All
orientation math is in the wheel.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import lierl_orientation as lo
import numpy as np
from gymnasium import spaces

from lierl_worker.envs.goal import (
    BatchedGoalVecEnv, TaskParameters, action_space, goal_space, observation_bound, paper_env,
)

_PAPER = paper_env("direct")  # the paper's settings (lierl's task_defaults, via job_schema.json)
PAPER_MAX_ANGLE = _PAPER["max_angle"]
PAPER_SUCCESS_THRESHOLD = _PAPER["success_threshold"]  # rad, geodesic angle to the goal
PAPER_EPISODE_STEPS = _PAPER["episode_steps"]
PAPER_TANGENT_SCALE = _PAPER["tangent_scale"]


class DirectOrientationCore(TaskParameters):
    """n copies of task A: a thin view of the wheel's `DirectOrientationBatch` (`batch`), which holds
    the orientations and goals as (n, 4) quaternions (x, y, z, w), the step counters and the
    generator, and steps every copy in one call.

    `state`, `goal` and `t` read as copies and can be assigned (bit for bit: checkpoints resume
    exactly); `rng_state` is the generator's state, assignable likewise.
    """

    def __init__(
        self,
        n: int,
        state_repr: str = "tangent",
        action_repr: str = "tangent",
        max_angle: float = PAPER_MAX_ANGLE,
        success_threshold: float = PAPER_SUCCESS_THRESHOLD,
        episode_steps: int = PAPER_EPISODE_STEPS,
        tangent_scale: float = PAPER_TANGENT_SCALE,
        action_mode: str = "rel",
        quat_sign: str = "continuous",
    ):
        self.init_task(
            n, state_repr, action_repr, max_angle, success_threshold, episode_steps, tangent_scale, action_mode, quat_sign,
        )
        self.bound = observation_bound(state_repr)
        self.batch = lo.DirectOrientationBatch(
            n, state_repr, action_repr, self.max_angle, self.success_threshold, self.episode_steps,
            self.tangent_scale, action_mode=self.action_mode, quat_sign=self.quat_sign,
        )
        self.obs_shape = (3, n, lo.size(state_repr))
        # The final observations of the copies reset in a step; read (copied) only on such steps.
        self.terminal = np.zeros(self.obs_shape, dtype=np.float32)

    @property
    def state(self) -> np.ndarray:
        return self.batch.state

    @state.setter
    def state(self, value: np.ndarray) -> None:
        self.batch.state = value

    @property
    def goal(self) -> np.ndarray:
        return self.batch.goal

    @goal.setter
    def goal(self, value: np.ndarray) -> None:
        self.batch.goal = value

    @property
    def t(self) -> np.ndarray:
        return self.batch.t

    @t.setter
    def t(self, value: np.ndarray) -> None:
        self.batch.t = np.asarray(value, dtype=np.int64).tolist()

    @property
    def rng_state(self):
        return self.batch.rng_state

    @rng_state.setter
    def rng_state(self, value) -> None:
        self.batch.rng_state = value

    def seed(self, seed: int | None) -> None:
        self.batch.seed(seed)

    def reset(self) -> np.ndarray:
        """New uniform states and goals in every copy; their first observations, (3, n, d)."""
        obs = np.empty(self.obs_shape, dtype=np.float32)
        self.batch.reset(obs)
        return obs

    def encode(self, quats: np.ndarray) -> np.ndarray:
        obs = lo.from_quat(quats, self.state_repr, observation=True).astype(np.float32)
        return np.clip(obs, -self.bound, self.bound, out=obs)

    def observation(self) -> dict[str, np.ndarray]:
        obs = np.empty(self.obs_shape, dtype=np.float32)
        self.batch.observe(obs)
        return as_dict(obs)

    def reward_from_quats(self, state: np.ndarray, goal: np.ndarray) -> np.ndarray:
        angle = lo.distance(state, goal)
        return np.where(angle <= self.success_threshold, 0.0, -1.0).astype(np.float32)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """Sparse reward decoded from the observation encoding, so HER relabelling works."""
        achieved = lo.to_quat(np.asarray(achieved_goal, dtype=np.float64), self.state_repr, observation=True)
        desired = lo.to_quat(np.asarray(desired_goal, dtype=np.float64), self.state_repr, observation=True)
        return self.reward_from_quats(achieved, desired)

    def step(self, actions: np.ndarray, autoreset: bool = True):
        """One action per copy, in one call to the wheel: (observations (3, n, d), reward, truncated,
        angle to the goal, copies reset). Reward, truncation and angle are those of the step, before
        any reset; with `autoreset` the finished copies start over and their final observations are
        in `self.terminal`."""
        n = self.n
        obs = np.empty(self.obs_shape, dtype=np.float32)
        reward = np.empty(n, dtype=np.float32)
        done = np.empty(n, dtype=np.bool_)
        angle = np.empty(n, dtype=np.float64)
        actions = np.asarray(actions)
        if actions.ndim != 2:
            actions = actions.reshape(n, -1)
        try:
            resets = self.batch.step(actions, obs, reward, done, angle, self.terminal, autoreset)
        except TypeError:  # a dtype other than float32/float64 (ints, say): as float64
            resets = self.batch.step(actions.astype(np.float64), obs, reward, done, angle, self.terminal, autoreset)
        return obs, reward, done, angle, resets


def as_dict(obs: np.ndarray) -> dict[str, np.ndarray]:
    """A (3, n, d) observation buffer as the goal-environment dict of its three (n, d) parts."""
    return {"observation": obs[0], "achieved_goal": obs[1], "desired_goal": obs[2]}


class DirectOrientationVecEnv(BatchedGoalVecEnv):
    """n parallel task-A environments stepped in one batched call; autoreset keeps the final observation.

    Infos hold ``is_success`` and ``angle`` (to the goal, after the step) for every copy, plus
    ``terminal_observation`` and ``TimeLimit.truncated`` for those that finished: what SB3's
    off-policy loop (success buffer, next observations, timeouts) and the evaluation read.
    """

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

    def _reset_all(self):
        return as_dict(self.core.reset())

    def step_wait(self):
        obs, reward, done, angle, resets = self.core.step(self._actions)
        # Fresh dicts every step (callers may keep them), built from Python lists: the cheapest way.
        infos: list[dict[str, Any]] = [
            {"is_success": success, "angle": a}
            for success, a in zip((reward == 0.0).tolist(), angle.tolist())
        ]
        if resets:
            terminal = self.core.terminal.copy()  # rows of the finished copies; views below share it
            for i in np.flatnonzero(done).tolist():
                info = infos[i]
                info["terminal_observation"] = {
                    "observation": terminal[0, i], "achieved_goal": terminal[1, i], "desired_goal": terminal[2, i],
                }
                info["TimeLimit.truncated"] = True
        return as_dict(obs), reward, done, infos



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

    @staticmethod
    def _obs(obs: np.ndarray) -> dict[str, np.ndarray]:
        return {"observation": obs[0, 0], "achieved_goal": obs[1, 0], "desired_goal": obs[2, 0]}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed(seed)  # unseeded, the wheel's generator goes on (seeded from the OS at first)
        return self._obs(self.core.reset()), {}

    def step(self, action):
        obs, reward, truncated, angle, _ = self.core.step(np.asarray(action).reshape(1, -1), autoreset=False)
        info = {"is_success": bool(reward[0] == 0.0), "angle": float(angle[0])}
        return self._obs(obs), float(reward[0]), False, bool(truncated[0]), info

    def compute_reward(self, achieved_goal, desired_goal, info):
        reward = self.core.compute_reward(achieved_goal, desired_goal)
        return reward if np.ndim(achieved_goal) > 1 else float(reward)
