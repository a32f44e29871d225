"""Task C, pick-and-place with orientation (SPEC §3 C): the arm grasps a cube and holds it at a goal pose in the air.

Robot and model: task B's Franka Panda (gymnasium-robotics' kitchen assets, see `arm`), here with its
two finger joints (gravity-compensated like the links) driven together by position actuators, a table
and a 5 cm cube with a free joint. The hand is moved by the same mocap weld as in task B, now in
position and orientation; 20 substeps of 2 ms per env step.

Episode. The arm starts in ``HOME_QPOS`` (hand down, fingers open). The cube lies flat on the table at
a uniform planar position in ``CUBE_XY`` with a uniform yaw. The goal position is above the table
(planar position in ``CUBE_XY``, height ``GOAL_HEIGHT`` above the cube's resting height); the goal
orientation is the cube's initial orientation turned by an angle uniform in [0, π/2] about a uniform
random axis. 100 steps, truncation only.

Action (env space), in this order: the hand's translation (3, in [-1, 1], times ``MAX_TRANSLATION`` =
5 cm per step), its rotation in the action representation (``lo.action_size(action_repr)``; applied
to the current hand frame through the wheel's truncation at ``max_angle`` = 0.2π, as in task B), and
the gripper (1: -1 closed, +1 open; the finger targets are linear in between).

Observation (float32): hand position (3), hand orientation (state representation's observation
encoding), finger opening (1, 1 = open), cube position (3), cube orientation (encoding), cube minus
hand position (3), hand linear velocity (3, in units of ``MAX_TRANSLATION`` per step, clipped to ±3),
the 7 joint positions scaled to [-1, 1]. ``achieved_goal`` = cube position ‖ cube orientation,
``desired_goal`` = goal position ‖ goal orientation, in the same encoding. Reward 0 when the cube is
within ``POSITION_THRESHOLD`` (0.05 m) of the goal position and within ``success_threshold`` (0.1 rad)
of its orientation, else −1; ``compute_reward`` decodes, so HER relabelling works for every
representation.

`PickPlaceExpert` is the scripted policy that guides learning (approach above the cube with the
fingers aligned to its faces, descend, grasp, lift and carry it to the goal while turning it to the
goal orientation, hold). It reads the simulator state (privileged), keeps no memory between steps
(its phase follows from the state, so it recovers from a dropped cube), and returns env-space
actions in any action representation.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import lierl_orientation as lo
import mujoco
import numpy as np
from gymnasium import spaces

from lierl_worker.envs.goal import SingleGoalEnv, TaskParameters, observation_bound, paper_env
from lierl_worker.envs.goal import action_space as rotation_space
from lierl_worker.envs.mujoco_base import (
    ANGULAR_VELOCITY_CLIP, HOME_QPOS, SUBSTEPS, MujocoCopies, MujocoVecEnv, _wxyz_to_xyzw, model_xml,
)

_PAPER = paper_env("pickplace")  # the paper's settings (lierl's task_defaults, via job_schema.json)
PAPER_MAX_ANGLE = _PAPER["max_angle"]
PAPER_SUCCESS_THRESHOLD = _PAPER["success_threshold"]
PAPER_EPISODE_STEPS = _PAPER["episode_steps"]
PAPER_TANGENT_SCALE = _PAPER["tangent_scale"]
POSITION_THRESHOLD = 0.05  # m
MAX_TRANSLATION = 0.05  # m per env step for a translation action of 1
CUBE_HALF = 0.025  # m
TABLE_TOP = 0.25  # m
CUBE_XY = ((0.40, 0.60), (-0.15, 0.15))  # m, planar range of the cube's start and of the goal
GOAL_HEIGHT = (0.08, 0.20)  # m above the cube's resting height
FINGER_OPEN = 0.04  # m per finger (the Panda's range)
POSITION_BOUND = 2.0
# The finger opening is 1 at the Panda's range, but MuJoCo's joint limits are soft: pushed open against the
# cube or the table, the fingers overshoot it by a few percent (1.026 seen under random actions), so the
# declared bound leaves room rather than clip what the physics did.
FINGER_OPENING_BOUND = 1.5

SCENE = f"""
    <body name="table" pos="0.5 0 {TABLE_TOP / 2}">
      <geom name="table" type="box" size="0.35 0.45 {TABLE_TOP / 2}" rgba=".6 .5 .4 1" friction="1 0.005 0.0001"/>
    </body>
    <body name="cube" pos="0.5 0 {TABLE_TOP + CUBE_HALF}">
      <freejoint name="cube"/>
      <geom name="cube" type="box" size="{CUBE_HALF} {CUBE_HALF} {CUBE_HALF}" mass="0.1" rgba=".2 .4 .9 1"
            friction="1.5 0.01 0.001" condim="4"/>
    </body>
    <site name="goal" pos="0.5 0 0.5" size="0.01" rgba="0 1 0 0.5"/>
