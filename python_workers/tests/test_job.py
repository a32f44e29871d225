"""The job file: every field is checked before training, and errors name the field."""

import copy
import json
import subprocess
import sys

import pytest

from lierl_worker.job import JobError, parse

VALID = {
    "schema_version": 1, "job_id": "0123456789abcdef", "sweep": "t", "task": "direct",
    "state_repr": "tangent", "action_repr": "rm", "seed": 0, "total_steps": 3200,
    "algorithm": {
        "name": "ddpg", "n_envs": 32, "train_freq": 1600, "gradient_steps": 40, "learning_starts": 0,
        "batch_size": 256, "learning_rate": 0.001, "tau": 0.05, "gamma": 0.98, "net_arch": [64, 64],
        "buffer_size": 3200, "her_n_sampled_goal": 4, "noise_sigma": 0.2, "noise_uniform_prob": 0.3,
        "td_target_clamp": True, "grad_clip_norm": 5.0, "target_update": "per_train_call",
        "actor_head": "manifold", "update_precision": "float32", "expert_fraction": 0.0,
        "device": "cpu",
    },
    "env": {"max_angle": 0.314, "success_threshold": 0.1, "episode_steps": 50, "tangent_scale": 1.81},
    "eval": {"every": 1600, "episodes": 32},
    "checkpoint": {"every": 1600},
}


def with_change(path, value):
    raw = copy.deepcopy(VALID)
    *parents, leaf = path.split(".")
    target = raw
    for p in parents:
        target = target[p]
    if value is KeyError:
        del target[leaf]
    else:
        target[leaf] = value
    return raw


def test_a_valid_job_parses(tmp_path):
    job = parse(VALID, tmp_path / "job.json")
    assert job.algorithm.batch_size == 256 and job.env.max_angle == 0.314 and job.dir == tmp_path


@pytest.mark.parametrize(
    "path,value,message",
    [
        ("state_repr", "quaternion", "state_repr: unknown representation 'quaternion'"),
        ("action_repr", "axis_angle", "action_repr: unknown representation"),
        ("algorithm.batch_size", KeyError, "algorithm.batch_size: missing field"),
        ("algorithm.batch_size", "256", "algorithm.batch_size: expected an integer"),
        ("algorithm.batch_size", True, "algorithm.batch_size: expected an integer"),
        ("env.max_angle", "fast", "env.max_angle: expected a number"),
        ("eval.colour", 3, "eval.colour: unknown field"),
        ("task", "juggling", "task: unknown task 'juggling'"),
        ("algorithm.train_freq", 1000, "algorithm.train_freq: 1000 env steps is not a multiple"),
        ("algorithm.td_target_clamp", 1, "algorithm.td_target_clamp: expected true or false"),
        ("algorithm.target_update", "sometimes", "algorithm.target_update: unknown value 'sometimes'"),
        ("algorithm.actor_head", "sigmoid", "algorithm.actor_head: unknown value 'sigmoid' .known: manifold, tanh."),
        ("algorithm.update_precision", "float16", "algorithm.update_precision: unknown value 'float16'"),
        ("algorithm.expert_fraction", 0.5, "algorithm.expert_fraction: 0.5: task 'direct' has no scripted expert"),
        ("env.episode_steps", 100, "algorithm.learning_starts: 0: the first training call .after 1600 env steps. comes "
                                   "before the parallel envs have finished an episode .32 × 100 = 3200"),
        ("schema_version", 7, "schema_version: this worker reads version 1"),
    ],
)
def test_bad_fields_are_named(tmp_path, path, value, message):
    with pytest.raises(JobError, match=message.replace("(", r"\(")):
        parse(with_change(path, value), tmp_path / "job.json")


def test_the_command_line_rejects_a_bad_job_with_exit_2_before_training(tmp_path):
    path = tmp_path / "job.json"
    path.write_text(json.dumps(with_change("state_repr", "quaternion")))
    done = subprocess.run([sys.executable, "-m", "lierl_worker", "run", "--job", str(path)], capture_output=True, text=True)
    assert done.returncode == 2
    assert "state_repr: unknown representation 'quaternion'" in done.stderr
    assert not (tmp_path / "eval.csv").exists()
