"""One training run from a job file: build the task, train DDPG+HER, evaluate, write the metrics.

The job directory receives, in this order: ``eval.csv`` (one row per evaluation, appended as they
happen), ``summary.csv`` and ``result.json`` (the run's totals), and last ``DONE``, the completion
marker the orchestrator trusts. Progress goes to stdout as protocol lines (see `protocol`).

Every ``checkpoint.every`` env steps the run is saved under ``checkpoint/`` (see `checkpoint`). A
worker started on a job with a checkpoint of the same job id continues from it: ``eval.csv`` is
rewritten with the rows up to the checkpoint (so none is duplicated) and the run ends with the
same evaluations, env steps and metrics as an uninterrupted one. The checkpoint is deleted once
``DONE`` is written. The seconds in the totals are those of the work kept: time lost between a
checkpoint and a kill is not counted.

SIGTERM or SIGUSR1 during training asks for a clean stop: at the end of the current training
interval (seconds at the paper's settings) the run checkpoints, says ``interrupted`` on stdout and
exits with `EXIT_INTERRUPTED`, so that a job stopped by a scheduler (a Slurm time limit or
preemption, `lierl run`'s Ctrl-C) continues where it stopped. A second signal, or one during the
final evaluation, is not waited for.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import signal
import sys
import time
from pathlib import Path

import numpy as np

from lierl_worker import checkpoint, policy, protocol, provenance
from lierl_worker.contract import (
    DIAGNOSTICS, EVAL_COLUMNS, EXIT_INTERRUPTED, METRICS_SCHEMA_VERSION, SUMMARY_COLUMNS, TRAIN_COLUMNS,
)
from lierl_worker.job import TASKS, Job, JobError

# The files' columns and the exit codes are the contract's (src/contract.rs, via job_schema.json).
# train.csv: one row per training call, the update's diagnostics (algorithm.DIAGNOSTICS), means over
# its gradient steps; written as the run goes, cut back to the checkpoint's rows on a resume.


class StopRequest:
    """SIGTERM/SIGUSR1 → stop at the next training interval; a second signal stops at once."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._previous = {}

    def install(self) -> None:
        for sig in (signal.SIGTERM, signal.SIGUSR1):
            self._previous[sig] = signal.signal(sig, self._handle)

    def uninstall(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum, frame) -> None:
        if self.signal is not None:
            raise SystemExit(128 + signum)
        self.signal = signum


class Interrupted(Exception):
    """Raised out of the learn loop after the stop checkpoint."""


def _write_atomic(path: Path, text: str) -> None:
    """Write through a fresh, exclusively created temporary beside `path` (never a symlink's
    target), renamed over it; the temporary is removed if anything fails."""
    import tempfile

    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp's 0600 would hide the results from the rest of a lab
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _eval_csv(rows: list[dict]) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(EVAL_COLUMNS)
    for row in rows:
        writer.writerow([row[c] for c in EVAL_COLUMNS])
    return out.getvalue()


def _pin_threads() -> int:
    """Torch threads = cores in the CPU mask this process was started with."""
    import torch

    cores = len(os.sched_getaffinity(0))
    torch.set_num_threads(cores)
    return cores


M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)


def keep_freed_memory() -> bool:
    """Have glibc keep freed memory in the process instead of giving it back to the kernel.

    A gradient update at the paper's batch (4,096 × 256 floats = 4 MB per activation) frees and
    reallocates dozens of such buffers; with glibc's defaults the heap top is trimmed or the buffers
    are mmapped, so each update page-faults ~3,000 fresh zeroed pages (measured: 3,171 per update, 0
    with this). Raises the trim threshold to 1 GiB and fixes the mmap threshold at 32 MiB (glibc's
    maximum for its dynamic threshold). Returns whether the allocator took the settings (False off
    glibc, where nothing is changed).
    """
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    if platform.system() != "Linux" or not name:
        return False
    try:
        libc = ctypes.CDLL(name)
        return bool(libc.mallopt(M_TRIM_THRESHOLD, 1 << 30)) and bool(libc.mallopt(M_MMAP_THRESHOLD, 32 << 20))
    except (OSError, AttributeError):
        return False


