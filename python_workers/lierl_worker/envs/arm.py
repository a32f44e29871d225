"""Task B, end-effector orientation control (SPEC §3 B): a 7-DoF arm turns its hand to a goal orientation.

Robot: the **Franka Emika Panda** of gymnasium-robotics' kitchen assets
(``gymnasium_robotics/envs/assets/kitchen_franka/franka_assets``, meshes and kinematic chain used as
they ship), standing in for the authors' Franka FR3 (same kinematics family, 7 revolute joints). The
model is assembled here, in memory, from those files with these changes, each for a stated reason:

- no actuators and the finger joints removed (fingers rigid, closed): the arm is driven only by a
  mocap body welded to the end effector, as in gymnasium-robotics' Fetch tasks, and task B has no
  gripper;
- gravity compensation on every link (as the real arm's controller does), so the weld only turns
  the hand and does not also hold the arm up;
- joint damping 10 (shoulder, elbow) and 1 (wrist) instead of the kitchen's 100 and 10: with those
  the hand turns only 10-15 % of a commanded 0.1π in the first step (21-46 % with ours, the weld's
  own time constant being the rest), and the scripted controller of the tests reaches 35 % of 20
  goals instead of 70 % (measured);
- an ``ee`` frame at the kitchen model's ``end_effector`` site (between the fingertips, 0.21 m past
  link 7, z along the fingers) and a mocap body welded to it (Fetch's weld settings, solref 0.02).

Dynamics. Physics step 2 ms, 20 substeps per env step (0.04 s). One fixed initial configuration,
``HOME_QPOS`` (the Panda's usual ready pose, hand pointing down, at (0.31, 0, 0.49) m), at rest; the goal
orientation is uniform on SO(3) (not every goal is reachable within the joint limits: the wrist's
±2.9 rad stops some). The mocap's position stays at the start pose for the whole episode (SPEC:
position unrestricted for this task, so the policy does not control it).

Action. Applied relative to the **current end-effector frame** (SPEC §3 B), not to the previous mocap
target: the mocap's orientation is set to ``lo.apply_action(ee, a, action_repr, max_angle)``, i.e.
ee · ΔR moved along the geodesic by at most ``max_angle`` (0.1π, the wheel's truncation), then 20
substeps run. As the hand lags its target, the target never runs ahead of the hand by more than
``max_angle``; the hand turns less than that per step.

Observation (``observation``, float32), in this order:

- the end-effector orientation in the state representation's observation encoding (`lo.from_quat`
  with ``observation=True``; ``lo.size(state_repr)`` numbers);
- its angular velocity in the end-effector frame (body frame, matching the right-multiplied action),
  scaled by dt / max_angle so that turning ``max_angle`` per env step reads 1; clipped to ±3 (3);
- the 7 joint positions mapped linearly from their limits to [-1, 1] (what the policy needs to learn
  which way round a goal is reachable).

``achieved_goal`` is the end-effector orientation and ``desired_goal`` the goal, both in the same
encoding. Reward 0 if the geodesic angle to the goal is at most ``success_threshold`` (0.1 rad), else
−1; ``compute_reward`` decodes from the encoding, so HER relabelling works for every representation.
Episodes truncate after ``episode_steps`` (100) and never terminate.

Two forms share one core: `ArmOrientationVecEnv`, an SB3 ``VecEnv`` over n MuJoCo copies (training),
and `ArmOrientationEnv`, the gymnasium env registered as ``lierl/ArmOrientation-v0``.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import lierl_orientation as lo
import mujoco
import numpy as np
from gymnasium import spaces

from lierl_worker.envs.goal import SingleGoalEnv, TaskParameters, action_space, goal_space, observation_bound, paper_env
from lierl_worker.envs.mujoco_base import (  # noqa: F401 (re-exported for the tasks' users)
    ANGULAR_VELOCITY_CLIP, HOME_QPOS, SUBSTEPS, TIMESTEP, MujocoCopies, MujocoVecEnv, _wxyz_to_xyzw, franka_assets,
    model_xml,
)

_PAPER = paper_env("arm")  # the paper's settings (lierl's task_defaults, via job_schema.json)
PAPER_MAX_ANGLE = _PAPER["max_angle"]
PAPER_SUCCESS_THRESHOLD = _PAPER["success_threshold"]  # rad, geodesic angle to the goal
PAPER_EPISODE_STEPS = _PAPER["episode_steps"]
PAPER_TANGENT_SCALE = _PAPER["tangent_scale"]
@lru_cache(maxsize=1)
def load_model() -> mujoco.MjModel:
    """The compiled model, shared by every copy in the process (it is read-only during simulation)."""
    model = mujoco.MjModel.from_xml_string(model_xml())
    arm = model.jnt_dofadr[:7]
    shoulder, wrist = model.dof_damping[arm[:4]], model.dof_damping[arm[4:]]
    if not (np.all(shoulder == 10.0) and np.all(wrist == 1.0)):
        raise RuntimeError(f"joint damping not as intended: {model.dof_damping}")
    return model


class ArmOrientationCore(MujocoCopies, TaskParameters):
    """n copies of task B: one `MjData` each, goals as (n, 4) quaternions (x, y, z, w)."""

    INFO_KEYS = ("angle",)  # what `step` returns between the reward and the truncation flags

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
    ):
        self.init_task(n, state_repr, action_repr, max_angle, success_threshold, episode_steps, tangent_scale, action_mode)
        self.bound = observation_bound(state_repr)
        self.model = load_model()
        self.data = [mujoco.MjData(self.model) for _ in range(n)]
        self.ee = self.model.body("ee").id
        self.mocap = self.model.body("mocap").mocapid[0]
        self.arm_joints = np.arange(7)
        self.arm_dofs = self.model.jnt_dofadr[self.arm_joints]
        self.arm_qpos = self.model.jnt_qposadr[self.arm_joints]
        low, high = self.model.jnt_range[self.arm_joints].T
        self.joint_mid, self.joint_half = (high + low) / 2, (high - low) / 2
        # Angular velocity in units of "max_angle per env step".
        self.velocity_scale = SUBSTEPS * self.model.opt.timestep / self.max_angle if self.max_angle > 0 else 1.0
        self.goal = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (n, 1))
        self.t = np.zeros(n, dtype=np.int64)
        self.rng = np.random.default_rng()
        # The start state, computed once: home pose at rest, mocap on the end effector.
        start = mujoco.MjData(self.model)
        start.qpos[self.arm_qpos] = HOME_QPOS
        mujoco.mj_forward(self.model, start)
        start.mocap_pos[self.mocap] = start.xpos[self.ee]
        start.mocap_quat[self.mocap] = start.xquat[self.ee]
        self._start_state = self._get(start)
        for d in self.data:
            self._set(d, self._start_state)

    def reset(self, index: np.ndarray | slice = slice(None)) -> None:
        chosen = np.arange(self.n)[index]
        for i in chosen:
            self._set(self.data[i], self._start_state)
        self.goal[chosen] = lo.random_quat(len(chosen), int(self.rng.integers(2**63 - 1)))
        self.t[chosen] = 0

    # --- observation and reward --------------------------------------------------------------
    def ee_quat(self) -> np.ndarray:
        """(n, 4) end-effector orientations, (x, y, z, w), from the last computed kinematics."""
        return _wxyz_to_xyzw(np.stack([d.xquat[self.ee] for d in self.data]))

    def mocap_quat(self) -> np.ndarray:
        return _wxyz_to_xyzw(np.stack([d.mocap_quat[self.mocap] for d in self.data]))

    def angular_velocity(self) -> np.ndarray:
        """(n, 3) end-effector angular velocity in its own frame (rad/s): Σ joint axis · joint rate, rotated."""
        out = np.empty((self.n, 3))
        for i, d in enumerate(self.data):
            world = d.xaxis[self.arm_joints].T @ d.qvel[self.arm_dofs]
            out[i] = d.xmat[self.ee].reshape(3, 3).T @ world
        return out

    def joint_positions(self) -> np.ndarray:
        q = np.stack([d.qpos[self.arm_qpos] for d in self.data])
        return np.clip((q - self.joint_mid) / self.joint_half, -1.0, 1.0)

    def encode(self, quats: np.ndarray) -> np.ndarray:
        obs = lo.from_quat(quats, self.state_repr, observation=True).astype(np.float32)
        return np.clip(obs, -self.bound, self.bound, out=obs)

    def observation(self) -> dict[str, np.ndarray]:
        current = self.encode(self.ee_quat())
        velocity = np.clip(self.angular_velocity() * self.velocity_scale, -ANGULAR_VELOCITY_CLIP, ANGULAR_VELOCITY_CLIP)
        proprio = np.concatenate([velocity, self.joint_positions()], axis=1).astype(np.float32)
        return {
            "observation": np.concatenate([current, proprio], axis=1),
            "achieved_goal": current.copy(),
            "desired_goal": self.encode(self.goal),
        }

    def reward_from_quats(self, state: np.ndarray, goal: np.ndarray) -> np.ndarray:
        angle = lo.distance(state, goal)
        return np.where(angle <= self.success_threshold, 0.0, -1.0).astype(np.float32)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """Sparse reward decoded from the observation encoding, so HER relabelling works."""
        achieved = lo.to_quat(np.asarray(achieved_goal, dtype=np.float64), self.state_repr, observation=True)
        desired = lo.to_quat(np.asarray(desired_goal, dtype=np.float64), self.state_repr, observation=True)
        return self.reward_from_quats(achieved, desired)

    # --- dynamics ------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Turn each mocap target from the current hand frame, simulate; return (reward, angle, truncated)."""
        actions = np.asarray(actions, dtype=np.float64).reshape(self.n, -1)
        target = lo.apply_action(
            self.ee_quat(), actions, self.action_repr, self.max_angle, tangent_scale=self.tangent_scale,
            action_mode=self.action_mode,
        )
        for i, d in enumerate(self.data):
            d.mocap_quat[self.mocap] = target[i, [3, 0, 1, 2]]
            mujoco.mj_step(self.model, d, nstep=SUBSTEPS)
            # mj_step leaves the frames one substep behind the state it integrated to.
            mujoco.mj_kinematics(self.model, d)
        self.t += 1
        angle = lo.distance(self.ee_quat(), self.goal)
        reward = np.where(angle <= self.success_threshold, 0.0, -1.0).astype(np.float32)
        return reward, angle, self.t >= self.episode_steps

    # --- checkpoints ---------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        return {"physics": self.physics(), "goal": self.goal.copy(), "t": self.t.copy(), "rng": self.rng_state()}

    def set_state(self, saved: dict[str, Any]) -> None:
        self.set_physics(saved["physics"], len(self._start_state))
        self.goal = saved["goal"].copy()
        self.t = saved["t"].copy()
        self.set_rng_state(saved["rng"])


