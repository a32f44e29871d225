"""Checkpoints: a killed training run resumes from its last checkpoint and ends exactly as if never stopped.

A checkpoint is taken between two training intervals (after a training call, before the next rollout),
the one point of SB3's learn loop with no half-done step. It holds everything the rest of the run
depends on: the networks and their Adam states, the HER replay buffer (with its episode bookkeeping, so
unfinished episodes go on), the counters, the last observation, the training envs' state (orientations
or, for task B, every copy's MuJoCo integration state; goals, step counts and generator), every random
generator in play (exploration, numpy's global one that HER samples with, torch's, Python's), the
evaluation rows so far and the seconds spent. Restored into a freshly built model, the run continues
bit for bit (on CPU, with the same torch thread count).

Layout: ``DIR/checkpoint/step-<env steps>/`` holding ``state.pt`` and ``replay_buffer.pkl``. Each is
written as ``step-<n>.tmp/``, flushed to disk, renamed (atomic), and only then are older ones removed,
so a kill at any instant leaves the previous complete checkpoint or the new one, never a torn one.
``state.pt`` records the replay buffer file's size and SHA-256, so a buffer damaged or swapped after
the fact (a disk fault, a copy cut short, a hand) is found before anything is restored from it, and the
run starts over instead of failing on every retry.
"""

from __future__ import annotations

import hashlib
import os
import random
import re
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

CHECKPOINT_DIR = "checkpoint"
STATE_FILE = "state.pt"
BUFFER_FILE = "replay_buffer.pkl"
FORMAT_VERSION = 2  # 2: task A's env generator is the wheel's (was numpy's); older ones start over
_COMPLETE = re.compile(r"step-(\d+)")

# The model's counters and bookkeeping that SB3's learn loop and the paper's updates read.
_MODEL_ATTRIBUTES = (
    "num_timesteps", "_episode_num", "_n_updates", "_current_progress_remaining",
    "_last_obs", "_last_episode_starts", "train_seconds", "collect_seconds", "expert_envs", "train_rows",
)


def directory(job_dir: Path) -> Path:
    return job_dir / CHECKPOINT_DIR


def discard(job_dir: Path) -> None:
    """Remove every checkpoint of the job (after DONE, or when it belongs to another job)."""
    shutil.rmtree(directory(job_dir), ignore_errors=True)


def _complete(base: Path) -> list[tuple[int, Path]]:
    """The complete checkpoints, newest first."""
    found = []
    for entry in base.iterdir():
        match = _COMPLETE.fullmatch(entry.name)
        if match and entry.is_dir():
            found.append((int(match.group(1)), entry))
    return sorted(found, reverse=True)


