"""Task B (end-effector orientation control, Franka Panda): env checkers, action semantics, rewards,
truncation, exact state restore, a scripted controller's success rate and a training smoke run."""

import copy
import csv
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

from lierl_worker.envs.arm import ArmOrientationEnv, ArmOrientationVecEnv
from test_job import VALID

# Every pair: both checkers take about 0.1 s a pair (the model is compiled once per process).
PAIRS = list(itertools.product(lo.REPRESENTATIONS, lo.ACTION_REPRESENTATIONS))


def greedy(env):
    """The scripted relative controller: the tangent from the hand to the goal, in the hand's frame."""
    delta = lo.ominus(env.core.ee_quat(), env.core.goal)
    return np.clip(delta / env.core.tangent_scale, -1, 1)


@pytest.mark.parametrize("state_repr,action_repr", PAIRS)
def test_env_checkers_pass(state_repr, action_repr):
    env = gym.make("lierl/ArmOrientation-v0", state_repr=state_repr, action_repr=action_repr)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(ArmOrientationEnv(state_repr=state_repr, action_repr=action_repr), warn=False)


def test_the_observation_layout():
    env = ArmOrientationVecEnv(3, state_repr="matrix")
    env.seed(0)
    obs = env.reset()
    assert obs["observation"].shape == (3, 9 + 3 + 7) and obs["observation"].dtype == np.float32
    np.testing.assert_array_equal(obs["observation"][:, :9], obs["achieved_goal"])
    np.testing.assert_array_equal(obs["observation"][:, 9:12], 0.0)  # at rest
    # The start pose: hand pointing straight down (its z axis along the world's -z).
    hand = obs["achieved_goal"][0].reshape(3, 3)
    np.testing.assert_allclose(hand[:, 2], [0, 0, -1], atol=2e-3)
    assert not np.array_equal(obs["desired_goal"][0], obs["desired_goal"][1])


@pytest.mark.parametrize("action_repr", lo.ACTION_REPRESENTATIONS)
def test_a_step_never_turns_the_target_more_than_max_angle_from_the_hand(action_repr):
    env = ArmOrientationVecEnv(16, state_repr="quat", action_repr=action_repr, episode_steps=10)
    env.seed(1)
    env.reset()
    rng = np.random.default_rng(0)
    start_position = np.stack([d.mocap_pos.copy() for d in env.core.data])
    for _ in range(15):
        hand = env.core.ee_quat()
        actions = rng.uniform(env.action_space.low, env.action_space.high, (16, env.action_space.shape[0]))
        env.step(actions)
        target = env.core.mocap_quat()
        fresh = env.core.t == 0  # autoreset copies went back to the start
        assert np.all(lo.distance(hand, target)[~fresh] <= env.core.max_angle + 1e-9)
        # The position is not the policy's: the mocap stays at the start pose.
        np.testing.assert_array_equal(np.stack([d.mocap_pos for d in env.core.data]), start_position)


def test_compute_reward_on_relabelled_goals_matches_the_env():
    env = ArmOrientationVecEnv(8, state_repr="r6", action_repr="tangent", success_threshold=0.3)
    env.seed(2)
    env.reset()
    achieved, rewards = [], []
    for _ in range(40):
        obs, reward, _, _ = env.step(greedy(env))
        achieved.append(obs["achieved_goal"].copy())
        rewards.append(reward)
        recomputed = env.env_method("compute_reward", obs["achieved_goal"], obs["desired_goal"], [{}] * 8,
                                    indices=[0])[0]
        assert np.array_equal(recomputed, reward)
    rewards = np.concatenate(rewards)
    assert (rewards == 0).any() and (rewards == -1).any()
    a = np.concatenate(achieved)
    assert np.all(env.core.compute_reward(a, a) == 0)
    # And a relabelled goal from later in the episode scores as the true reward would.
    later = np.roll(a, -8, axis=0)
    truth = env.core.reward_from_quats(lo.to_quat(a.astype(np.float64), "r6", observation=True),
                                       lo.to_quat(later.astype(np.float64), "r6", observation=True))
    assert np.array_equal(env.core.compute_reward(a, later), truth)


def test_episodes_truncate_at_100_and_never_terminate():
    env = gym.make("lierl/ArmOrientation-v0")
    env.reset(seed=3)
    for t in range(1, 101):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (t == 100)


def test_vec_env_autoreset_keeps_the_final_observation():
    env = ArmOrientationVecEnv(4, episode_steps=3)
    env.seed(4)
    start = env.reset()
    for _ in range(2):
        _, _, done, _ = env.step(greedy(env))
        assert not done.any()
    obs, _, done, infos = env.step(greedy(env))
    assert done.all() and (env.core.t == 0).all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"]
        # The final observation is the turned hand, the returned one the start pose again.
        assert not np.allclose(info["terminal_observation"]["observation"], start["observation"][i])
        np.testing.assert_array_equal(obs["achieved_goal"][i], start["achieved_goal"][i])


def test_a_restored_state_continues_exactly():
    env = ArmOrientationVecEnv(4, state_repr="quat", episode_steps=7)
    env.seed(5)
    env.reset()
    for _ in range(5):
        env.step(greedy(env))
    saved = copy.deepcopy(env.get_state())
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (4, 3)) for _ in range(6)]  # crosses an autoreset
    first = [env.step(a)[0] for a in actions]
    again = ArmOrientationVecEnv(4, state_repr="quat", episode_steps=7)
    again.set_state(saved)
    for a, expected in zip(actions, first):
        obs = again.step(a)[0]
        for key in obs:
            np.testing.assert_array_equal(obs[key], expected[key])


def test_the_scripted_relative_controller_reaches_most_goals():
    # Measured 0.75 on these 40 goals (0.6 to 0.9, mean 0.78, on seven other sets of 20); the misses
    # are goals the geodesic path cannot reach without running into a joint limit (mostly the wrist's).
    env = ArmOrientationVecEnv(40, state_repr="quat", action_repr="tangent")
    env.seed(0)
    env.reset()
    for _ in range(100):
        _, reward, _, _ = env.step(greedy(env))
    assert np.mean(reward == 0) >= 0.6


def test_a_tiny_training_run_works_end_to_end(tmp_path):
    job = copy.deepcopy(VALID)
    job.update(task="arm", state_repr="quat_plus", action_repr="tangent", total_steps=1600)
    job["algorithm"].update(n_envs=8, train_freq=800, gradient_steps=5, batch_size=64, gamma=0.99,
                            net_arch=[32, 32], buffer_size=1600)
    job["env"].update(episode_steps=100)
    job["eval"].update(every=800, episodes=8)
    job["checkpoint"].update(every=800)
    path = tmp_path / "job.json"
    path.write_text(json.dumps(job))
    done = subprocess.run([sys.executable, "-m", "lierl_worker", "run", "--job", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    events = [json.loads(line)["event"] for line in done.stdout.splitlines()]
    assert events[0] == "start" and events[-1] == "done" and "checkpoint" in events
    with open(tmp_path / "eval.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [0, 800, 1600] and {r["task"] for r in rows} == {"arm"}
    assert (tmp_path / "DONE").exists()
