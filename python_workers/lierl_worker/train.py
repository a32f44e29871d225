"""One training run from a job file: build the task, train DDPG+HER, evaluate, write the metrics.

The job directory receives, in this order: ``eval.csv`` (one row per evaluation, appended as they
happen), ``summary.csv`` and ``result.json`` (the run's totals), and last ``DONE``, the completion
marker the orchestrator trusts. Progress goes to stdout as protocol lines (see `protocol`).
"""

from __future__ import annotations

import csv
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from lierl_worker import protocol
from lierl_worker.job import Job, JobError

METRICS_SCHEMA_VERSION = 1
EVAL_COLUMNS = [
    "job_id", "task", "state_repr", "action_repr", "seed",
    "env_steps", "success_rate", "mean_reward", "mean_final_angle", "wall_seconds",
]
SUMMARY_COLUMNS = [
    "schema_version", "job_id", "sweep", "task", "state_repr", "action_repr", "seed", "total_steps",
    "evaluations", "final_success_rate", "final_mean_reward", "final_mean_final_angle",
    "train_seconds", "rollout_seconds", "eval_seconds", "wall_seconds", "torch_threads",
]


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _pin_threads() -> int:
    """Torch threads = cores in the CPU mask this process was started with."""
    import torch

    cores = len(os.sched_getaffinity(0))
    torch.set_num_threads(cores)
    return cores


def make_vec_env_factory(job: Job):
    if job.task != "direct":
        raise JobError(f"task: {job.task!r} is not implemented in this worker yet (only 'direct')")
    from lierl_worker.envs.direct import DirectOrientationVecEnv

    def make(n: int):
        return DirectOrientationVecEnv(
            n,
            state_repr=job.state_repr,
            action_repr=job.action_repr,
            max_angle=job.env.max_angle,
            success_threshold=job.env.success_threshold,
            episode_steps=job.env.episode_steps,
            tangent_scale=job.env.tangent_scale,
        )

    return make


def run(job: Job) -> dict:
    import torch
    from stable_baselines3 import HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger

    from lierl_worker.algorithm import ALGORITHM_CLASSES
    from lierl_worker.evaluation import evaluate

    wall_start = time.perf_counter()
    if job.total_steps % job.algorithm.n_envs:
        raise JobError(
            f"total_steps: {job.total_steps} is not a multiple of algorithm.n_envs = {job.algorithm.n_envs}"
        )
    make_env = make_vec_env_factory(job)
    threads = _pin_threads()
    torch.manual_seed(job.seed)
    protocol.emit(
        "start", job.job_id, total_steps=job.total_steps, torch_threads=threads,
        cpu_affinity=sorted(os.sched_getaffinity(0)),
    )

    env = make_env(job.algorithm.n_envs)
    env.seed(job.seed)
    alg = job.algorithm
    model = ALGORITHM_CLASSES[alg.name](
        "MultiInputPolicy",
        env,
        learning_rate=alg.learning_rate,
        buffer_size=alg.buffer_size,
        learning_starts=alg.learning_starts,
        batch_size=alg.batch_size,
        tau=alg.tau,
        gamma=alg.gamma,
        train_freq=(alg.train_freq // alg.n_envs, "step"),
        gradient_steps=alg.gradient_steps,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": alg.her_n_sampled_goal, "goal_selection_strategy": "future"},
        policy_kwargs={"net_arch": list(alg.net_arch)},
        seed=job.seed,
        device=alg.device,
        verbose=0,
    )
    model.set_logger(Logger(folder=None, output_formats=[]))  # no empty log folders under /tmp
    model.configure_paper(
        sigma=alg.noise_sigma, uniform_prob=alg.noise_uniform_prob, seed=job.seed,
        td_target_clamp=alg.td_target_clamp, grad_clip_norm=alg.grad_clip_norm,
        target_update=alg.target_update,
    )

    eval_path = job.dir / "eval.csv"
    eval_file = eval_path.open("w", newline="")
    writer = csv.writer(eval_file)
    writer.writerow(EVAL_COLUMNS)
    rows: list[dict] = []
    eval_seconds = 0.0

    def run_evaluation(env_steps: int) -> None:
        nonlocal eval_seconds
        start = time.perf_counter()
        result = evaluate(
            model, make_env, job.eval.episodes, job.env.episode_steps,
            seed=(job.seed * 1_000_003 + env_steps) % 2**32, n_envs=alg.n_envs,
        )
        eval_seconds += time.perf_counter() - start
        row = {
            "job_id": job.job_id, "task": job.task, "state_repr": job.state_repr,
            "action_repr": job.action_repr, "seed": job.seed, "env_steps": env_steps,
            "success_rate": result.success_rate, "mean_reward": result.mean_reward,
            "mean_final_angle": result.mean_final_angle,
            "wall_seconds": round(time.perf_counter() - wall_start, 3),
        }
        rows.append(row)
        writer.writerow([row[c] for c in EVAL_COLUMNS])
        eval_file.flush()
        protocol.emit(
            "eval", job.job_id, env_steps=env_steps, success_rate=result.success_rate,
            mean_reward=result.mean_reward, mean_final_angle=result.mean_final_angle,
        )

    class Schedule(BaseCallback):
        def _on_step(self) -> bool:
            steps = self.model.num_timesteps
            if steps % alg.train_freq == 0:
                protocol.emit("progress", job.job_id, env_steps=steps, total_steps=job.total_steps)
            if steps % job.eval.every == 0:
                run_evaluation(steps)
            return True

    learn_start = time.perf_counter()
    model.learn(total_timesteps=job.total_steps, callback=Schedule())
    learn_seconds = time.perf_counter() - learn_start
    if not rows or rows[-1]["env_steps"] != model.num_timesteps:
        run_evaluation(model.num_timesteps)  # the final policy's evaluation
    eval_file.close()

    final = rows[-1]
    summary = {
        "schema_version": METRICS_SCHEMA_VERSION, "job_id": job.job_id, "sweep": job.sweep,
        "task": job.task, "state_repr": job.state_repr, "action_repr": job.action_repr,
        "seed": job.seed, "total_steps": model.num_timesteps, "evaluations": len(rows),
        "final_success_rate": final["success_rate"], "final_mean_reward": final["mean_reward"],
        "final_mean_final_angle": final["mean_final_angle"],
        "train_seconds": round(model.train_seconds, 4),
        # Rollout = env interaction, action selection and HER storage: the learn loop minus updates and evals.
        "rollout_seconds": round(learn_seconds - model.train_seconds - eval_seconds, 4),
        "eval_seconds": round(eval_seconds, 4),
        "wall_seconds": round(time.perf_counter() - wall_start, 4),
        "torch_threads": threads,
    }
    with (job.dir / "summary.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(SUMMARY_COLUMNS)
        w.writerow([summary[c] for c in SUMMARY_COLUMNS])
    result = {
        **summary,
        "machine": {
            "hostname": platform.node(), "processor": platform.processor() or platform.machine(),
            "cpu_affinity": sorted(os.sched_getaffinity(0)), "python": platform.python_version(),
            "torch": torch.__version__, "numpy": np.__version__,
        },
    }
    _write_atomic(job.dir / "result.json", json.dumps(result, indent=2) + "\n")
    _write_atomic(job.dir / "DONE", job.job_id + "\n")  # the completion marker, always last
    protocol.emit("done", job.job_id, wall_seconds=summary["wall_seconds"], **{
        k: summary[k] for k in ("final_success_rate", "final_mean_reward", "train_seconds", "rollout_seconds")
    })
    return summary