def _digest(path: Path) -> tuple[int, str]:
    """A file's size and SHA-256 (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return path.stat().st_size, h.hexdigest()


def _warn(message: str) -> None:
    print(f"lierl-worker: {message}", file=sys.stderr, flush=True)


def find(job) -> dict[str, Any] | None:
    """The job's newest complete checkpoint, loaded (its folder under ``"path"``), or None.

    Unfinished ``.tmp`` folders are removed. A checkpoint of another job id, of another format or
    that cannot be read is removed with a warning and the run starts over: starting over is always
    correct, continuing someone else's state never is.
    """
    base = directory(job.dir)
    if not base.is_dir():
        return None
    for entry in base.iterdir():
        if entry.name.endswith(".tmp"):
            shutil.rmtree(entry, ignore_errors=True)
    candidates = _complete(base)
    if not candidates:
        return None
    _, path = candidates[0]
    try:
        # Our own file, next to the results it continues; it holds numpy arrays, hence not weights_only.
        state = torch.load(path / STATE_FILE, map_location="cpu", weights_only=False)
    except Exception as err:  # noqa: BLE001 (any unreadable checkpoint means: start over)
        _warn(f"cannot read checkpoint {path} ({err}); starting over")
        discard(job.dir)
        return None
    if state.get("format") != FORMAT_VERSION or state.get("job_id") != job.job_id:
        _warn(
            f"checkpoint {path} belongs to job {state.get('job_id')!r} (format {state.get('format')!r}), "
            f"not to {job.job_id!r}; removing it and starting over"
        )
        discard(job.dir)
        return None
    recorded = state.get("buffer")  # absent in checkpoints written before the check: trusted as before
    if recorded is not None:
        buffer = path / BUFFER_FILE
        found = _digest(buffer) if buffer.is_file() else None
        if found != (recorded["bytes"], recorded["sha256"]):
            what = "is missing" if found is None else f"has {found[0]} bytes and another SHA-256 than the {recorded['bytes']} it was written with"
            _warn(f"checkpoint {path}: its replay buffer {BUFFER_FILE} {what}; removing the checkpoint and starting over")
            discard(job.dir)
            return None
    state["path"] = path
    return state


def env_state(env) -> dict[str, Any]:
    """The training VecEnv's dynamic state: its own ``get_state()`` where it has one (task B's physics),
    else read from its batched core (task A's `DirectOrientationCore`)."""
    if hasattr(env, "get_state"):
        return env.get_state()
    core = env.core
    return {
        "state": core.state, "goal": core.goal, "t": core.t,  # the core hands out copies
        "rng": core.rng_state,  # the wheel's generator: ((4 xoshiro256++ words), spare normal)
    }


def set_env_state(env, saved: dict[str, Any]) -> None:
    if hasattr(env, "set_state"):
        env.set_state(saved)
        return
    core = env.core
    if saved["state"].shape != core.state.shape:
        raise ValueError(f"checkpoint has {saved['state'].shape[0]} envs, the job {core.state.shape[0]}")
    core.state = saved["state"]  # copied in, bit for bit
    core.goal = saved["goal"]
    core.t = saved["t"]
    core.rng_state = saved["rng"]


def _rng_states(model) -> dict[str, Any]:
    return {
        "exploration": model.exploration_rng.bit_generator.state,
        "numpy_global": np.random.get_state(),  # HER's goal and transition sampling
        "torch": torch.get_rng_state(),  # TD3's target smoothing noise
        "torch_cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else None,
        "python": random.getstate(),
    }


def _set_rng_states(model, saved: dict[str, Any]) -> None:
    model.exploration_rng.bit_generator.state = saved["exploration"]
    np.random.set_state(saved["numpy_global"])
    torch.set_rng_state(saved["torch"])
    if saved["torch_cuda"] is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(saved["torch_cuda"])
    random.setstate(saved["python"])


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def save(job, model, env, progress: dict[str, Any]) -> Path:
    """Write a checkpoint of the run at ``model.num_timesteps``; `progress` is train.py's own state."""
    base = directory(job.dir)
    base.mkdir(exist_ok=True)
    steps = model.num_timesteps
    final, tmp = base / f"step-{steps}", base / f"step-{steps}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    with open(tmp / BUFFER_FILE, "wb") as f:
        model.save_replay_buffer(f)
        f.flush()
        os.fsync(f.fileno())
    size, sha256 = _digest(tmp / BUFFER_FILE)
    state = {
        "format": FORMAT_VERSION,
        "job_id": job.job_id,
        "env_steps": steps,
        "parameters": model.get_parameters(),  # policy (actor, critic, targets) and both Adam states
        "model": {name: getattr(model, name) for name in _MODEL_ATTRIBUTES},
        "env": env_state(env),
        "rng": _rng_states(model),
        "progress": progress,
        "buffer": {"bytes": size, "sha256": sha256},
    }
    with open(tmp / STATE_FILE, "wb") as f:
        torch.save(state, f)
        f.flush()
        os.fsync(f.fileno())
    _fsync_dir(tmp)
    if final.exists():  # only if a run was resumed from this very step and got here again
        shutil.rmtree(final)
    os.rename(tmp, final)
    _fsync_dir(base)
    for _, older in _complete(base):
        if older != final:
            shutil.rmtree(older, ignore_errors=True)
    return final


def restore(state: dict[str, Any], model, env) -> dict[str, Any]:
    """Put a loaded checkpoint back into a freshly built model and env; return train.py's progress."""
    model.set_parameters(state["parameters"], exact_match=True, device=model.device)
    # HER needs the env for reward relabelling; the last episodes are unfinished and go on.
    model.load_replay_buffer(state["path"] / BUFFER_FILE, truncate_last_traj=False)
    for name, value in state["model"].items():  # a checkpoint from before `train_rows`: none kept
        setattr(model, name, value)
    set_env_state(env, state["env"])
    _set_rng_states(model, state["rng"])  # last: nothing may draw after this
    return state["progress"]

