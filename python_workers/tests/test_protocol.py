"""The authors' protocol where SB3 differs (SPEC §4–5; issue "the authors' algorithm, exactly"):
what the networks see, when the policy is evaluated, how minibatches are drawn, exploration in the
env's action units, the warm-up, HER's future window, and the provenance of the code that ran.
Each test also runs the schema-1 (SB3) variant, so that it fails if the option does nothing."""

import copy
import csv
import json
import os
import subprocess
import sys

import lierl_orientation as lo
import numpy as np
import pytest
import torch as th

from lierl_worker.algorithm import PaperDDPG, PaperHerReplayBuffer
from lierl_worker.envs.direct import DirectOrientationVecEnv
from lierl_worker.heads import HeadPolicy
from test_job import VALID, VALID_V1


def linear_inputs(module: th.nn.Module) -> int:
    return next(m for m in module.modules() if isinstance(m, th.nn.Linear)).in_features


def model_for(env, action_repr, network_inputs="observation_goal", **paper):
    model = PaperDDPG(
        HeadPolicy, env, batch_size=64, buffer_size=4000, learning_starts=0, train_freq=(50, "step"),
        gradient_steps=0, gamma=0.98, seed=0,
        replay_buffer_class=PaperHerReplayBuffer, replay_buffer_kwargs={"future_start": paper.pop("future_start", "current")},
        policy_kwargs={"net_arch": [32, 32], "action_repr": action_repr, "network_inputs": network_inputs,
                       "rotation_offset": paper.pop("rotation_offset", 0)},
    )
    settings = dict(sigma=0.2, uniform_prob=0.3, seed=0, td_target_clamp=True, grad_clip_norm=5.0,
                    target_update="per_train_call")
    settings.update(paper)
    model.configure_paper(**settings)
    return model


# --- 1. network inputs ------------------------------------------------------------------------------

@pytest.mark.parametrize("state_repr", lo.REPRESENTATIONS)
@pytest.mark.parametrize("action_repr", ["tangent", "matrix", "quat_plus"])
def test_task_a_networks_read_observation_and_goal_only(state_repr, action_repr):
    env = DirectOrientationVecEnv(2, state_repr=state_repr, action_repr=action_repr)
    d, a = lo.size(state_repr), lo.action_size(action_repr)
    authors = model_for(env, action_repr)
    assert linear_inputs(authors.actor) == 2 * d  # observation ‖ desired_goal (tangent: 6)
    assert linear_inputs(authors.critic) == 2 * d + a  # ‖ action
    sb3 = model_for(env, action_repr, network_inputs="all_keys")
    assert linear_inputs(sb3.actor) == 3 * d  # + achieved_goal, the state once more (tangent: 9)
    assert linear_inputs(sb3.critic) == 3 * d + a


def test_the_extractor_concatenates_observation_then_desired_goal():
    env = DirectOrientationVecEnv(3, state_repr="tangent", action_repr="tangent")
    env.seed(0)
    obs = env.reset()
    model = model_for(env, "tangent")
    tensors, _ = model.policy.obs_to_tensor(obs)
    features = model.actor.features_extractor(tensors)
    np.testing.assert_array_equal(features.numpy(), np.concatenate([obs["observation"], obs["desired_goal"]], axis=1))


@pytest.mark.parametrize("task", ["arm", "pickplace"])
def test_mujoco_tasks_networks_read_observation_and_goal_only(task):
    if task == "arm":
        from lierl_worker.envs.arm import ArmOrientationVecEnv as Env
    else:
        from lierl_worker.envs.pickplace import PickPlaceVecEnv as Env
    env = Env(2, state_repr="quat", action_repr="r6")
    spaces = env.observation_space.spaces
    o, g = spaces["observation"].shape[0], spaces["desired_goal"].shape[0]
    model = model_for(env, "r6", rotation_offset=3 if task == "pickplace" else 0)
    assert linear_inputs(model.actor) == o + g
    assert linear_inputs(model.critic) == o + g + env.action_space.shape[0]


# --- 2. evaluation schedule ---------------------------------------------------------------------------

