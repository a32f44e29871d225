"""The job file: every field is checked before training, and errors name the field."""

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lierl_worker.job import OPTIONAL, JobError, parse, settings_id

VALID = {
    "schema_version": 2, "job_id": "0123456789abcdef", "sweep": "t", "task": "direct",
    "state_repr": "tangent", "action_repr": "rm", "seed": 0, "total_steps": 3200,
    "algorithm": {
        "name": "ddpg", "n_envs": 32, "train_freq": 1600, "gradient_steps": 40, "learning_starts": 0,
        "batch_size": 256, "learning_rate": 0.001, "tau": 0.05, "gamma": 0.98, "net_arch": [64, 64],
        "buffer_size": 3200, "her_n_sampled_goal": 4, "noise_sigma": 0.2, "noise_uniform_prob": 0.3,
        "td_target_clamp": True, "grad_clip_norm": 5.0, "target_update": "per_train_call",
        "actor_head": "manifold", "update_precision": "float32", "expert_fraction": 0.0,
        "network_inputs": "observation_goal", "minibatches": "independent", "noise_space": "env",
        "warmup_actions": "policy", "her_future_start": "current", "device": "cpu",
    },
    "env": {"max_angle": 0.314, "success_threshold": 0.1, "episode_steps": 50, "tangent_scale": 1.81},
    "eval": {"every": 1600, "episodes": 32, "at_start": True, "after_training": True},
    "checkpoint": {"every": 1600},
}

# The same job as a schema-1 file (before the authors' protocol fields, and before expert_fraction).
VALID_V1 = copy.deepcopy(VALID)
VALID_V1["schema_version"] = 1
for _field in ("expert_fraction", "network_inputs", "minibatches", "noise_space", "warmup_actions", "her_future_start"):
    del VALID_V1["algorithm"][_field]
for _field in ("at_start", "after_training"):
    del VALID_V1["eval"][_field]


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
        ("schema_version", 7, "schema_version: 7 was written by a newer lierl; this worker reads versions 1 to 2: "
                              "update the checkout and run `make setup`"),
        ("schema_version", "2", "schema_version: this worker reads versions 1 to 2, got '2'"),
        ("algorithm.network_inputs", "everything", "algorithm.network_inputs: unknown value 'everything' "
                                                   ".known: observation_goal, all_keys."),
        ("algorithm.minibatches", "one", "algorithm.minibatches: unknown value 'one'"),
        ("algorithm.noise_space", "raw", "algorithm.noise_space: unknown value 'raw'"),
        ("algorithm.warmup_actions", "random", "algorithm.warmup_actions: unknown value 'random'"),
        ("algorithm.her_future_start", "final", "algorithm.her_future_start: unknown value 'final'"),
        ("eval.at_start", "yes", "eval.at_start: expected true or false"),
        ("eval.after_training", KeyError, "eval.after_training: missing field"),
        ("env.max_angle", 4.0, "env.max_angle: 4.0 must be in .0, π]"),
        ("algorithm.gamma", 1.0, "algorithm.gamma: 1.0 must be in .0, 1."),
        ("algorithm.tau", -3.0, "algorithm.tau: -3.0 must be in .0, 1]"),
        ("algorithm.learning_rate", -1.0, "algorithm.learning_rate: -1.0 must be in .0, ∞."),
        ("algorithm.noise_uniform_prob", 1.5, "algorithm.noise_uniform_prob: 1.5 must be in .0, 1]"),
        ("env.success_threshold", -1.0, "env.success_threshold: -1.0 must be in .0, π]"),
        # Ranges the worker had no copy of before lierl's schema became the one statement of them.
        ("algorithm.her_n_sampled_goal", 5000, "algorithm.her_n_sampled_goal: 5000 is out of range .0 to 1000."),
        ("algorithm.net_arch", [256, 0], "algorithm.net_arch: an entry of 0 is out of range .1 to 1048576."),
        ("algorithm.net_arch", [256.0], "algorithm.net_arch: an entry of 256.0 is not an integer"),
        ("comment", "hi", "^comment: unknown field"),
        ("env.tangent_scale", -1.0, "env.tangent_scale: -1.0 must be in .0, 1e12]"),
        ("env.tangent_scale", 1e300, "env.tangent_scale: 1e.300 must be in .0, 1e12]"),
        ("algorithm.grad_clip_norm", -0.5, "algorithm.grad_clip_norm: -0.5 must be in .0, ∞. .0 disables the clip."),
        ("seed", 2**32, "seed: 4294967296 is out of range .0 to 4294967295."),
        ("total_steps", 200_016, "total_steps: 200016 env steps is not a multiple of algorithm.n_envs = 32"),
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


