"""Saved policies: a finished job keeps its trained policy, and `evaluate_saved` re-evaluates it.

Layout: ``DIR/policy/final.pt``, the policy after the last training call (the one the job's last
evaluation row measured), and ``DIR/policy/step-<env steps>.pt``, the policy of the run's last
checkpoint where it took one. Each holds the policy's networks (actor, critic and their targets, as
SB3's ``policy.state_dict()``), the job id and the env steps it was trained for; no optimiser state
and no replay buffer (a checkpoint has those). Written as a temporary file, then renamed. The files
are out of git (`.gitignore`); ``lierl status --finished`` never lists them.

Re-evaluation builds the job's model afresh, loads the networks and runs the worker's own evaluation
(`evaluation.evaluate`) with the seed the run used for that evaluation, ``(seed × 1,000,003 + env
steps) mod 2³²``: on the same kind of CPU with the same torch thread count it gives the job's row to
the last digit.
"""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path
from typing import Any

POLICY_DIR = "policy"
FINAL = "final"
FORMAT_VERSION = 1
_STEP = re.compile(r"step-(\d+)")


def directory(job_dir: Path) -> Path:
    return job_dir / POLICY_DIR


def evaluation_seed(job_seed: int, env_steps: int) -> int:
    """The seed of the evaluation at `env_steps` (train.py's, so a saved policy re-evaluates to its row)."""
    return (job_seed * 1_000_003 + env_steps) % 2**32


def _write(path: Path, payload: dict[str, Any]) -> None:
    import torch

    path.parent.mkdir(exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        torch.save(payload, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save(job, networks: dict, env_steps: int, name: str) -> Path:
    """Write `networks` (a policy's state_dict) as DIR/policy/<name>.pt."""
    path = directory(job.dir) / f"{name}.pt"
    _write(path, {"format": FORMAT_VERSION, "job_id": job.job_id, "env_steps": env_steps, "policy": networks})
    return path


def keep_checkpoints_policy(job, checkpoint_dir: Path) -> Path | None:
    """The policy of the newest complete checkpoint under `checkpoint_dir` as DIR/policy/step-<n>.pt,
    before the checkpoint is discarded; None where the run took none."""
    import torch

    steps = sorted(
        (int(m.group(1)), entry) for entry in (checkpoint_dir.iterdir() if checkpoint_dir.is_dir() else [])
        if (m := _STEP.fullmatch(entry.name)) and (entry / "state.pt").is_file()
    )
    if not steps:
        return None
    env_steps, newest = steps[-1]
    state = torch.load(newest / "state.pt", map_location="cpu", weights_only=False)
    if state.get("job_id") != job.job_id:
        return None
    return save(job, state["parameters"]["policy"], env_steps, f"step-{env_steps}")


def available(job_dir: Path) -> list[str]:
    """The saved policies' names (final first, then the checkpoints' by env steps)."""
    names = [p.stem for p in directory(job_dir).glob("*.pt")]
    return sorted(names, key=lambda n: (n != FINAL, int(m.group(1)) if (m := _STEP.fullmatch(n)) else 0))


def evaluate_saved(job, name: str = FINAL, episodes: int | None = None, seed: int | None = None) -> dict[str, Any]:
    """Re-evaluate the saved policy `name` of `job` with the worker's evaluation: its success rate,
    mean reward per step and mean final angle, with the env steps, episodes and seed used."""
    import torch

    from lierl_worker.evaluation import evaluate
    from lierl_worker.job import JobError
    from lierl_worker.train import _pin_threads, build_model, make_vec_env_factory

    path = directory(job.dir) / f"{name}.pt"
    if not path.is_file():
        have = available(job.dir)
        raise JobError(
            f"policy {name!r}: {path} does not exist ("
            + (f"this job has: {', '.join(have)}" if have else "the job saved no policy: it ran before lierl kept them, "
               "or has not finished")
            + ")"
        )
    saved = torch.load(path, map_location="cpu", weights_only=False)
    if saved.get("job_id") != job.job_id:
        raise JobError(f"policy {name!r}: {path} is job {saved.get('job_id')}'s, not {job.job_id}'s")
    threads = _pin_threads()
    make_env = make_vec_env_factory(job)
    env = make_env(job.algorithm.n_envs)
    # The replay buffer is never filled here: the smallest one HER accepts.
    small = dataclasses.replace(job.algorithm, buffer_size=job.algorithm.n_envs * job.env.episode_steps)
    model = build_model(dataclasses.replace(job, algorithm=small), env)
    model.policy.load_state_dict(saved["policy"])
    model.policy.set_training_mode(False)
    env.close()
    episodes = job.eval.episodes if episodes is None else episodes
    seed = evaluation_seed(job.seed, saved["env_steps"]) if seed is None else seed
    result = evaluate(model, make_env, episodes, job.env.episode_steps, seed=seed, n_envs=job.algorithm.n_envs)
    return {
        "job_id": job.job_id, "policy": name, "env_steps": saved["env_steps"], "episodes": episodes, "seed": seed,
        "torch_threads": threads, "success_rate": result.success_rate, "mean_reward": result.mean_reward,
        "mean_final_angle": result.mean_final_angle,
    }
