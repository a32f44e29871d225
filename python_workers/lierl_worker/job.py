"""The job file: one training run's fully resolved configuration, as `lierl run` writes it.

This module reads and checks job files. The fields' allowed values are lierl's (src/schema.rs, the
owner), written as ``job_schema.json`` beside this module by ``lierl schema`` (a test keeps the copy
current); the structure (the dataclasses below), the older schemas and the rules between fields are
checked here. Every field is required (the orchestrator resolves all defaults, so the file alone
says exactly what produced a result); a missing field, an unknown field, a wrong type, a value out
of range or an unknown representation fails here, naming the field, before any training starts.

Schema 2 (the authors' protocol, SPEC §4–5) added the fields that say how the run follows the
authors where SB3 differs: ``algorithm.network_inputs``, ``minibatches``, ``noise_space``,
``warmup_actions``, ``her_future_start`` and ``eval.at_start``, ``eval.after_training``. A job file of
schema 1 (written before them) is read with `SCHEMA_1_DEFAULTS`: exactly what the worker did then,
so an old job re-runs to its old numbers. A newer schema is refused with the way to upgrade.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import lierl_orientation as lo

# The fields' allowed values, as lierl writes them (`lierl schema`, from src/schema.rs).
SCHEMA = json.loads((Path(__file__).with_name("job_schema.json")).read_text())
SCHEMA_VERSION = SCHEMA["schema_version"]
RULES = {field["path"]: field for field in SCHEMA["fields"]}
TASKS = tuple(RULES["task"]["choices"])
# The fields added within schema 2, with what a job file that leaves one out means (src/job.rs
# `OPTIONAL_FIELDS`): a job id hashes them only where they differ from it.
OPTIONAL = {path: rule["default"] for path, rule in RULES.items() if "default" in rule}
# The top-level fields a job id leaves out (src/job.rs `UNHASHED`).
UNHASHED: list[str] = list(SCHEMA["contract"]["identity"]["unhashed"])
# The paper's settings per task (src/job.rs `task_defaults`, the owner): the envs' defaults.
PAPER_DEFAULTS = SCHEMA["paper_defaults"]

# What a schema-1 job file leaves out, read as what the worker of that schema did (docs/protocol.md):
# SB3's CombinedExtractor over all three dict keys, one minibatch per gradient step for both networks,
# exploration noise in SB3's rescaled action space, uniform actions before learning_starts, HER goals
# from the next step on, no evaluation before training, evaluations inside the rollout (before that
# step's training call); and no expert (the field came later in schema 1, always 0 before).
SCHEMA_1_DEFAULTS = {
    "algorithm": {
        "expert_fraction": 0.0, "network_inputs": "all_keys", "minibatches": "shared", "noise_space": "scaled",
        "warmup_actions": "uniform", "her_future_start": "next",
    },
    "eval": {"at_start": False, "after_training": False},
}


class JobError(ValueError):
    """A job file that cannot be run; the message names the offending field."""


@dataclass(frozen=True)
class Algorithm:
    name: str
    n_envs: int
    train_freq: int  # env steps (summed over the parallel envs) between training calls
    gradient_steps: int
    learning_starts: int
    batch_size: int
    learning_rate: float
    tau: float
    gamma: float
    net_arch: list
    buffer_size: int
    her_n_sampled_goal: int
    noise_sigma: float
    noise_uniform_prob: float
    td_target_clamp: bool  # clamp TD targets to [-1/(1-gamma), 0], the range of the sparse return
    grad_clip_norm: float  # 0 disables
    target_update: str  # "per_train_call" (authors) or "per_gradient_step" (SB3)
    actor_head: str  # "manifold" (the paper's per-representation heads, SPEC §2) or "tanh"
    update_precision: str  # "float32", or "bfloat16" autocast of the gradient updates (opt-in)
    expert_fraction: float  # fraction of training episodes acted by the task's scripted expert (task C)
    network_inputs: str  # "observation_goal": observation ‖ desired_goal (authors); "all_keys": SB3's, + achieved_goal
    minibatches: str  # "independent": actor and critic each draw one per gradient step (authors); "shared"
    noise_space: str  # "env": σ and clipping in the env's action units (authors); "scaled": SB3's [-1, 1] space
    warmup_actions: str  # before learning_starts: "policy" + exploration (authors) or "uniform" (SB3)
    her_future_start: str  # HER goals from the achieved goals of step t on ("current", authors) or t+1 ("next", SB3)
    device: str
    # Fields added within schema 2 (their "default" in job_schema.json: what a file that leaves them
    # out ran with, and what a job id does not hash).
    quat_plus_head: str = "sigmoid_2z"  # quat_plus's w: σ(2z) (lierl's, the authors' pose actor) or "sigmoid", σ(z)
    matmul_library: str = "torch"  # the updates' float32 products: torch's (MKL on x86) or "openblas", numpy's (opt-in)


@dataclass(frozen=True)
class Env:
    max_angle: float
    success_threshold: float
    episode_steps: int
    tangent_scale: float  # tangent's per-component scale in the rel mode
    action_mode: str = "rel"  # the authors' modes: "rel", "rel_scale", "abs" (SPEC §2)
    quat_sign: str = "continuous"  # the state quaternion's sign: lierl's "continuous", the authors' "sign_preserving"


@dataclass(frozen=True)
class Eval:
    every: int
    episodes: int
    at_start: bool  # evaluate the untrained policy at env step 0 (authors)
    # The evaluation at env step k is of the policy after every training call due at or before k
    # (authors); false: inside the rollout, before the training call at k (schema 1).
    after_training: bool


@dataclass(frozen=True)
class Checkpoint:
    # Env steps between checkpoints, 0 for none: one is taken at the end of the first training
    # interval at or past each multiple of `every` (the run's last interval excepted).
    every: int


@dataclass(frozen=True)
class Job:
    schema_version: int
    job_id: str
    sweep: str
    # The grid variant's folder ("learning_rate=0.001,action_mode=rel_scale"), "" without axes; a
    # name like `sweep`, not hashed.
    variant: str
    task: str
    state_repr: str
    action_repr: str
    seed: int
    total_steps: int
    algorithm: Algorithm
    env: Env
    eval: Eval
    checkpoint: Checkpoint
    path: Path  # the job file; the job's results go into its directory
    # The id the file's settings hash to (`settings_id`; None for an older schema, hashed by another
    # lierl): a job_id that differs says the file was edited after lierl wrote it.
    settings_id: str | None

    @property
    def dir(self) -> Path:
        return self.path.parent


_TYPES = {int: "an integer", float: "a number", str: "a string", list: "a list", bool: "true or false"}


def _check_type(where: str, value: Any, kind: type) -> Any:
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if (isinstance(value, bool) and kind is not bool) or not isinstance(value, kind):
        raise JobError(f"{where}: expected {_TYPES[kind]}, got {type(value).__name__} {value!r}")
    if kind is float and not math.isfinite(value):
        raise JobError(f"{where}: expected a finite number, got {value!r}")
    return value


def _build(cls, where: str, raw: Any, extra: dict | None = None):
    if not isinstance(raw, dict):
        raise JobError(f"{where}: expected a table, got {type(raw).__name__}")
    wanted = [f for f in fields(cls) if f.name not in (extra or {})]
    names = {f.name for f in wanted}
    unknown = sorted(set(raw) - names)
    if unknown:
        raise JobError(f"{f'{where}.' if where else ''}{unknown[0]}: unknown field (known: {', '.join(sorted(names))})")
    values = dict(extra or {})
    for f in wanted:
        key = f"{where}.{f.name}" if where else f.name
        if f.name not in raw:
            if key in OPTIONAL:
                values[f.name] = OPTIONAL[key]
                continue
            raise JobError(f"{key}: missing field")
        kind = f.type if isinstance(f.type, type) else eval(f.type)  # noqa: S307 (dataclass annotations)
        if kind in (Algorithm, Env, Eval, Checkpoint):
            values[f.name] = _build(kind, key, raw[f.name])
        else:
            values[f.name] = _check_type(key, raw[f.name], kind)
    return cls(**values)


def _lookup(job: Job, path: str) -> Any:
    value: Any = job
    for part in path.split("."):
        value = getattr(value, part)
    return value


def _check_rule(path: str, value: Any, rule: dict) -> None:
    """`value` against its rule of job_schema.json; the message names the field and what is allowed."""
    kind = rule["type"]
    if kind == "integer" and not rule["min"] <= value <= rule["max"]:
        raise JobError(f"{path}: {value!r} is out of range ({rule['min']} to {rule['max']})")
    if kind == "real":
        low, high = rule["min"], rule["max"]
        above = value > low if rule["min_open"] else value >= low
        below = math.isfinite(value) if high is None else (value < high if rule["max_open"] else value <= high)
        if not (above and below):
            raise JobError(f"{path}: {value!r} must be in {rule['interval']}")
    if kind == "choice" and value not in rule["choices"]:
        raise JobError(f"{path}: unknown {rule['noun']} {value!r} (known: {', '.join(rule['choices'])})")
    if kind == "integer_list":
        if not rule["min_len"] <= len(value) <= rule["max_len"]:
            raise JobError(f"{path}: {len(value)} entries, out of range ({rule['min_len']} to {rule['max_len']})")
        for entry in value:
            if isinstance(entry, bool) or not isinstance(entry, int):
                raise JobError(f"{path}: an entry of {entry!r} is not an integer (a list of whole numbers)")
            if not rule["min"] <= entry <= rule["max"]:
                raise JobError(f"{path}: an entry of {entry!r} is out of range ({rule['min']} to {rule['max']})")


def upgrade(raw: dict) -> dict:
    """A decoded job file of an older schema with the fields it lacks filled in as that schema's
    worker ran (`SCHEMA_1_DEFAULTS`); files of this schema are returned as they are."""
    version = raw.get("schema_version")
    if version == SCHEMA_VERSION:
        return raw
    if version == 1:
        upgraded = dict(raw)
        for table, defaults in SCHEMA_1_DEFAULTS.items():
            if isinstance(raw.get(table), dict):
                given = raw[table]
                clash = sorted(set(defaults) & set(given) - {"expert_fraction"})
                if clash:
                    raise JobError(f"{table}.{clash[0]}: not a field of schema_version 1 (it is one of schema 2)")
                upgraded[table] = {**defaults, **given}
        return upgraded
    if isinstance(version, int) and not isinstance(version, bool) and version > SCHEMA_VERSION:
        raise JobError(
            f"schema_version: {version} was written by a newer lierl; this worker reads versions 1 to "
            f"{SCHEMA_VERSION}: update the checkout and run `make setup` to install the matching worker"
        )
    raise JobError(f"schema_version: this worker reads versions 1 to {SCHEMA_VERSION}, got {version!r}")


def settings_id(raw: dict) -> str | None:
    """The job id its settings hash to, as lierl computes it: the orientation wheel's ``job_identity``,
    the same Rust code as lierl's `Job::identity`, with the schema's unhashed fields and defaults; None
    for a job file of an older schema, which another lierl hashed."""
    if raw.get("schema_version") != SCHEMA_VERSION:
        return None
    optional = [(path, default) for path, default in OPTIONAL.items() if "." in path]  # `variant` is unhashed
    return lo.job_identity(json.dumps(raw), UNHASHED, optional)


def parse(raw: dict, path: Path) -> Job:
    """Validate a decoded job file; raise JobError naming the first bad field."""
    if not isinstance(raw, dict):
        raise JobError("job file: expected a JSON object")
    job = _build(Job, "", upgrade(raw), extra={"path": path, "settings_id": settings_id(raw) if isinstance(raw, dict) else None})
    for path, rule in RULES.items():
        _check_rule(path, _lookup(job, path), rule)
    if job.total_steps % job.algorithm.n_envs:
        raise JobError(
            f"total_steps: {job.total_steps} env steps is not a multiple of algorithm.n_envs = {job.algorithm.n_envs}"
        )
    if job.algorithm.train_freq % job.algorithm.n_envs:
        raise JobError(
            f"algorithm.train_freq: {job.algorithm.train_freq} env steps is not a multiple of "
            f"algorithm.n_envs = {job.algorithm.n_envs}"
        )
    alg = job.algorithm
    if job.env.quat_sign != "continuous" and job.task != "direct":
        raise JobError(f"env.quat_sign: {job.env.quat_sign!r}: task {job.task!r} reads its orientation from MuJoCo; "
                       "the sign convention is task direct's only (leave it out)")
    if alg.matmul_library == "openblas" and (alg.update_precision != "float32" or alg.device != "cpu"):
        raise JobError(f"algorithm.matmul_library: 'openblas' multiplies float32 on the CPU only; this job has "
                       f"update_precision {alg.update_precision!r} on device {alg.device!r} (leave it out: torch's products)")
    if job.env.action_mode != "rel" and job.task == "pickplace":
        raise JobError(f"env.action_mode: {job.env.action_mode!r}: task pickplace's scripted expert acts in the rel "
                       "mode only (leave it out)")
    if alg.expert_fraction > 0 and job.task != "pickplace":
        raise JobError(f"algorithm.expert_fraction: {alg.expert_fraction}: task {job.task!r} has no scripted expert "
                       "(only pickplace has one); set it to 0")
    first_training = (alg.learning_starts // alg.train_freq + 1) * alg.train_freq
    episode_end = alg.n_envs * job.env.episode_steps
    if first_training < episode_end:
        raise JobError(
            f"algorithm.learning_starts: {alg.learning_starts}: the first training call (after {first_training} env "
            f"steps) comes before the parallel envs have finished an episode ({alg.n_envs} × {job.env.episode_steps} = "
            f"{episode_end} env steps), and HER has no goals to sample; set it to at least "
            f"{episode_end - min(alg.train_freq, episode_end)}"
        )
    if job.eval.every % job.algorithm.n_envs:
        raise JobError(
            f"eval.every: {job.eval.every} env steps is not a multiple of "
            f"algorithm.n_envs = {job.algorithm.n_envs}"
        )
    return job


def load(path: str | Path) -> Job:
    path = Path(path)
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise JobError(f"job file {path} does not exist") from None
    except json.JSONDecodeError as err:
        raise JobError(f"job file {path} is not valid JSON: {err}") from None
    except UnicodeDecodeError:
        raise JobError(f"job file {path} is not UTF-8 text") from None
    except OSError as err:  # a directory, no permission, …
        raise JobError(f"job file {path} cannot be read: {err.strerror or err}") from None
    return parse(raw, path)