@pytest.mark.parametrize("kind", ["directory", "not_utf8", "top_level_field"])
def test_an_unreadable_job_file_is_rejected_with_exit_2_not_a_crash(tmp_path, kind):
    # exit 1 would be a crash, which lierl retries; exit 2 is a bad job file, which it does not.
    path = tmp_path / "job.json"
    if kind == "directory":
        path.mkdir()
        expected = "cannot be read"
    elif kind == "not_utf8":
        path.write_bytes(b"\xff\xfe{}")
        expected = "is not UTF-8 text"
    else:
        path.write_text(json.dumps(with_change("comment", "hello")))
        expected = "job.json: comment: unknown field"
    done = subprocess.run([sys.executable, "-m", "lierl_worker", "run", "--job", str(path)], capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert expected in done.stderr and "Traceback" not in done.stderr, done.stderr


def test_a_schema_1_job_file_is_read_as_that_schema_ran(tmp_path):
    job = parse(copy.deepcopy(VALID_V1), tmp_path / "job.json")
    assert job.schema_version == 1
    a = job.algorithm
    assert (a.expert_fraction, a.network_inputs, a.minibatches, a.noise_space, a.warmup_actions, a.her_future_start) == (
        0.0, "all_keys", "shared", "scaled", "uniform", "next")
    assert (job.eval.at_start, job.eval.after_training) == (False, False)
    # A schema-2 field in a schema-1 file is a mistake, not a setting.
    raw = copy.deepcopy(VALID_V1)
    raw["algorithm"]["minibatches"] = "independent"
    with pytest.raises(JobError, match="algorithm.minibatches: not a field of schema_version 1"):
        parse(raw, tmp_path / "job.json")


def test_every_committed_job_file_is_still_readable():
    from pathlib import Path

    from lierl_worker.job import load

    root = Path(__file__).resolve().parents[2] / "experiments" / "results"
    files = sorted(root.glob("*/*/*/*/seed-*/job.json"))
    assert len(files) >= 90, f"the committed results are missing under {root}"
    for path in files:
        job = load(path)
        assert job.job_id == json.loads(path.read_text())["job_id"]


def test_the_envs_take_their_defaults_from_lierls_paper_defaults():
    # One owner: src/grid.rs `task_defaults` (task A's env settings from the orientation crate), written
    # into job_schema.json by `lierl schema`. An env built by hand must default to what a job file of
    # that task holds, and the paper's job parses as it is.
    import inspect

    from lierl_worker.envs.arm import ArmOrientationCore
    from lierl_worker.envs.direct import DirectOrientationCore, DirectOrientationVecEnv
    from lierl_worker.envs.pickplace import PickPlaceCore
    from lierl_worker.job import PAPER_DEFAULTS, TASKS

    assert sorted(PAPER_DEFAULTS) == sorted(TASKS)
    for task, env in [("direct", DirectOrientationCore), ("arm", ArmOrientationCore), ("pickplace", PickPlaceCore)]:
        defaults = {k: p.default for k, p in inspect.signature(env.__init__).parameters.items()}
        for key, value in PAPER_DEFAULTS[task]["env"].items():
            if key not in defaults and f"env.{key}" in OPTIONAL:
                continue  # a setting added later that this task takes only at its default (job.py refuses others)
            assert defaults[key] == value and type(defaults[key]) is type(value), (task, key, defaults[key], value)
        job = copy.deepcopy(VALID)
        job.update(task=task, total_steps=PAPER_DEFAULTS[task]["total_steps"])
        for table in ("algorithm", "env", "eval"):
            job[table] = {**job[table], **PAPER_DEFAULTS[task][table]}
        job["algorithm"]["learning_starts"] = 1600  # lierl derives it from the episode length
        parse(job, None)
    # The wheel's task A batch has the same defaults in its own signature.
    import lierl_orientation as lo

    batch = lo.DirectOrientationBatch(2)
    assert isinstance(DirectOrientationVecEnv(2).core.batch, lo.DirectOrientationBatch)
    assert (batch.max_angle, batch.success_threshold, batch.episode_steps) == tuple(
        PAPER_DEFAULTS["direct"]["env"][k] for k in ("max_angle", "success_threshold", "episode_steps")
    )


REPO = Path(__file__).resolve().parents[2]


def test_every_committed_job_file_hashes_to_its_job_id():
    """The worker's `settings_id` (the wheel's job_identity, the code of lierl's `Job::identity`) on every
    committed schema-2 job file: the settings as Python reads them reach the hash unchanged."""
    files = sorted(REPO.glob("experiments/results/**/job.json"))
    checked = 0
    for path in files:
        raw = json.loads(path.read_text())
        if raw["schema_version"] == 1:
            assert settings_id(raw) is None  # hashed by another lierl: not checked
            continue
        assert settings_id(raw) == raw["job_id"], path
        checked += 1
    assert checked > 100, f"only {checked} schema-2 job files under experiments/results"
    edited = json.loads(files[-1].read_text())
    if edited["schema_version"] == 2:
        edited["total_steps"] += 32
        assert settings_id(edited) != edited["job_id"]
        assert settings_id({**edited, "sweep": "renamed", "checkpoint": {"every": 0}}) == settings_id(edited)


def planned_jobs(tmp_path: Path, grid_body: str) -> list[dict]:
    """The job files `lierl plan --json` would write for a grid of `grid_body` (the real binary)."""
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    lierl = target / "debug" / "lierl"
    assert lierl.exists(), f"{lierl} is missing: build it with `make setup` (cargo build) before the Python tests"
    grid = tmp_path / "g.toml"
    grid.write_text(f'name = "g"\nresults = "{tmp_path / "results"}"\n{grid_body}')
    done = subprocess.run([str(lierl), "plan", str(grid), "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return [entry["job"] for entry in json.loads(done.stdout)["jobs"]]


def test_floats_are_laid_out_as_lierl_hashes_them(tmp_path):
    """lierl (serde_json, ryu) writes 1e-5 as 0.00001 and 1.5e-7 as 1.5e-7, Python 1e-05: the jobs lierl
    plans with such settings hash, in the worker (json.dumps into the wheel's job_identity), to their ids."""
    jobs = planned_jobs(tmp_path, 'state_reprs = ["quat"]\naction_reprs = ["tangent", "rm"]\n'
                        "seeds = [0, 4294967295]\n[algorithm]\nlearning_rate = 1e-5\ntau = 1.5e-7\nnoise_sigma = 0.123456789\n"
                        '[env]\nmax_angle = 3e-7\ntangent_scale = "rel_scale"\n[[tasks]]\nname = "direct"\n')
    assert len(jobs) == 4
    for job in jobs:
        assert settings_id(job) == job["job_id"], job


def test_the_fields_added_within_schema_2_default_to_what_ran_before(tmp_path):
    """action_mode, quat_sign, quat_plus_head and matmul_library may be left out (every job file before them does): they
    then read as the study's behaviour, and a job id hashes each only where it is not that default."""
    job = parse(VALID, tmp_path / "job.json")
    assert (job.env.action_mode, job.env.quat_sign, job.algorithm.quat_plus_head) == ("rel", "continuous", "sigmoid_2z")
    explicit = with_change("env.action_mode", "rel")
    explicit["env"]["quat_sign"] = "continuous"
    explicit["algorithm"]["quat_plus_head"] = "sigmoid_2z"
    assert settings_id(explicit) == settings_id(VALID)
    for path, value in (("env.action_mode", "rel_scale"), ("env.quat_sign", "sign_preserving"),
                        ("algorithm.quat_plus_head", "sigmoid")):
        changed = with_change(path, value)
        assert settings_id(changed) != settings_id(VALID), path
        assert parse(changed, tmp_path / "job.json") is not None
    assert parse(VALID, tmp_path / "job.json").algorithm.matmul_library == "torch"
    openblas = with_change("algorithm.matmul_library", "openblas")
    assert settings_id(openblas) != settings_id(VALID) and parse(openblas, tmp_path / "job.json") is not None
    openblas["algorithm"]["update_precision"] = "bfloat16"
    with pytest.raises(JobError, match="algorithm.matmul_library: 'openblas' multiplies float32 on the CPU only; .*'bfloat16'"):
        parse(openblas, tmp_path / "job.json")
    with pytest.raises(JobError, match="env.action_mode: unknown action mode 'relative' .known: rel, rel_scale, abs."):
        parse(with_change("env.action_mode", "relative"), tmp_path / "job.json")
    on_arm = with_change("env.quat_sign", "sign_preserving")
    on_arm.update(task="arm", total_steps=6400)
    on_arm["algorithm"]["learning_starts"] = 1600
    on_arm["env"]["episode_steps"] = 100
    with pytest.raises(JobError, match="env.quat_sign: 'sign_preserving': task 'arm' reads its orientation from MuJoCo"):
        parse(on_arm, tmp_path / "job.json")


def test_both_sides_hash_the_added_fields_alike(tmp_path):
    """lierl's `Job::identity` and the worker's `settings_id` agree on jobs that set the added fields."""
    jobs = planned_jobs(tmp_path, 'state_reprs = ["quat"]\naction_reprs = "all"\n[algorithm]\nquat_plus_head = "sigmoid"\nmatmul_library = "openblas"\n'
                        '[env]\naction_mode = "rel_scale"\nquat_sign = "sign_preserving"\n[[tasks]]\nname = "direct"\n')
    assert len(jobs) == 7
    for job in jobs:
        assert settings_id(job) == job["job_id"], job
        parse(job, tmp_path / "job.json")
    modes = {job["action_repr"]: job["env"]["action_mode"] for job in jobs}
    assert modes["tangent"] == "rel" and modes["quat"] == "rel_scale"  # tangent's canonical form
    assert all(job["algorithm"]["matmul_library"] == "openblas" for job in jobs)
    heads = {job["action_repr"]: job["algorithm"]["quat_plus_head"] for job in jobs}
    assert heads["quat_plus"] == "sigmoid" and heads["matrix"] == "sigmoid_2z"


def test_a_variants_job_file_names_its_variant_and_hashes_without_it(tmp_path):
    """A grid with axes writes each job's variant (its folder) into the job file: the worker reads it,
    and the id, as lierl's, leaves it out (the same settings are the same job in any variant)."""
    jobs = planned_jobs(tmp_path, 'state_reprs = ["tangent"]\naction_reprs = ["quat"]\n'
                        '[axes]\n"algorithm.learning_rate" = [1e-3, 3e-4]\n[[tasks]]\nname = "direct"\n')
    assert [job["variant"] for job in jobs] == ["learning_rate=0.001", "learning_rate=0.0003"]
    for job in jobs:
        assert settings_id(job) == job["job_id"]
        assert parse(job, tmp_path / "job.json").variant == job["variant"]
        assert settings_id({k: v for k, v in job.items() if k != "variant"}) == job["job_id"]
    plain = planned_jobs(tmp_path, 'state_reprs = ["tangent"]\naction_reprs = ["quat"]\n'
                         '[algorithm]\nlearning_rate = 3e-4\n[[tasks]]\nname = "direct"\n')
    assert "variant" not in plain[0] and parse(plain[0], tmp_path / "job.json").variant == ""
    assert plain[0]["job_id"] == jobs[1]["job_id"]
