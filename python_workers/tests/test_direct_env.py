"""Task A (direct orientation control): both env checkers, dynamics, rewards and truncation, and the
wheel's batched stepper against a numpy/scipy reference, autoreset and determinism."""

import importlib.util
import itertools
import json
import math
from pathlib import Path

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


# --- the wheel's batched stepper against the numpy/scipy reference --------------------------------

def _load_reference():
    """The numpy/scipy task A of the environment benchmark: testing against it also proves the
    benchmark compares like with like."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_envs.py"
    spec = importlib.util.spec_from_file_location("bench_envs", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


reference = _load_reference()


def _random_actions(env, rng):
    space = env.action_space
    return rng.uniform(space.low, space.high, (env.num_envs, space.shape[0])).astype(np.float32)


@pytest.mark.parametrize("state_repr,action_repr", PAIRS)
def test_the_wheel_steps_as_the_numpy_scipy_reference(state_repr, action_repr):
    n, steps = 16, 5
    env = DirectOrientationVecEnv(n, state_repr=state_repr, action_repr=action_repr, episode_steps=steps)
    env.seed(7)
    env.reset()
    core, rng = env.core, np.random.default_rng(0)
    for _ in range(2 * steps + 2):
        state, goal, t = core.state, core.goal, core.t
        actions = _random_actions(env, rng)
        after, angle, reward = reference.dynamics(
            state, goal, actions.astype(np.float64), action_repr, core.max_angle, core.tangent_scale,
            core.success_threshold)
        final_obs, goal_obs = reference.encode(after, state_repr), reference.encode(goal, state_repr)

        obs, rewards, dones, infos = env.step(actions)

        np.testing.assert_array_equal(rewards, reward)
        np.testing.assert_array_equal(dones, t + 1 >= steps)
        np.testing.assert_allclose([info["angle"] for info in infos], angle, rtol=0, atol=1e-9)
        assert [info["is_success"] for info in infos] == (reward == 0).tolist()
        kept, reset = ~dones, np.flatnonzero(dones)
        np.testing.assert_allclose(core.state[kept], after[kept], rtol=0, atol=1e-9)
        for key, expected in (("observation", final_obs), ("achieved_goal", final_obs), ("desired_goal", goal_obs)):
            np.testing.assert_allclose(obs[key][kept], expected[kept], rtol=0, atol=2e-6)  # float32
            for i in reset:  # autoreset: the true final observation is in the info
                np.testing.assert_allclose(infos[i]["terminal_observation"][key], expected[i], rtol=0, atol=2e-6)
        for i in reset:
            assert infos[i]["TimeLimit.truncated"]
        assert all("terminal_observation" not in infos[i] for i in np.flatnonzero(kept))
        # ... and the returned observation is the new episode's first.
        assert (core.t[reset] == 0).all() and (core.t[kept] == t[kept] + 1).all()
        np.testing.assert_array_equal(obs["observation"][reset], core.encode(core.state[reset]))
        np.testing.assert_array_equal(obs["desired_goal"][reset], core.encode(core.goal[reset]))
        np.testing.assert_array_equal(obs["achieved_goal"], obs["observation"])


def _trajectory(env, steps, rng):
    out = [env.reset()["observation"].copy()]
    for _ in range(steps):
        obs, reward, done, _ = env.step(_random_actions(env, rng))
        out += [obs["observation"].copy(), obs["desired_goal"].copy(), reward.copy(), done.copy()]
    return out


def test_a_seed_fixes_every_step_and_the_generator_state_resumes_exactly():
    def run(seed):
        env = DirectOrientationVecEnv(8, state_repr="quat", action_repr="rm", episode_steps=4)
        env.seed(seed)
        return _trajectory(env, 13, np.random.default_rng(1))

    first, again, other = run(3), run(3), run(4)
    assert all(np.array_equal(a, b) for a, b in zip(first, again))
    assert not np.array_equal(first[0], other[0])

    # The state the checkpoint saves (state, goal, t, generator) continues a run bit for bit.
    env, resumed = (DirectOrientationVecEnv(8, state_repr="quat", action_repr="rm", episode_steps=4) for _ in range(2))
    env.seed(5)
    _trajectory(env, 6, np.random.default_rng(2))
    resumed.core.state, resumed.core.goal, resumed.core.t = env.core.state, env.core.goal, env.core.t
    resumed.core.rng_state = env.core.rng_state
    for _ in range(9):
        actions = _random_actions(env, np.random.default_rng(3))
        a, b = env.step(actions), resumed.step(actions)
        assert all(np.array_equal(a[0][k], b[0][k]) for k in a[0])
        assert np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    assert np.array_equal(env.core.state, resumed.core.state)


def test_the_wheel_stepper_rejects_bad_input_and_changes_nothing():
    batch = lo.DirectOrientationBatch(4, "matrix", "tangent", seed=0)
    obs = np.zeros((3, 4, 9), dtype=np.float32)
    term, rewards, dones, angles = np.zeros_like(obs), np.zeros(4, np.float32), np.zeros(4, bool), np.zeros(4)
    batch.reset(obs)
    state, t = batch.state, batch.t
    actions = np.zeros((4, 3))
    actions[2, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        batch.step(actions, obs, rewards, dones, angles, term)
    with pytest.raises(ValueError, match=r"actions: expected shape \(4, 3\)"):
        batch.step(np.zeros((4, 4)), obs, rewards, dones, angles, term)
    with pytest.raises(TypeError, match="float32"):
        batch.step(np.zeros((4, 3)), obs.astype(np.float64), rewards, dones, angles, term)
    with pytest.raises(ValueError, match="terminal_observations"):
        batch.step(np.zeros((4, 3)), obs, rewards, dones, angles, obs)  # the same buffer twice
    frozen = obs.copy()
    frozen.flags.writeable = False
    with pytest.raises(ValueError, match="observations"):
        batch.step(np.zeros((4, 3)), frozen, rewards, dones, angles, term)
    assert np.array_equal(batch.state, state) and np.array_equal(batch.t, t)
    with pytest.raises(ValueError, match="episode_steps"):
        lo.DirectOrientationBatch(4, episode_steps=0)
    with pytest.raises(ValueError, match="rng_state"):
        batch.rng_state = ((0, 0, 0, 0), None)
