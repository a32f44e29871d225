"""The MuJoCo base of tasks B and C: the Franka Panda of gymnasium-robotics' kitchen assets and the task
model built from them (`model_xml`; what is changed and why: lierl_worker/envs/arm.py's docs), the
physics constants both tasks use, `MujocoCopies` (n `MjData` copies of one model with their exact
states for checkpoints and the reset generator), and `MujocoVecEnv`, the SB3 VecEnv over a task's
core that both tasks' batched environments are.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from lierl_worker.envs.goal import BatchedGoalVecEnv

SUBSTEPS = 20
TIMESTEP = 0.002  # s, the kitchen Panda's physics step
# The Panda's ready pose in the kitchen model's joint conventions (its joint 6 is offset by π/2
# from Franka's): hand pointing straight down, fingers along the world's ±y diagonal.
HOME_QPOS = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 0.0, 0.785])
ANGULAR_VELOCITY_CLIP = 3.0
# What a checkpoint needs to continue the physics bit for bit (positions, velocities, warm start, mocap, time).
_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def franka_assets() -> Path:
    """gymnasium-robotics' kitchen Panda folder, found without importing the package (it prints warnings)."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("gymnasium_robotics is not installed; task 'arm' uses its Franka Panda assets")
    path = Path(spec.submodule_search_locations[0]) / "envs" / "assets" / "kitchen_franka" / "franka_assets"
    if not (path / "chain.xml").is_file():
        raise RuntimeError(f"the Franka Panda assets are missing from {path}")
    return path


def _include_body(text: str) -> str:
    text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    match = re.search(r"<mujocoinclude>(.*)</mujocoinclude>", text, flags=re.S)
    if match is None:
        raise RuntimeError("unexpected layout of a Franka Panda asset file (no <mujocoinclude>)")
    return match.group(1)


def model_xml(gripper: bool = False, scene: str = "", actuators: str = "") -> str:
    """The task's MJCF, built from the kitchen Panda's asset and chain files (see the module docs).

    ``gripper=True`` (task C) keeps the two finger joints (with gravity compensation like the links);
    ``scene`` is more worldbody XML (task C's table and cube) and ``actuators`` an actuator block.
    """
    base = franka_assets()
    assets = _include_body((base / "assets.xml").read_text())
    # Their compiler, option and size elements are replaced by ours (absolute mesh folder, no user data).
    assets = re.sub(r"<(compiler|option|size)\b[^>]*/>", "", assets)
    assets, arm = re.subn(r'(<default class="panda_arm">\s*<joint damping=)"100"', r'\1"10"', assets)
    assets, wrist = re.subn(r'(<default class="panda_forearm">\s*<joint damping=)"10"', r'\1"1"', assets)
    chain = _include_body((base / "chain.xml").read_text())
    if gripper:
        chain, fingers = re.subn(r'<body name="(panda0_(left|right)finger)"', r'<body gravcomp="1" name="\1"', chain)
    else:
        chain, fingers = re.subn(r"<joint name=\"robot:panda0_finger_joint\d\"[^>]*/>", "", chain)
    chain, links = re.subn(r'<body name="panda0_link', '<body gravcomp="1" name="panda0_link', chain)
    chain, sites = re.subn(
        r"<site name='end_effector' pos='0 0 .210' size='0.01' euler='0 0 -0.785398'/>",
        "<body name='ee' pos='0 0 .210' euler='0 0 -0.785398'><site name='ee' size='0.01'/></body>",
        chain,
    )
    if (arm, wrist, fingers, links, sites) != (1, 1, 2, 8, 1):
        raise RuntimeError("unexpected layout of the Franka Panda assets (damping defaults, finger joints, links, "
                           "end-effector site)")
    return f"""<mujoco model="lierl_panda_orientation">
  <compiler angle="radian" meshdir="{base / 'meshes'}"/>
  <option timestep="{TIMESTEP}"/>
  {assets}
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba=".3 .3 .3 1"/>
    {chain}
    <body mocap="true" name="mocap"><site name="mocap" size="0.005" rgba="1 0 0 0.5"/></body>
    {scene}
  </worldbody>
  <equality>
    <weld body1="mocap" body2="ee" relpose="0 0 0 1 0 0 0" solimp="0.9 0.95 0.001" solref="0.02 1"/>
  </equality>
  {actuators}
</mujoco>"""


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


class MujocoCopies:
    """n `MjData` copies of one model (`self.model`, `self.data`): their exact states for checkpoints,
    and the generator that draws resets (`self.rng`). Shared by tasks B and C."""

    model: mujoco.MjModel
    data: list
    rng: np.random.Generator

    def _get(self, d: mujoco.MjData) -> np.ndarray:
        state = np.empty(mujoco.mj_stateSize(self.model, _STATE_SPEC))
        mujoco.mj_getState(self.model, d, state, _STATE_SPEC)
        return state

    def _set(self, d: mujoco.MjData, state: np.ndarray) -> None:
        mujoco.mj_setState(self.model, d, state, _STATE_SPEC)
        mujoco.mj_kinematics(self.model, d)  # the frames the observation reads

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def physics(self) -> np.ndarray:
        return np.stack([self._get(d) for d in self.data])

    def set_physics(self, physics: np.ndarray, size: int) -> None:
        if physics.shape != (len(self.data), size):
            raise ValueError(f"checkpoint has physics state {physics.shape}, the job's envs need {(len(self.data), size)}")
        for d, state in zip(self.data, physics):
            self._set(d, state)

    def rng_state(self) -> dict:
        return self.rng.bit_generator.state

    def set_rng_state(self, state: dict) -> None:
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = state



class MujocoVecEnv(BatchedGoalVecEnv):
    """n environments of one MuJoCo task stepped in a loop; autoreset keeps the final observation.

    A task gives `core_class` (its `step(actions)` returns the reward, one array per name in the
    core's `INFO_KEYS`, then the truncation flags) and `make_spaces(state_repr, action_repr)`.
    """

    core_class: type

    def __init__(self, n_envs: int, **task: Any):
        self.core = self.core_class(n_envs, **task)
        super().__init__(n_envs, *self.make_spaces(self.core.state_repr, self.core.action_repr))
        self._actions: np.ndarray | None = None

    def make_spaces(self, state_repr: str, action_repr: str):
        raise NotImplementedError

    def _reset_all(self):
        self.core.reset()
        return self.core.observation()

    def step_wait(self):
        reward, *measures, truncated = self.core.step(self._actions)
        obs = self.core.observation()
        keys = self.core.INFO_KEYS
        infos: list[dict[str, Any]] = [
            {"is_success": bool(r == 0.0), **{k: float(m[i]) for k, m in zip(keys, measures)}} for i, r in enumerate(reward)
        ]
        done = truncated.copy()
        return self._autoreset(obs, done, infos), reward, done, infos

    def get_state(self) -> dict[str, Any]:
        """The envs' dynamic state for a checkpoint (the core's: physics of every copy, goals, step counts, generator)."""
        return self.core.get_state()

    def set_state(self, saved: dict[str, Any]) -> None:
        self.core.set_state(saved)
