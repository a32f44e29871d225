"""Task C (pick-and-place with orientation, Franka Panda with gripper): env checkers, action semantics,
rewards, truncation, exact state restore, and the scripted expert's measured success rate."""

import copy
import itertools
import json
import subprocess
import sys

import gymnasium as gym
import lierl_orientation as lo
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from lierl_worker.envs.pickplace import (
    CUBE_HALF, POSITION_THRESHOLD, TABLE_TOP, PickPlaceCore, PickPlaceEnv, PickPlaceExpert, PickPlaceVecEnv,
    observation_space, rotation_action,
)
from test_job import VALID

PAIRS = list(itertools.product(lo.REPRESENTATIONS, lo.ACTION_REPRESENTATIONS))


@pytest.mark.parametrize("state_repr,action_repr", PAIRS)
def test_env_checkers_pass(state_repr, action_repr):
    env = gym.make("lierl/PickPlaceOrientation-v0", state_repr=state_repr, action_repr=action_repr)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(PickPlaceEnv(state_repr=state_repr, action_repr=action_repr), warn=False)


def test_random_actions_keep_every_observation_inside_its_declared_space():
    # The env checkers draw unseeded random actions; this is their rollout, seeded and longer, so a component
    # that leaves its Box (the fingers overshoot their soft joint limit) fails here every time, not by chance.
    env = PickPlaceVecEnv(64, state_repr="tangent", action_repr="tangent", episode_steps=50)
    space = observation_space("tangent")
    rng = np.random.default_rng(0)
    env.seed(0)
    obs, opening = env.reset(), 0.0
    for _ in range(300):
        obs, _, _, _ = env.step(rng.uniform(-1, 1, size=(64, env.action_space.shape[0])).astype(np.float32))
        for key, box in space.items():
            outside = np.abs(obs[key]) > box.high
            assert not outside.any(), (key, np.nonzero(outside.any(axis=0))[0], np.abs(obs[key]).max(axis=0))
        opening = max(opening, float(obs["observation"][:, 6].max()))
    assert opening > 1.0  # the overshoot this bound is for does happen in this rollout


def test_the_start_layout_and_goals():
    env = PickPlaceVecEnv(64, state_repr="quat")
    env.seed(0)
    obs = env.reset()
    core = env.core
    k = 4
    assert obs["observation"].shape == (64, 3 + k + 1 + 3 + k + 3 + 3 + 7)
    assert obs["achieved_goal"].shape == obs["desired_goal"].shape == (64, 3 + k)
    np.testing.assert_allclose(obs["observation"][:, 3 + k], 1.0)  # fingers open
    cube = core.cube_pos()
    np.testing.assert_allclose(cube[:, 2], TABLE_TOP + CUBE_HALF)  # on the table
    # Lying flat: the cube's z axis is the world's (up to the cube's symmetry: here exactly).
    z_axis = lo.from_quat(core.cube_quat(), "matrix").reshape(-1, 3, 3)[:, :, 2]
    np.testing.assert_allclose(z_axis, np.broadcast_to([0, 0, 1], z_axis.shape), atol=1e-9)
    # Goals in the air, turned at most π/2 from the cube's start orientation, spread over that range.
    assert np.all(core.goal_pos[:, 2] > TABLE_TOP + CUBE_HALF + 0.05)
    turn = lo.distance(core.cube_quat(), core.goal)
    assert np.all(turn <= np.pi / 2 + 1e-9) and turn.max() > 1.2 and turn.min() < 0.4
    np.testing.assert_array_equal(obs["achieved_goal"][:, :3], cube.astype(np.float32))


@pytest.mark.parametrize("action_repr", lo.ACTION_REPRESENTATIONS)
def test_a_step_never_turns_the_target_more_than_max_angle_from_the_hand(action_repr):
    env = PickPlaceVecEnv(16, state_repr="quat", action_repr=action_repr, episode_steps=10)
    env.seed(1)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(15):
        hand, position = env.core.ee_quat(), env.core.ee_pos()
        actions = rng.uniform(env.action_space.low, env.action_space.high, (16, env.action_space.shape[0]))
        env.step(actions)
        target = np.stack([d.mocap_quat[0, [1, 2, 3, 0]] for d in env.core.data])
        moved = np.stack([d.mocap_pos[0] for d in env.core.data]) - position
        fresh = env.core.t == 0
        assert np.all(lo.distance(hand, target)[~fresh] <= env.core.max_angle + 1e-9)
        assert np.all(np.abs(moved[~fresh]) <= 0.05 + 1e-12)