def _package_versions() -> dict[str, str]:
    """The installed versions of what produced the result (provenance)."""
    from importlib import metadata

    versions = {"lierl-worker": __import__("lierl_worker").__version__}
    for name in ("lierl-orientation", "stable-baselines3", "gymnasium", "gymnasium-robotics", "mujoco", "torch", "numpy"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


TENSORBOARD_DIR = "tensorboard"


def tensorboard_logger(job: Job):
    """SB3's logger writing TensorBoard event files into DIR/tensorboard/ (train.csv's diagnostics per
    training call, each evaluation's metrics), where `lierl run --tensorboard` asked for them
    (LIERL_TENSORBOARD=1); None otherwise. Its package is opt-in: `make tensorboard`."""
    if os.environ.get("LIERL_TENSORBOARD") != "1":
        return None
    try:
        import tensorboard  # noqa: F401  (SB3's TensorBoard output needs it)
    except ImportError:
        raise JobError("lierl run --tensorboard: the tensorboard package is not installed in this environment; run "
                       "`make tensorboard` (python_workers/requirements-tensorboard.lock) or leave --tensorboard out") from None
    from stable_baselines3.common.logger import configure

    return configure(str(job.dir / TENSORBOARD_DIR), ["tensorboard"])


def make_vec_env_factory(job: Job):
    if job.task == "direct":
        from lierl_worker.envs.direct import DirectOrientationVecEnv as VecEnvClass
    elif job.task == "arm":
        from lierl_worker.envs.arm import ArmOrientationVecEnv as VecEnvClass
    elif job.task == "pickplace":
        from lierl_worker.envs.pickplace import PickPlaceVecEnv as VecEnvClass
    else:
        raise JobError(f"task: unknown task {job.task!r} (known: {', '.join(TASKS)})")

    def make(n: int):
        return VecEnvClass(
            n,
            state_repr=job.state_repr,
            action_repr=job.action_repr,
            max_angle=job.env.max_angle,
            success_threshold=job.env.success_threshold,
            episode_steps=job.env.episode_steps,
            tangent_scale=job.env.tangent_scale,
            # Only where they differ from the study's: the MuJoCo tasks take no sign convention.
            **({"action_mode": job.env.action_mode} if job.env.action_mode != "rel" else {}),
            **({"quat_sign": job.env.quat_sign} if job.env.quat_sign != "continuous" else {}),
        )

    return make


def _fused_adam(alg) -> bool:
    from lierl_worker import fused

    return alg.update_precision == "bfloat16" and fused.available(__import__("torch").device(alg.device))


def build_model(job: Job, env):
    """The job's DDPG/TD3 + HER model on `env`, configured as the job says (exploration, update knobs,
    task C's expert); untrained. `run` trains it; the worker benchmark times its updates."""
    from lierl_worker.algorithm import ALGORITHM_CLASSES, PaperHerReplayBuffer
    from lierl_worker.heads import HeadPolicy

    alg = job.algorithm
    model = ALGORITHM_CLASSES[alg.name](
        HeadPolicy,
        env,
        learning_rate=alg.learning_rate,
        buffer_size=alg.buffer_size,
        learning_starts=alg.learning_starts,
        batch_size=alg.batch_size,
        tau=alg.tau,
        gamma=alg.gamma,
        train_freq=(alg.train_freq // alg.n_envs, "step"),
        gradient_steps=alg.gradient_steps,
        replay_buffer_class=PaperHerReplayBuffer,
        replay_buffer_kwargs={
            "n_sampled_goal": alg.her_n_sampled_goal, "goal_selection_strategy": "future",
            "future_start": alg.her_future_start,
        },
        policy_kwargs={
            "net_arch": list(alg.net_arch), "action_repr": job.action_repr, "actor_head": alg.actor_head,
            "quat_plus_head": alg.quat_plus_head,
            "network_inputs": alg.network_inputs,
            # Task C's action is translation (3) ‖ rotation ‖ gripper (1): the head acts on the rotation.
            "rotation_offset": 3 if job.task == "pickplace" else 0,
            # bfloat16 updates on CPU: torch's fused Adam (one kernel per parameter set); float32 keeps
            # SB3's default Adam, whose numbers the committed float32 jobs hold.
            **({"optimizer_kwargs": {"fused": True}} if _fused_adam(alg) else {}),
        },
        seed=job.seed,
        device=alg.device,
        verbose=0,
    )
    model.configure_paper(
        sigma=alg.noise_sigma, uniform_prob=alg.noise_uniform_prob, seed=job.seed,
        td_target_clamp=alg.td_target_clamp, grad_clip_norm=alg.grad_clip_norm,
        target_update=alg.target_update, update_precision=alg.update_precision,
        matmul_library=alg.matmul_library, minibatches=alg.minibatches, noise_space=alg.noise_space, warmup_actions=alg.warmup_actions,
    )
    if alg.expert_fraction > 0:
        from lierl_worker.envs.pickplace import PickPlaceExpert

        model.configure_expert(PickPlaceExpert(env.core), alg.expert_fraction)
    return model


def _segments_before(progress: dict) -> list[dict]:
    """The parts of the run a checkpoint's progress records; a checkpoint from before the record knows
    only where they began (CPU unknown: None)."""
    if progress.get("segments"):
        return list(progress["segments"])
    starts = [0, *progress["resumed_from"]]
    return [{"from_env_steps": s, "cpu_model": None, "cpu_flags": None} for s in starts]


def _warn_of_another_cpu(segments: list[dict], job: Job) -> None:
    """Say so when this part of the run is on another kind of CPU than the part before it."""
    (before, now) = segments[-2:]
    if before["cpu_flags"] is None:
        return
    # Kernels are compared where both parts recorded theirs (segments before the record have none).
    same_kernels = "cpu_kernels" not in before or before["cpu_kernels"] == now["cpu_kernels"]
    if (before["cpu_model"], before["cpu_flags"]) == (now["cpu_model"], now["cpu_flags"]) and same_kernels:
        return

    def kind(s: dict) -> str:
        held = {k: v for k, v in s.get("cpu_kernels", {}).items() if k not in ("torch", "openblas")}
        kernels = f"; kernels held to {', '.join(f'{k}={v}' for k, v in held.items())}" if held else ""
        return f"{s['cpu_model']} ({', '.join(s['cpu_flags']) or 'no AVX2'}{kernels})"

    message = (f"resumes at {now['from_env_steps']:,} env steps on {kind(now)}, its checkpoint was made on "
               f"{kind(before)}: float32 kernels round differently on another kind of CPU, so the finished run is "
               f"neither CPU's run of it to the last digit (result.json's segments records each part's CPU). To keep "
               f"it one CPU's run, delete {checkpoint.directory(job.dir)} and run it again from the start.")
    print(f"lierl-worker: warning: job {job.job_id} {message}", file=sys.stderr, flush=True)
    protocol.emit("warning", job.job_id, message=message)


def run(job: Job) -> dict:
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from lierl_worker.evaluation import evaluate

    process_start = time.perf_counter()
    process_cpu_start = time.process_time()  # this process's CPU seconds, every thread
    # The rules between fields (multiples of n_envs, learning_starts against the first episode) were
    # checked when the job file was read (job.py `parse`, as lierl's grid checks them).
    make_env = make_vec_env_factory(job)
    code = provenance.code()
    for problem in code["mismatch"]:
        print(f"lierl-worker: provenance: {problem}", file=sys.stderr, flush=True)
    if job.settings_id is not None and job.settings_id != job.job_id:
        # Run as asked (a shortened copy of a committed job is a fair check), but said: lierl would
        # refuse this job file as a result of job_id's settings.
        print(f"lierl-worker: warning: the job file's settings hash to {job.settings_id}, not to its job_id "
              f"{job.job_id}: it was edited after lierl wrote it, so its results are not those of job "
              f"{job.job_id} (lierl will not count them as that job's)", file=sys.stderr, flush=True)
    threads = _pin_threads()
    keep_freed_memory()
    torch.manual_seed(job.seed)
    load_start = time.perf_counter()
    saved = checkpoint.find(job)
    load_seconds = time.perf_counter() - load_start
    protocol.emit(
        "start", job.job_id, total_steps=job.total_steps, torch_threads=threads,
        cpu_affinity=sorted(os.sched_getaffinity(0)), resumed_from=saved["env_steps"] if saved else 0,
    )

    env = make_env(job.algorithm.n_envs)
    env.seed(job.seed)
    alg = job.algorithm
    model = build_model(job, env)

    # What this run carries over from a checkpoint: its evaluation rows and seconds, and its resumes.
    rows: list[dict] = []
    # eval_in_rollout: the part of eval spent inside collect_rollouts (schema-1 timing), not rollout time.
    seconds = {"eval": 0.0, "eval_in_rollout": 0.0, "checkpoint": 0.0, "wall": 0.0, "cpu": 0.0}
    resumed_from: list[int] = []
    # The CPU of each part of the run (a sweep's job may be stopped on one machine and resumed on
    # another): float32 kernels round differently on another kind of CPU, so only a run whose parts all
    # ran on one kind re-runs there to its numbers to the last digit.
    here = provenance.here(job.algorithm.matmul_library == "openblas")
    segments = [{"from_env_steps": 0, **here}]
    eval_path = job.dir / "eval.csv"
    if saved:
        restore_start = time.perf_counter()
        progress = checkpoint.restore(saved, model, env)
        rows, seconds = progress["rows"], progress["seconds"]
        seconds.setdefault("eval_in_rollout", seconds["eval"])  # older checkpoints: every evaluation was in a rollout
        seconds.setdefault("cpu", None)  # older checkpoints: the CPU seconds before it are unknown
        for row in rows:
            row.setdefault("updates", "")  # rows of a checkpoint from before the column: unknown
        resumed_from = [*progress["resumed_from"], saved["env_steps"]]
        segments = [*_segments_before(progress), {"from_env_steps": saved["env_steps"], **here}]
        _warn_of_another_cpu(segments, job)
        # Rows past the checkpoint (and a line torn by the kill) go; they are evaluated again.
        _write_atomic(eval_path, _eval_csv(rows))
        seconds["checkpoint"] += load_seconds + time.perf_counter() - restore_start
        eval_file = eval_path.open("a", newline="")
    else:
        eval_file = eval_path.open("w", newline="")
        eval_file.write(_eval_csv([]))
    writer = csv.writer(eval_file)
    carried_wall, carried_cpu = seconds["wall"], seconds["cpu"]
    # train.csv as far as the run has come (the checkpoint's rows on a resume), then a row per call.
    train_table = io.StringIO()
    csv.writer(train_table).writerows([TRAIN_COLUMNS, *([job.job_id, *(r[c] for c in TRAIN_COLUMNS[1:])] for r in model.train_rows)])
    _write_atomic(job.dir / "train.csv", train_table.getvalue())
    train_file = (job.dir / "train.csv").open("a", newline="")
    train_writer = csv.writer(train_file)
    train_written = len(model.train_rows)

    board = tensorboard_logger(job)

    def write_train_rows() -> None:
        nonlocal train_written
        for r in model.train_rows[train_written:]:
            train_writer.writerow([job.job_id, *(r[c] for c in TRAIN_COLUMNS[1:])])
            if board is not None:
                for key in DIAGNOSTICS:
                    if r[key] != "":
                        board.record(f"train/{key}", r[key])
                board.dump(step=r["env_steps"])
        train_written = len(model.train_rows)
        train_file.flush()

    def wall_seconds() -> float:
        return carried_wall + time.perf_counter() - process_start

    def cpu_seconds() -> float | None:
        """The CPU seconds the run's processes used (all threads), over the same span as wall_seconds:
        against wall seconds × threads, the share of its cores the run had (below 1: other work)."""
        return None if carried_cpu is None else carried_cpu + time.process_time() - process_cpu_start

    def run_evaluation(env_steps: int, in_rollout: bool) -> None:
        start = time.perf_counter()
        result = evaluate(
            model, make_env, job.eval.episodes, job.env.episode_steps,
            seed=policy.evaluation_seed(job.seed, env_steps), n_envs=alg.n_envs,
        )
        spent = time.perf_counter() - start
        seconds["eval"] += spent
        if in_rollout:
            seconds["eval_in_rollout"] += spent
        row = {
            "job_id": job.job_id, "task": job.task, "state_repr": job.state_repr,
            "action_repr": job.action_repr, "seed": job.seed, "env_steps": env_steps,
            "updates": model._n_updates,
            "success_rate": result.success_rate, "mean_reward": result.mean_reward,
            "mean_final_angle": result.mean_final_angle,
            "wall_seconds": round(wall_seconds(), 3),
        }
        rows.append(row)
        writer.writerow([row[c] for c in EVAL_COLUMNS])
        eval_file.flush()
        if board is not None:
            for key in ("success_rate", "mean_reward", "mean_final_angle"):
                board.record(f"eval/{key}", row[key])
            board.dump(step=env_steps)
        protocol.emit(
            "eval", job.job_id, env_steps=env_steps, updates=model._n_updates, success_rate=result.success_rate,
            mean_reward=result.mean_reward, mean_final_angle=result.mean_final_angle,
        )

    # When the policy is evaluated (SPEC §5): with eval.after_training (the authors'), the evaluation
    # at env step k is of the policy after every training call due at or before k: one at the end of a
    # training interval runs after that interval's training call (in `after_interval`), one inside an
    # interval during its rollout. Schema 1 evaluated inside the rollout, before the training call.
    def due_after_training(steps: int) -> bool:
        return job.eval.after_training and steps % alg.train_freq == 0

    class Schedule(BaseCallback):
        def _on_step(self) -> bool:
            steps = self.model.num_timesteps
            if steps % alg.train_freq == 0:
                protocol.emit("progress", job.job_id, env_steps=steps, total_steps=job.total_steps)
            if steps % job.eval.every == 0 and not due_after_training(steps):
                run_evaluation(steps, in_rollout=True)
            return True

    every = job.checkpoint.every
    next_checkpoint = (model.num_timesteps // every + 1) * every if every else None
    stop = StopRequest()

    def after_interval() -> None:
        write_train_rows()
        steps = model.num_timesteps
        if steps % job.eval.every == 0 and due_after_training(steps):
            run_evaluation(steps, in_rollout=False)
        if stop.signal is not None and steps < job.total_steps:
            if every:
                save_checkpoint(steps)
            protocol.emit("interrupted", job.job_id, env_steps=steps, signal=signal.Signals(stop.signal).name,
                          checkpointed=bool(every))
            raise Interrupted
        # No checkpoint after the run's last interval: what is left (final evaluation, totals) is quicker to redo.
        if next_checkpoint is None or steps < next_checkpoint or steps >= job.total_steps:
            return
        save_checkpoint(steps)

    def save_checkpoint(steps: int) -> None:
        nonlocal next_checkpoint
        start = time.perf_counter()
        seconds["wall"], seconds["cpu"] = wall_seconds(), cpu_seconds()
        checkpoint.save(job, model, env, {"rows": rows, "seconds": seconds, "resumed_from": resumed_from, "segments": segments})
        spent = time.perf_counter() - start
        seconds["checkpoint"] += spent
        next_checkpoint = (steps // every + 1) * every
        protocol.emit("checkpoint", job.job_id, env_steps=steps, seconds=round(spent, 4))

    if job.eval.at_start and not saved:
        run_evaluation(0, in_rollout=False)  # the untrained policy, before any env step
    stop.install()
    try:
        model.learn_in_intervals(job.total_steps, Schedule(), after_interval, resumed=saved is not None)
    except Interrupted:
        eval_file.close()
        train_file.close()
        if board is not None:
            board.close()
        raise SystemExit(EXIT_INTERRUPTED) from None
    finally:
        stop.uninstall()
    # Rollout = env interaction, action selection and HER storage: collect_rollouts minus the evaluations in it.
    rollout_seconds = model.collect_seconds - seconds["eval_in_rollout"]
    if not rows or rows[-1]["env_steps"] != model.num_timesteps:
        run_evaluation(model.num_timesteps, in_rollout=False)  # the final policy, after the last training call
    eval_file.close()
    train_file.close()
    if board is not None:
        board.close()
    # The trained policy is kept (policy/final.pt), and the last checkpoint's before it is discarded.
    policy.save(job, model.policy.state_dict(), model.num_timesteps, policy.FINAL)
    policy.keep_checkpoints_policy(job, checkpoint.directory(job.dir))

    final = rows[-1]
    summary = {
        "schema_version": METRICS_SCHEMA_VERSION, "job_id": job.job_id, "sweep": job.sweep,
        "task": job.task, "state_repr": job.state_repr, "action_repr": job.action_repr,
        "seed": job.seed, "total_steps": model.num_timesteps, "evaluations": len(rows),
        "final_success_rate": final["success_rate"], "final_mean_reward": final["mean_reward"],
        "final_mean_final_angle": final["mean_final_angle"],
        "train_seconds": round(model.train_seconds, 4),
        "rollout_seconds": round(rollout_seconds, 4),
        "eval_seconds": round(seconds["eval"], 4),
        "checkpoint_seconds": round(seconds["checkpoint"], 4),
        "wall_seconds": round(wall_seconds(), 4),
        "torch_threads": threads,
    }
    with (job.dir / "summary.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(SUMMARY_COLUMNS)
        w.writerow([summary[c] for c in SUMMARY_COLUMNS])
    result = {
        **summary,
        "resumed_from": resumed_from,  # env steps of each checkpoint this run was continued from
        "cpu_seconds": None if (cpu := cpu_seconds()) is None else round(cpu, 4),  # over wall_seconds' span
        "segments": segments,  # each part of the run: the env steps it began at and the CPU it ran on
        "machine": {
            "hostname": platform.node(), "processor": platform.processor() or platform.machine(),
            "cpu_affinity": sorted(os.sched_getaffinity(0)), "python": platform.python_version(),
            "torch": torch.__version__, "numpy": np.__version__, **here,
        },
        "packages": _package_versions(),
        "code": code,
    }
    _write_atomic(job.dir / "result.json", json.dumps(result, indent=2) + "\n")
    _write_atomic(job.dir / "DONE", job.job_id + "\n")  # the completion marker, always last
    checkpoint.discard(job.dir)  # no longer needed (the replay buffer in it can be large)
    protocol.emit("done", job.job_id, wall_seconds=summary["wall_seconds"], **{
        k: summary[k] for k in (
            "final_success_rate", "final_mean_reward", "train_seconds", "rollout_seconds", "checkpoint_seconds",
        )
    })
    return summary