def observation_space(state_repr: str) -> spaces.Dict:
    bound = observation_bound(state_repr)
    k = lo.size(state_repr)
    low = np.concatenate([np.full(k, -bound), np.full(3, -ANGULAR_VELOCITY_CLIP), -np.ones(7)]).astype(np.float32)
    return spaces.Dict(
        {
            "observation": spaces.Box(low, -low, dtype=np.float32),
            "achieved_goal": goal_space(state_repr),
            "desired_goal": goal_space(state_repr),
        }
    )


class ArmOrientationVecEnv(MujocoVecEnv):
    """n task-B environments stepped in a loop; autoreset keeps the final observation."""

    core_class = ArmOrientationCore

    def make_spaces(self, state_repr: str, action_repr: str):
        return observation_space(state_repr), action_space(action_repr)


class ArmOrientationEnv(SingleGoalEnv):
    """One task-B environment: ``gymnasium.make("lierl/ArmOrientation-v0", state_repr=..., action_repr=...)``.

    Keyword arguments (paper values as defaults): ``state_repr``, ``action_repr``, ``max_angle``
    (0.1π), ``success_threshold`` (0.1 rad), ``episode_steps`` (100), ``tangent_scale`` (π/√3).
    """

    core_class = ArmOrientationCore

    def make_spaces(self, state_repr: str, action_repr: str):
        return observation_space(state_repr), action_space(action_repr)

    def step(self, action):
        reward, angle, truncated = self.core.step(np.asarray(action)[None])
        info = {"is_success": bool(reward[0] == 0.0), "angle": float(angle[0])}
        return self._obs(), float(reward[0]), False, bool(truncated[0]), info