@pytest.mark.parametrize("action_repr", lo.ACTION_REPRESENTATIONS)
def test_expert_rotation_actions_invert_the_action_maps(action_repr):
    rng = np.random.default_rng(2)
    current, target = lo.random_quat(200, 1), lo.random_quat(200, 2)
    max_angle = 0.2 * np.pi
    action = rotation_action(current, target, action_repr, max_angle)
    reached = lo.apply_action(current, action, action_repr, max_angle)
    # One step turns toward the target by min(angle, max_angle) along the geodesic.
    angle = lo.distance(current, target)
    np.testing.assert_allclose(lo.distance(reached, target), np.maximum(angle - max_angle, 0.0), atol=1e-6)
    assert rng is not None


def test_compute_reward_on_relabelled_goals_matches_the_env():
    env = PickPlaceVecEnv(8, state_repr="r6", action_repr="tangent")
    env.seed(3)
    env.reset()
    expert = PickPlaceExpert(env.core)
    achieved, rewards = [], []
    for _ in range(99):  # the 100th step resets every env (its observation is the next episode's)
        obs, reward, _, _ = env.step(expert.act())
        achieved.append(obs["achieved_goal"].copy())
        rewards.append(reward)
        recomputed = env.env_method("compute_reward", obs["achieved_goal"], obs["desired_goal"], [{}] * 8, indices=[0])[0]
        assert np.array_equal(recomputed, reward)
    rewards = np.concatenate(rewards)
    assert (rewards == 0).any() and (rewards == -1).any()
    a = np.concatenate(achieved)
    assert np.all(env.core.compute_reward(a, a) == 0)
    # A relabelled goal: position and orientation both decide.
    shifted = a.copy()
    shifted[:, 0] += POSITION_THRESHOLD * 1.5
    assert np.all(env.core.compute_reward(a, shifted) == -1)


def test_episodes_truncate_at_100_and_never_terminate():
    env = gym.make("lierl/PickPlaceOrientation-v0")
    env.reset(seed=3)
    for t in range(1, 101):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (t == 100)


def test_a_restored_state_continues_exactly():
    env = PickPlaceVecEnv(4, state_repr="quat", episode_steps=7)
    env.seed(5)
    env.reset()
    expert = PickPlaceExpert(env.core)
    for _ in range(5):
        env.step(expert.act())
    saved = copy.deepcopy(env.get_state())
    rng = np.random.default_rng(0)
    actions = [rng.uniform(env.action_space.low, env.action_space.high, (4, env.action_space.shape[0])) for _ in range(6)]
    first = [env.step(a)[0] for a in actions]
    again = PickPlaceVecEnv(4, state_repr="quat", episode_steps=7)
    again.set_state(saved)
    for a, expected in zip(actions, first):
        obs = again.step(a)[0]
        for key in obs:
            np.testing.assert_array_equal(obs[key], expected[key])


def expert_success(action_repr: str, n: int = 40, seed: int = 0) -> float:
    env = PickPlaceVecEnv(n, state_repr=action_repr if action_repr != "rm" else "quat", action_repr=action_repr)
    env.seed(seed)
    env.reset()
    expert = PickPlaceExpert(env.core)
    for _ in range(100):
        _, reward, _, _ = env.step(expert.act())
    return float(np.mean(reward == 0))


@pytest.mark.parametrize("action_repr", ["tangent", "matrix", "quat_plus"])
def test_the_expert_places_most_cubes(action_repr):
    # Measured 0.80 on these 40 episodes for every action representation (the expert's actions are
    # the same rotations in each); the misses are cubes it knocks over or grasps off-centre.
    assert expert_success(action_repr) >= 0.65


def test_the_expert_acts_the_same_in_every_action_representation():
    paths = {}
    for action_repr in lo.ACTION_REPRESENTATIONS:
        env = PickPlaceVecEnv(4, state_repr="tangent", action_repr=action_repr)
        env.seed(6)
        env.reset()
        expert = PickPlaceExpert(env.core)
        for _ in range(40):
            env.step(expert.act())
        paths[action_repr] = np.concatenate([env.core.ee_pos(), env.core.ee_quat()], axis=1)
    for action_repr, path in paths.items():
        np.testing.assert_allclose(path, paths["tangent"], atol=1e-4, err_msg=action_repr)


def test_a_tiny_training_run_works_end_to_end(tmp_path):
    job = copy.deepcopy(VALID)
    job.update(task="pickplace", state_repr="quat_plus", action_repr="quat_plus", total_steps=1600)
    job["algorithm"].update(n_envs=8, train_freq=800, gradient_steps=5, batch_size=64, gamma=0.99,
                            net_arch=[32, 32], buffer_size=1600)
    job["env"].update(episode_steps=100, max_angle=0.2 * np.pi)
    job["eval"].update(every=800, episodes=8)
    path = tmp_path / "job.json"
    path.write_text(json.dumps(job))
    done = subprocess.run([sys.executable, "-m", "lierl_worker", "run", "--job", str(path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["total_steps"] == 1600 and result["evaluations"] == 3  # steps 0, 800, 1600
