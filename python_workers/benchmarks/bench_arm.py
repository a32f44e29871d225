"""Benchmark: env steps per second of task B's arm env (`lierl_worker.envs.arm`, Franka Panda, 20
substeps) beside gymnasium-robotics' FetchReach-v4 (Fetch arm, also a mocap weld and 20 substeps), and
of task C's pick-and-place env (`lierl_worker.envs.pickplace`, the Panda with gripper and a cube)
beside FetchPickAndPlace-v4, in the same process, single thread on one core. Writes results/arm.md
and prints it.

Rows: each env through ``gymnasium.make`` (its wrappers included) with uniform random actions and a
reset at every truncation; lierl's batched ``ArmOrientationVecEnv`` with 32 copies (what training
steps); and the physics alone (20 ``mj_step`` per env step, holding the reset pose) for each model, to
show how much of an env step is MuJoCo. Each figure is the median of 3 repeats of ~1 s.
"""

from __future__ import annotations

import os
import statistics
import time
import warnings
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

from bench_common import write_table

OUT = Path(__file__).parent / "results" / "arm.md"
REPEATS = 3
BUDGET = 1.0  # s per repeat


def rate(step_batch, steps_per_call: int) -> float:
    """Env steps per second of `step_batch()` (one call = `steps_per_call` env steps), median of repeats."""
    step_batch()
    samples = []
    for _ in range(REPEATS):
        calls, start = 0, time.perf_counter()
        while time.perf_counter() - start < BUDGET:
            step_batch()
            calls += 1
        samples.append(calls * steps_per_call / (time.perf_counter() - start))
    return statistics.median(samples)


def gym_loop(env, chunk: int = 50):
    env.reset(seed=0)
    env.action_space.seed(0)

    def run():
        for _ in range(chunk):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()

    return run, chunk


def physics_loop(model, data, chunk: int = 50):
    """The arm holding its reset pose (mocap left where reset put it): MuJoCo's share of a step."""

    def run():
        for _ in range(chunk):
            mujoco.mj_step(model, data, nstep=20)

    return run, chunk


def main() -> int:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # single thread, single core
    import lierl_worker  # noqa: F401  (registers lierl/ArmOrientation-v0)
    from lierl_worker.envs.arm import ArmOrientationVecEnv

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium-robotics prints deprecation notes on import
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        fetch = gym.make("FetchReach-v4")
    arm = gym.make("lierl/ArmOrientation-v0", state_repr="quat_plus", action_repr="tangent")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fetch_pick = gym.make("FetchPickAndPlace-v4")
    pick = gym.make("lierl/PickPlaceOrientation-v0", state_repr="quat_plus", action_repr="tangent")

    rows = []
    rows.append(("lierl ArmOrientation-v0 (gym.make, 1 env)", rate(*gym_loop(arm))))
    rows.append(("gymnasium-robotics FetchReach-v4 (gym.make, 1 env)", rate(*gym_loop(fetch))))
    vec = ArmOrientationVecEnv(32, state_repr="quat_plus", action_repr="tangent")
    vec.seed(0)
    vec.reset()
    rng = np.random.default_rng(0)

    def vec_step():
        vec.step(rng.uniform(-1, 1, (32, 3)))

    rows.append(("lierl ArmOrientationVecEnv (32 copies, one step_wait)", rate(vec_step, 32)))
    rows.append(("lierl PickPlaceOrientation-v0 (gym.make, 1 env)", rate(*gym_loop(pick))))
    rows.append(("gymnasium-robotics FetchPickAndPlace-v4 (gym.make, 1 env)", rate(*gym_loop(fetch_pick))))
    from lierl_worker.envs.pickplace import PickPlaceExpert, PickPlaceVecEnv

    pick_vec = PickPlaceVecEnv(32, state_repr="quat_plus", action_repr="tangent")
    pick_vec.seed(0)
    pick_vec.reset()
    expert = PickPlaceExpert(pick_vec.core)

    def pick_vec_step():
        pick_vec.step(rng.uniform(pick_vec.action_space.low, pick_vec.action_space.high, (32, pick_vec.action_space.shape[0])))

    def pick_expert_step():
        pick_vec.step(expert.act())

    rows.append(("lierl PickPlaceVecEnv (32 copies, one step_wait)", rate(pick_vec_step, 32)))
    rows.append(("lierl PickPlaceVecEnv, the expert acting (32 copies, act + step_wait)", rate(pick_expert_step, 32)))
    core = arm.unwrapped.core
    arm.reset(seed=0)
    rows.append(("physics only: Panda model, 20 mj_step", rate(*physics_loop(core.model, core.data[0]))))
    fetch.reset(seed=0)
    rows.append(("physics only: Fetch model, 20 mj_step",
                 rate(*physics_loop(fetch.unwrapped.model, fetch.unwrapped.data))))

    text = "\n".join(
        [
            "# Tasks B and C (arm, pick-and-place): env steps per second",
            "",
            "Single process, single thread, one core, measured in the same run (median of "
            f"{REPEATS} × {BUDGET:.0f} s). "
            f"MuJoCo {mujoco.__version__}, gymnasium {gym.__version__}, "
            f"gymnasium-robotics {gymnasium_robotics.__version__}. Random actions, reset at truncation.",
            "",
            "| env | env steps/s |",
            "|---|---:|",
            *[f"| {name} | {value:,.0f} |" for name, value in rows],
            "",
        ]
    )
    write_table(OUT, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