def run_job(tmp_path, raw):
    path = tmp_path / "job.json"
    path.write_text(json.dumps(raw))
    done = subprocess.run([sys.executable, "-m", "lierl_worker", "run", "--job", str(path)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    return [(int(r["env_steps"]), int(r["updates"])) for r in rows], json.loads((tmp_path / "result.json").read_text())


def tiny(raw):
    raw = copy.deepcopy(raw)
    raw["total_steps"] = raw["algorithm"]["buffer_size"] = 4800
    raw["algorithm"]["net_arch"] = [16]
    raw["algorithm"]["batch_size"] = 32
    raw["eval"]["every"] = 1600
    raw["eval"]["episodes"] = 8
    return raw


def test_evaluations_follow_the_training_calls_due_and_start_before_training(tmp_path):
    rows, result = run_job(tmp_path, tiny(VALID))
    # Step 0: the untrained policy; then each evaluation after its step's training call (40 updates
    # each); the last one follows the last training call.
    assert rows == [(0, 0), (1600, 40), (3200, 80), (4800, 120)]
    assert result["evaluations"] == 4


def test_schema_1_evaluations_run_inside_the_rollout_before_the_training_call(tmp_path):
    rows, _ = run_job(tmp_path, tiny(VALID_V1))
    assert rows == [(1600, 0), (3200, 40), (4800, 80)]


def test_an_evaluation_inside_a_training_interval_sees_the_training_calls_before_it(tmp_path):
    raw = tiny(VALID)
    raw["eval"]["every"] = 800  # between two training calls, and at them
    rows, _ = run_job(tmp_path, raw)
    assert rows == [(0, 0), (800, 0), (1600, 40), (2400, 40), (3200, 80), (4000, 80), (4800, 120)]


# --- 3. minibatches -------------------------------------------------------------------------------

def recorded_samples(minibatches, seed=3):
    env = DirectOrientationVecEnv(8, state_repr="tangent", action_repr="tangent")
    env.seed(0)
    model = model_for(env, "tangent", minibatches=minibatches)
    model.learn(800)
    drawn = []
    sample = model.replay_buffer.sample

    def record(*args, **kwargs):
        data = sample(*args, **kwargs)
        drawn.append(data.observations["observation"].clone())
        return data

    model.replay_buffer.sample = record
    np.random.seed(seed)
    model.train(gradient_steps=2, batch_size=64)
    return drawn


def test_actor_and_critic_draw_their_own_seeded_minibatches():
    drawn = recorded_samples("independent")
    assert len(drawn) == 4  # critic, actor, critic, actor
    assert not th.equal(drawn[0], drawn[1]) and not th.equal(drawn[2], drawn[3])
    again = recorded_samples("independent")
    assert all(th.equal(a, b) for a, b in zip(drawn, again))  # seeded: the same draws again
    assert len(recorded_samples("shared")) == 2  # SB3's: one per gradient step, for both


# --- 4. exploration in the env's action units -------------------------------------------------------

ACTION_REPRS = lo.ACTION_REPRESENTATIONS


def exploration_samples(action_repr, sigma, uniform_prob, noise_space="env", n=20000):
    env = DirectOrientationVecEnv(2, state_repr="tangent", action_repr=action_repr)
    model = model_for(env, action_repr, sigma=sigma, uniform_prob=uniform_prob, noise_space=noise_space)
    low, high = env.action_space.low, env.action_space.high
    centre = (low + high) / 2
    model.predict = lambda obs, deterministic=True: (np.tile(centre, (n, 1)), None)
    model._last_obs = None
    model.num_timesteps = 10_000
    action, scaled = model._sample_action(learning_starts=0, n_envs=n)
    np.testing.assert_allclose(model.policy.unscale_action(scaled), action, atol=1e-6)
    return action, centre, low, high


@pytest.mark.parametrize("action_repr", ACTION_REPRS)
def test_gaussian_exploration_has_sigma_0_2_in_env_units_in_every_dimension(action_repr):
    action, centre, low, high = exploration_samples(action_repr, sigma=0.2, uniform_prob=0.0)
    assert (action >= low).all() and (action <= high).all()
    np.testing.assert_allclose(action.mean(axis=0), centre, atol=0.01)
    # Clipping at ±2.5σ (quat_plus's w: centre 0.5, box [0, 1]) trims σ by about 1.5 %.
    np.testing.assert_allclose(action.std(axis=0), 0.2, rtol=0.04)


def test_sb3s_scaled_noise_halves_sigma_on_quat_plus_w():
    action, *_ = exploration_samples("quat_plus", sigma=0.2, uniform_prob=0.0, noise_space="scaled")
    np.testing.assert_allclose(action.std(axis=0)[:3], 0.2, rtol=0.04)
    np.testing.assert_allclose(action.std(axis=0)[3], 0.1, rtol=0.04)


@pytest.mark.parametrize("action_repr", ACTION_REPRS)
def test_uniform_exploration_covers_the_action_box_for_30_percent_of_samples(action_repr):
    action, centre, low, high = exploration_samples(action_repr, sigma=1e-6, uniform_prob=0.3)
    replaced = np.abs(action - centre).max(axis=1) > 1e-3
    assert abs(replaced.mean() - 0.3) < 0.015
    uniform = action[replaced]
    np.testing.assert_allclose(uniform.mean(axis=0), centre, atol=0.03)
    np.testing.assert_allclose(uniform.std(axis=0), (high - low) / np.sqrt(12), rtol=0.04)
    assert (uniform >= low).all() and (uniform <= high).all()


# --- 5. warm-up ------------------------------------------------------------------------------------

@pytest.mark.parametrize("warmup", ["policy", "uniform"])
def test_before_learning_starts_the_policy_acts_unless_uniform_warmup_is_asked_for(warmup):
    env = DirectOrientationVecEnv(2, state_repr="tangent", action_repr="tangent")
    model = model_for(env, "tangent", sigma=1e-6, uniform_prob=0.0, warmup_actions=warmup)
    greedy = np.full((500, 3), 0.25, dtype=np.float32)
    model.predict = lambda obs, deterministic=True: (greedy, None)
    model._last_obs, model.num_timesteps = None, 0
    action, _ = model._sample_action(learning_starts=3200, n_envs=500)
    if warmup == "policy":
        np.testing.assert_allclose(action, greedy, atol=1e-4)
    else:
        assert np.abs(action - greedy).max() > 0.5 and abs(float(action.mean())) < 0.1


# --- 6. HER's future window -------------------------------------------------------------------------

@pytest.mark.parametrize("future_start", ["current", "next"])
def test_her_future_goals_come_from_the_steps_the_window_names(future_start):
    env = DirectOrientationVecEnv(1, state_repr="quat", action_repr="tangent", episode_steps=10)
    env.seed(0)
    model = model_for(env, "tangent", future_start=future_start)
    model.learn(30)  # three whole 10-step episodes of env 0
    buffer = model.replay_buffer
    obs, nxt = buffer.observations["achieved_goal"][:, 0], buffer.next_observations["achieved_goal"][:, 0]
    np.random.seed(0)
    t = 13  # step 3 of the second episode (steps 10 … 19)
    goals = buffer._sample_goals(np.full(2000, t), np.zeros(2000, dtype=int))
    allowed = obs[t:20] if future_start == "current" else nxt[t:20]
    found = {int(np.flatnonzero((allowed == g).all(axis=1))[0]) for g in goals}
    assert found == set(range(7))  # every step of the window drawn, nothing outside it
    own = obs[t]  # the state step t starts from: a goal only in the authors' window
    assert any((g == own).all() for g in goals) == (future_start == "current")


# --- 8. provenance of the code that ran -------------------------------------------------------------

def git(*args):
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return subprocess.run(["git", "-C", root, *args], capture_output=True, text=True, check=True).stdout.strip()


def test_a_jobs_result_names_the_code_that_ran(tmp_path, monkeypatch):
    from lierl_worker import provenance

    monkeypatch.setenv("LIERL_BUILD_COMMIT", git("rev-parse", "HEAD"))
    monkeypatch.setenv("LIERL_BUILD_DIRTY", "false")
    monkeypatch.setenv("LIERL_BUILD_SOURCE_TREE", git("rev-parse", "HEAD:src"))
    record = provenance.code()
    assert record["worker"]["git_commit"] == git("rev-parse", "HEAD")
    assert record["lierl"]["source_tree"] == git("rev-parse", "HEAD:src")
    assert set(lo.BUILD) == {"git_commit", "git_dirty", "source_tree"}
    assert not any("lierl was built" in m for m in record["mismatch"])
    # A binary built from other sources is named.
    monkeypatch.setenv("LIERL_BUILD_SOURCE_TREE", "0" * 40)
    assert any("lierl was built from src at commit" in m for m in provenance.code()["mismatch"])
    # So is a wheel built from other sources than python_workers/orientation holds.
    monkeypatch.setattr(lo, "BUILD", {"git_commit": "abc", "git_dirty": False, "source_tree": "1" * 40})
    assert any(m.startswith("lierl_orientation was built from python_workers/orientation at commit abc")
               for m in provenance.code()["mismatch"])


def test_a_jobs_machine_record_names_the_cpu_model_and_its_matrix_units():
    """result.json's machine says which CPU ran the job: its seconds (and, with other kernels, the last
    bits of its numbers) depend on it; bfloat16 is fast only with amx_bf16 or avx512_bf16."""
    from lierl_worker import provenance

    xeon = ("processor\t: 0\nmodel name\t: Intel(R) Xeon(R)  Platinum 8480+\n"
            "flags\t\t: fpu avx2 fma avx512f avx512_bf16 amx_bf16 amx_tile avx512_bf16x\n"
            "processor\t: 1\nmodel name\t: Intel(R) Xeon(R) Platinum 8480+\nflags\t\t: fpu\n")
    assert provenance.cpu(xeon) == {"cpu_model": "Intel(R) Xeon(R) Platinum 8480+",
                                    "cpu_flags": ["amx_bf16", "amx_tile", "avx512_bf16", "avx512f", "avx2", "fma"]}
    assert provenance.cpu("model name\t: AMD EPYC\nflags\t: fpu avx avx2 fma sha_ni\n") == {
        "cpu_model": "AMD EPYC", "cpu_flags": ["avx2", "fma"]}
    assert provenance.cpu("") == {"cpu_model": "unknown", "cpu_flags": []}
    here = provenance.cpu()
    assert here["cpu_model"] and set(here["cpu_flags"]) <= set(provenance.MATRIX_FLAGS)


def test_a_jobs_machine_record_names_the_kernels_torch_used():
    """result.json records the kernels torch's CPU operators used (a CPU held to AVX2 computes an AVX2
    CPU's numbers: docs/performance.md) and the variables that held them, each part of the run too."""
    from lierl_worker import provenance

    code = "import json; from lierl_worker import provenance; print(json.dumps(provenance.here()))"
    plain = {k: v for k, v in os.environ.items() if k not in provenance.KERNEL_LIMITS}
    free = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=plain, check=True).stdout)
    assert set(free["cpu_kernels"]) == {"torch"} and free["cpu_kernels"]["torch"] in ("DEFAULT", "AVX2", "AVX512", "ZVECTOR", "VSX"), free
    assert {k: free[k] for k in ("cpu_model", "cpu_flags")} == provenance.cpu()
    limits = {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"}
    if "avx2" not in provenance.cpu()["cpu_flags"]:
        pytest.skip("this CPU has no AVX2 to hold the kernels to")
    held = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**plain, **limits}, check=True).stdout)
    assert held["cpu_kernels"] == {"torch": "AVX2", **limits}, held


def test_the_installed_wheel_was_built_from_the_checkouts_orientation_sources():
    # `make setup` rebuilds the wheel whenever python_workers/orientation changes; a stale one would
    # make every result's provenance wrong.
    if lo.BUILD["git_dirty"] or subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "python_workers/orientation"],
                                               cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))) or ".").returncode:
        pytest.skip("python_workers/orientation has uncommitted changes: the wheel's tree cannot be compared")
    assert lo.BUILD["source_tree"] == git("rev-parse", "HEAD:python_workers/orientation")
