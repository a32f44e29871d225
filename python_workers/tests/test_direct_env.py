"""Task A (direct orientation control): both env checkers, dynamics, rewards and truncation."""

import itertools
import json
import math

import gymnasium as gym
import lierl_orientation as lo
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from lierl_worker.envs.direct import DirectOrientationEnv, DirectOrientationVecEnv

PAIRS = list(itertools.product(lo.REPRESENTATIONS, lo.ACTION_REPRESENTATIONS))


@pytest.mark.parametrize("state_repr,action_repr", PAIRS)
def test_env_checkers_pass(state_repr, action_repr):
    env = gym.make("lierl/DirectOrientation-v0", state_repr=state_repr, action_repr=action_repr)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(DirectOrientationEnv(state_repr=state_repr, action_repr=action_repr), warn=False)


@pytest.mark.parametrize("action_repr", lo.ACTION_REPRESENTATIONS)
def test_a_step_never_rotates_more_than_max_angle(action_repr):
    env = DirectOrientationVecEnv(64, state_repr="quat", action_repr=action_repr)
    env.seed(1)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        before = env.core.state.copy()
        actions = rng.uniform(env.action_space.low, env.action_space.high, (64, env.action_space.shape[0]))
        env.step(actions)
        moved = lo.distance(before, env.core.state)
        fresh = env.core.t == 0  # autoreset copies jumped to a new start state
        assert np.all(moved[~fresh] <= env.core.max_angle + 1e-9)


@pytest.mark.parametrize("state_repr", lo.REPRESENTATIONS)
def test_compute_reward_on_relabelled_goals_matches_the_env(state_repr):
    env = DirectOrientationVecEnv(16, state_repr=state_repr, action_repr="tangent", success_threshold=0.3)
    env.seed(2)
    obs = env.reset()
    achieved, rewards = [], []
    for _ in range(30):
        # A greedy tangent action towards the goal makes some copies succeed.
        delta = lo.ominus(env.core.state, env.core.goal)
        obs, reward, _, _ = env.step(np.clip(delta / env.core.tangent_scale, -1, 1))
        achieved.append(obs["achieved_goal"].copy())
        rewards.append(reward)
        desired = obs["desired_goal"]
        recomputed = env.env_method("compute_reward", obs["achieved_goal"], desired, [{}] * 16, indices=[0])[0]
        assert np.array_equal(recomputed, reward)
    assert (np.concatenate(rewards) == 0).any() and (np.concatenate(rewards) == -1).any()
    # Relabelled: an achieved goal used as the desired goal is a success.
    a = np.concatenate(achieved)
    assert np.all(env.core.compute_reward(a, a) == 0)


def test_episodes_truncate_at_50_and_never_terminate():
    env = gym.make("lierl/DirectOrientation-v0")
    env.reset(seed=3)
    for t in range(1, 51):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (t == 50)


def test_vec_env_autoreset_keeps_the_final_observation():
    env = DirectOrientationVecEnv(4, episode_steps=3)
    env.seed(4)
    env.reset()
    for _ in range(2):
        _, _, done, infos = env.step(np.zeros((4, 3)))
        assert not done.any()
    last_state = env.core.encode(env.core.state).copy()
    obs, _, done, infos = env.step(np.zeros((4, 3)))  # zero tangent action: the state stays
    assert done.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"]
        np.testing.assert_allclose(info["terminal_observation"]["observation"], last_state[i], atol=1e-6)
    assert (env.core.t == 0).all()


def test_a_greedy_controller_solves_every_episode():
    env = DirectOrientationVecEnv(32, state_repr="matrix", action_repr="tangent")
    env.seed(5)
    env.reset()
    final = None
    for _ in range(50):
        delta = lo.ominus(env.core.state, env.core.goal)
        _, final, _, _ = env.step(np.clip(delta / env.core.tangent_scale, -1, 1))
    assert np.all(final == 0), "π/0.1π = 10 steps reach any goal; 50 are plenty"


def test_observations_use_the_authors_scaling():
    env = DirectOrientationVecEnv(8, state_repr="tangent")
    obs = env.reset()
    assert np.all(np.linalg.norm(obs["observation"], axis=1) <= math.sqrt(3) + 1e-6)
    env = DirectOrientationVecEnv(8, state_repr="euler")
    obs = env.reset()
    assert np.all(np.abs(obs["observation"]) <= 1.0)