"""
ACTUATORS = f"""
  <actuator>
    <position name="finger1" joint="robot:panda0_finger_joint1" kp="2000" ctrlrange="0 {FINGER_OPEN}" forcerange="-60 60"/>
    <position name="finger2" joint="robot:panda0_finger_joint2" kp="2000" ctrlrange="0 {FINGER_OPEN}" forcerange="-60 60"/>
  </actuator>
"""


@lru_cache(maxsize=1)
def load_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(model_xml(gripper=True, scene=SCENE, actuators=ACTUATORS))


def action_space(action_repr: str) -> spaces.Box:
    rotation = rotation_space(action_repr)
    low = np.concatenate([-np.ones(3), rotation.low, [-1.0]]).astype(np.float32)
    high = np.concatenate([np.ones(3), rotation.high, [1.0]]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def observation_size(state_repr: str) -> int:
    return 3 + lo.size(state_repr) + 1 + 3 + lo.size(state_repr) + 3 + 3 + 7


def observation_space(state_repr: str) -> spaces.Dict:
    bound = observation_bound(state_repr)
    k = lo.size(state_repr)
    pos, orient = np.full(3, POSITION_BOUND), np.full(k, bound)
    high = np.concatenate([pos, orient, [FINGER_OPENING_BOUND], pos, orient, pos, np.full(3, ANGULAR_VELOCITY_CLIP), np.ones(7)])
    goal_high = np.concatenate([pos, orient]).astype(np.float32)
    return spaces.Dict({
        "observation": spaces.Box(-high.astype(np.float32), high.astype(np.float32), dtype=np.float32),
        "achieved_goal": spaces.Box(-goal_high, goal_high, dtype=np.float32),
        "desired_goal": spaces.Box(-goal_high, goal_high, dtype=np.float32),
    })


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """(n, 4) rotations about world z, (x, y, z, w)."""
    return np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)


class PickPlaceCore(MujocoCopies, TaskParameters):
    """n copies of task C: one `MjData` each, goals as positions (n, 3) and quaternions (n, 4)."""

    INFO_KEYS = ("distance", "angle")  # what `step` returns between the reward and the truncation flags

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
        self.init_task(n, state_repr, action_repr, max_angle, success_threshold, episode_steps, tangent_scale)
        self.bound = observation_bound(state_repr)
        self.rotation_size = lo.action_size(action_repr)
        self.model = load_model()
        m = self.model
        self.data = [mujoco.MjData(m) for _ in range(n)]
        self.ee = m.body("ee").id
        self.cube = m.body("cube").id
        self.mocap = m.body("mocap").mocapid[0]
        self.arm_qpos = m.jnt_qposadr[np.arange(7)]
        self.finger_qpos = m.jnt_qposadr[[m.joint("robot:panda0_finger_joint1").id, m.joint("robot:panda0_finger_joint2").id]]
        self.cube_qpos = m.jnt_qposadr[m.joint("cube").id]
        low, high = m.jnt_range[np.arange(7)].T
        self.joint_mid, self.joint_half = (high + low) / 2, (high - low) / 2
        self.step_seconds = SUBSTEPS * m.opt.timestep
        self.goal_pos = np.zeros((n, 3))
        self.goal = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (n, 1))
        self.t = np.zeros(n, dtype=np.int64)
        self.rng = np.random.default_rng()
        start = mujoco.MjData(m)
        start.qpos[self.arm_qpos] = HOME_QPOS
        start.qpos[self.finger_qpos] = FINGER_OPEN
        start.ctrl[:] = FINGER_OPEN
        mujoco.mj_forward(m, start)
        start.mocap_pos[self.mocap] = start.xpos[self.ee]
        start.mocap_quat[self.mocap] = start.xquat[self.ee]
        self._start_state = self._get(start)
        self.home_quat = _wxyz_to_xyzw(start.xquat[self.ee].copy())
        # The direction the fingers close along, in the hand frame (for the expert's grasp).
        between = start.xpos[m.body("panda0_leftfinger").id] - start.xpos[m.body("panda0_rightfinger").id]
        self.finger_axis = start.xmat[self.ee].reshape(3, 3).T @ between
        for d in self.data:
            self._set(d, self._start_state)

    def reset(self, index: np.ndarray | slice = slice(None)) -> None:
        chosen = np.arange(self.n)[index]
        k = len(chosen)
        (x0, x1), (y0, y1) = CUBE_XY
        xy = np.stack([self.rng.uniform(x0, x1, k), self.rng.uniform(y0, y1, k)], axis=-1)
        cube_quat = _yaw_quat(self.rng.uniform(-math.pi, math.pi, k))
        # The goal: a uniform axis, an angle uniform in [0, π/2], applied in the world frame.
        axis = self.rng.normal(size=(k, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        turn = lo.exp(axis * self.rng.uniform(0.0, math.pi / 2, (k, 1)))
        goal_xy = np.stack([self.rng.uniform(x0, x1, k), self.rng.uniform(y0, y1, k)], axis=-1)
        goal_z = TABLE_TOP + CUBE_HALF + self.rng.uniform(*GOAL_HEIGHT, k)
        self.goal_pos[chosen] = np.concatenate([goal_xy, goal_z[:, None]], axis=1)
        self.goal[chosen] = lo.compose(turn, cube_quat)
        for j, i in enumerate(chosen):
            d = self.data[i]
            self._set(d, self._start_state)
            a = self.cube_qpos
            d.qpos[a:a + 3] = [xy[j, 0], xy[j, 1], TABLE_TOP + CUBE_HALF]
            d.qpos[a + 3:a + 7] = cube_quat[j, [3, 0, 1, 2]]
            mujoco.mj_kinematics(self.model, d)
        self.t[chosen] = 0

    # --- reading the state -------------------------------------------------------------------
    def ee_pos(self) -> np.ndarray:
        return np.stack([d.xpos[self.ee] for d in self.data])

    def ee_quat(self) -> np.ndarray:
        return _wxyz_to_xyzw(np.stack([d.xquat[self.ee] for d in self.data]))

    def cube_pos(self) -> np.ndarray:
        return np.stack([d.xpos[self.cube] for d in self.data])

    def cube_quat(self) -> np.ndarray:
        return _wxyz_to_xyzw(np.stack([d.xquat[self.cube] for d in self.data]))

    def finger_opening(self) -> np.ndarray:
        """(n,) distance between the fingers over its maximum (1 = open)."""
        return np.array([d.qpos[self.finger_qpos].sum() for d in self.data]) / (2 * FINGER_OPEN)

    def encode(self, quats: np.ndarray) -> np.ndarray:
        obs = lo.from_quat(quats, self.state_repr, observation=True).astype(np.float32)
        return np.clip(obs, -self.bound, self.bound, out=obs)

    def observation(self) -> dict[str, np.ndarray]:
        ee, cube = self.ee_pos(), self.cube_pos()
        velocity = np.stack([d.cvel[self.ee][3:] for d in self.data])  # linear velocity (world), com-based
        velocity = np.clip(velocity * self.step_seconds / MAX_TRANSLATION, -ANGULAR_VELOCITY_CLIP, ANGULAR_VELOCITY_CLIP)
        joints = np.clip((np.stack([d.qpos[self.arm_qpos] for d in self.data]) - self.joint_mid) / self.joint_half, -1, 1)
        cube_orientation = self.encode(self.cube_quat())
        obs = np.concatenate([
            ee, self.encode(self.ee_quat()), self.finger_opening()[:, None], cube, cube_orientation, cube - ee,
            velocity, joints,
        ], axis=1).astype(np.float32)
        np.clip(obs[:, :3], -POSITION_BOUND, POSITION_BOUND, out=obs[:, :3])
        achieved = np.concatenate([cube, cube_orientation], axis=1).astype(np.float32)
        desired = np.concatenate([self.goal_pos, self.encode(self.goal)], axis=1).astype(np.float32)
        return {"observation": obs, "achieved_goal": achieved, "desired_goal": desired}

    def success(self, pos, quat, goal_pos, goal_quat) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        distance = np.linalg.norm(np.asarray(pos) - np.asarray(goal_pos), axis=-1)
        angle = lo.distance(quat, goal_quat)
        ok = (distance <= POSITION_THRESHOLD) & (angle <= self.success_threshold)
        return np.where(ok, 0.0, -1.0).astype(np.float32), distance, angle

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        achieved = np.asarray(achieved_goal, dtype=np.float64)
        desired = np.asarray(desired_goal, dtype=np.float64)
        quat = lo.to_quat(np.ascontiguousarray(achieved[..., 3:]), self.state_repr, observation=True)
        goal_quat = lo.to_quat(np.ascontiguousarray(desired[..., 3:]), self.state_repr, observation=True)
        return self.success(achieved[..., :3], quat, desired[..., :3], goal_quat)[0]

    # --- dynamics ------------------------------------------------------------------------------
    def step(self, actions: np.ndarray):
        """Move and turn each hand target from the current hand pose, set the fingers, simulate."""
        actions = np.asarray(actions, dtype=np.float64).reshape(self.n, -1)
        translation = np.clip(actions[:, :3], -1.0, 1.0) * MAX_TRANSLATION
        rotation = actions[:, 3:3 + self.rotation_size]
        gripper = np.clip(actions[:, -1], -1.0, 1.0)
        position = self.ee_pos() + translation
        target = lo.apply_action(self.ee_quat(), rotation, self.action_repr, self.max_angle, tangent_scale=self.tangent_scale)
        for i, d in enumerate(self.data):
            d.mocap_pos[self.mocap] = position[i]
            d.mocap_quat[self.mocap] = target[i, [3, 0, 1, 2]]
            d.ctrl[:] = (gripper[i] + 1.0) / 2.0 * FINGER_OPEN
            mujoco.mj_step(self.model, d, nstep=SUBSTEPS)
            mujoco.mj_kinematics(self.model, d)
        self.t += 1
        reward, distance, angle = self.success(self.cube_pos(), self.cube_quat(), self.goal_pos, self.goal)
        return reward, distance, angle, self.t >= self.episode_steps

    # --- checkpoints ---------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        return {"physics": self.physics(), "goal_pos": self.goal_pos.copy(), "goal": self.goal.copy(),
                "t": self.t.copy(), "rng": self.rng_state()}

    def set_state(self, saved: dict[str, Any]) -> None:
        self.set_physics(saved["physics"], len(self._start_state))
        self.goal_pos, self.goal, self.t = saved["goal_pos"].copy(), saved["goal"].copy(), saved["t"].copy()
        self.set_rng_state(saved["rng"])


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def rotation_action(current: np.ndarray, target: np.ndarray, action_repr: str, max_angle: float,
                    tangent_scale: float = PAPER_TANGENT_SCALE) -> np.ndarray:
    """Env-space rotation actions (n, action_size) that turn `current` toward `target` (both (n, 4),
    world frame) by at most `max_angle`, for any action representation (the inverse of the wheel's
    action maps, SPEC §2)."""
    delta = lo.compose(lo.inverse(current), target)  # in the current frame, as the actions are applied
    tau = lo.log(delta)
    norm = np.linalg.norm(tau, axis=-1, keepdims=True)
    tau = tau * np.minimum(1.0, max_angle / np.maximum(norm, 1e-12))
    step = lo.exp(tau)
    if action_repr == "tangent":
        return tau / tangent_scale
    if action_repr in ("quat", "quat_plus", "matrix", "r6"):
        return lo.from_quat(step, action_repr)
    if action_repr == "euler":
        now = lo.from_quat(current, "euler")
        then = lo.from_quat(lo.compose(current, step), "euler")
        return np.clip(_wrap(then - now) / np.array([math.pi, math.pi / 2, math.pi]), -1.0, 1.0)
    if action_repr == "rm":
        # Log on S³ at x toward the target (the sign of x' nearest to x), then parallel transport back
        # to the identity, where the action is v = (a, 0).
        x = current / np.linalg.norm(current, axis=-1, keepdims=True)
        x_new = lo.compose(x, step)
        x_new = np.where((np.sum(x * x_new, axis=-1, keepdims=True) < 0), -x_new, x_new)
        cos = np.clip(np.sum(x * x_new, axis=-1, keepdims=True), -1.0, 1.0)
        theta = np.arccos(cos)
        sinc = np.where(theta < 1e-8, 1.0, np.sin(theta) / np.maximum(theta, 1e-12))
        w = (x_new - x * cos) / sinc
        one_plus_w = np.where(x[..., 3:] >= 0, 1.0 + x[..., 3:], np.sum(x[..., :3] ** 2, axis=-1, keepdims=True) / (1.0 - x[..., 3:]))
        return w[..., :3] - (w[..., 3:] / np.maximum(one_plus_w, 1e-12)) * x[..., :3]
    raise ValueError(f"unknown action representation {action_repr!r}")


class PickPlaceExpert:
    """The scripted pick-and-place policy (approach, grasp, lift, rotate, place), reusable for guidance.

    ``act()`` returns env-space actions (n, action_dim) for the core's n envs from their current
    simulator state; it keeps no memory, so it can take over at any step (e.g. mixed into
    exploration) and recovers from a dropped cube.
    """

    # The hand frame (task B's end effector) is 5 cm above the fingertips: grasping with it 3 cm above
    # the cube's centre puts the finger pads around the cube's lower part, the tips just over the table.
    GRASP_HEIGHT = 0.03  # m
    GRASP_TOLERANCE = 0.01  # m: close the fingers when the hand is this near its grasp point
    HOLD_DISTANCE = 0.05  # m: the cube counts as held when it is this near the hand with closed fingers
    ABOVE = 0.10  # m: approach height over the cube

    def __init__(self, core: PickPlaceCore):
        self.core = core

    def grasp_orientation(self, cube_quat: np.ndarray, ee_quat: np.ndarray) -> np.ndarray:
        """Hand down (as at home) with the fingers closing along a face normal of the cube: the home
        hand turned about world z so that the finger axis points along the cube's x axis turned by
        the multiple of π/2 nearest to where it points now (the least turn)."""
        core = self.core
        home = np.broadcast_to(core.home_quat, cube_quat.shape)
        home_axis = lo.from_quat(core.home_quat[None], "matrix").reshape(3, 3) @ core.finger_axis
        home_angle = math.atan2(home_axis[1], home_axis[0])
        cube_x = lo.from_quat(cube_quat, "matrix").reshape(-1, 3, 3)[:, :, 0]
        cube_angle = np.arctan2(cube_x[:, 1], cube_x[:, 0])
        hand_yaw = lo.from_quat(lo.compose(ee_quat, lo.inverse(home)), "euler")[:, 2]
        yaw = cube_angle - home_angle
        yaw = yaw + np.round(_wrap(hand_yaw - yaw) / (math.pi / 2)) * (math.pi / 2)
        return lo.compose(_yaw_quat(yaw), home)

    def act(self) -> np.ndarray:
        core = self.core
        ee, ee_q = core.ee_pos(), core.ee_quat()
        cube, cube_q = core.cube_pos(), core.cube_quat()
        opening = core.finger_opening()
        to_cube = cube - ee
        grasp_point = cube + [0.0, 0.0, self.GRASP_HEIGHT]
        flat = np.linalg.norm(to_cube[:, :2], axis=1)
        near = np.linalg.norm(to_cube, axis=1)
        at_grasp = np.linalg.norm(grasp_point - ee, axis=1) < self.GRASP_TOLERANCE
        closed = opening < 0.9
        held = closed & (near < self.HOLD_DISTANCE) & (opening > 0.3)  # fingers stopped on the cube
        grasp_q = self.grasp_orientation(cube_q, ee_q)
        aligned = lo.distance(ee_q, grasp_q) < 0.15

        target_pos = np.where((flat > 0.015)[:, None] | ~aligned[:, None], cube + [0, 0, self.ABOVE], grasp_point)
        target_q = grasp_q.copy()
        gripper = np.ones(core.n)
        closing = ~held & (at_grasp | (closed & (near < self.HOLD_DISTANCE)))
        gripper[closing] = -1.0
        target_pos[closing] = grasp_point[closing]
        # Held: carry it to the goal, turning the hand so that the cube reaches the goal orientation.
        if held.any():
            relative = lo.compose(lo.inverse(cube_q[held]), ee_q[held])  # hand in the cube's frame
            target_q[held] = lo.compose(core.goal[held], relative)
            target_pos[held] = core.goal_pos[held] - to_cube[held]
            gripper[held] = -1.0
        translation = np.clip((target_pos - ee) / MAX_TRANSLATION, -1.0, 1.0)
        rotation = rotation_action(ee_q, target_q, core.action_repr, core.max_angle, core.tangent_scale)
        return np.concatenate([translation, rotation, gripper[:, None]], axis=1).astype(np.float32)


class PickPlaceVecEnv(MujocoVecEnv):
    """n task-C environments stepped in a loop; autoreset keeps the final observation."""

    core_class = PickPlaceCore

    def make_spaces(self, state_repr: str, action_repr: str):
        return observation_space(state_repr), action_space(action_repr)


class PickPlaceEnv(SingleGoalEnv):
    """One task-C environment: ``gymnasium.make("lierl/PickPlaceOrientation-v0", state_repr=..., action_repr=...)``.

    Keyword arguments (paper values as defaults): ``state_repr``, ``action_repr``, ``max_angle``
    (0.2π), ``success_threshold`` (0.1 rad; the position threshold is 0.05 m), ``episode_steps`` (100),
    ``tangent_scale`` (π/√3).
    """

    core_class = PickPlaceCore

    def make_spaces(self, state_repr: str, action_repr: str):
        return observation_space(state_repr), action_space(action_repr)

    def step(self, action):
        reward, distance, angle, truncated = self.core.step(np.asarray(action)[None])
        info = {"is_success": bool(reward[0] == 0.0), "distance": float(distance[0]), "angle": float(angle[0])}
        return self._obs(), float(reward[0]), False, bool(truncated[0]), info
