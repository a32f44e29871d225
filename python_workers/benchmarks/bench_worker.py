"""Benchmark: a task-A run (tangent/tangent) through the lierl worker, in float32 (torch's products and,
``matmul_library = "openblas"``, OpenBLAS's) and in bfloat16, against a plain SB3 baseline
with the same hyperparameters (SB3 DDPG + HerReplayBuffer + a numpy/scipy gymnasium env in a
DummyVecEnv, no wheel), side by side in one run, each as its own process pinned like lierl pins a
worker. Also: how much of the worker's run is outside the gradient updates, and the GFLOP/s of the
updates against this machine's measured float32 matmul rate. Writes results/worker.md, or with
LIERL_BENCH_WORKER_CORES=1 every run on one core (lierl's default packing) results/worker-1core.md.

The budget defaults to the paper's 200,000 env steps (about 5 minutes per run on 2 cores);
LIERL_BENCH_WORKER_STEPS makes it shorter for a quick look (the table says which budget ran).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_common import kind, side_by_side, write_table

OUT = Path(__file__).parent / "results" / "worker.md"
STEPS = int(os.environ.get("LIERL_BENCH_WORKER_STEPS", "200000"))
CORES = int(os.environ.get("LIERL_BENCH_WORKER_CORES", "2"))
if CORES not in (1, 2):
    raise SystemExit(f"LIERL_BENCH_WORKER_CORES={CORES}: 1 or 2 (the cores every run is pinned to)")
OUT = OUT if CORES == 2 else OUT.with_name("worker-1core.md")
HIDDEN = [256, 256, 256]
BATCH = 4096
GRADIENT_STEPS_PER_1600 = 40
SLICE_SECONDS = 5.0  # the runs take turns on the cores (`side_by_side`)


def paper_job(steps: int) -> dict:
    return {
        "schema_version": 2, "job_id": "bench000000000000", "sweep": "bench", "task": "direct",
        "state_repr": "tangent", "action_repr": "tangent", "seed": 0, "total_steps": steps,
        "algorithm": {
            "name": "ddpg", "n_envs": 32, "train_freq": 1600, "gradient_steps": GRADIENT_STEPS_PER_1600,
            "learning_starts": 0, "batch_size": BATCH, "learning_rate": 1e-3, "tau": 0.05, "gamma": 0.98,
            "net_arch": HIDDEN, "buffer_size": steps, "her_n_sampled_goal": 4, "noise_sigma": 0.2,
            "noise_uniform_prob": 0.3, "td_target_clamp": True, "grad_clip_norm": 5.0,
            "target_update": "per_train_call", "actor_head": "manifold", "update_precision": "float32",
            "expert_fraction": 0.0, "network_inputs": "observation_goal", "minibatches": "independent",
            "noise_space": "env", "warmup_actions": "policy", "her_future_start": "current", "device": "cpu",
        },
        "env": {"max_angle": 0.1 * math.pi, "success_threshold": 0.1, "episode_steps": 50,
                "tangent_scale": math.pi / math.sqrt(3)},
        "eval": {"every": 6400, "episodes": 160, "at_start": True, "after_training": True},
        "checkpoint": {"every": 32000},
    }


def warm_paper_model(precision: str, fused: bool = True):
    """The worker's model for `paper_job` with this update precision, after 6,400 env steps of learning
    (a buffer to sample from, four training calls) and 5 more updates: ready to time updates on.
    ``fused=False`` takes bfloat16 through autocast around SB3's modules (before the fused trunks)."""
    from pathlib import Path

    from lierl_worker.job import parse
    from lierl_worker.train import build_model, keep_freed_memory, make_vec_env_factory

    keep_freed_memory()  # as the worker's process does: no fresh zeroed pages in every update
    raw = paper_job(200_000)
    raw["algorithm"]["update_precision"] = precision
    job = parse(raw, Path("/tmp/bench-paper-job.json"))
    env = make_vec_env_factory(job)(32)
    env.seed(0)
    model = build_model(job, env)
    if not fused:
        model._fused_trunks = []
    model.learn(6400)
    model.train(gradient_steps=5, batch_size=BATCH)
    return model


BASELINE = r'''
import json, math, sys, time
import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from scipy.spatial.transform import Rotation as R
from stable_baselines3 import DDPG, HerReplayBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv

torch.set_num_threads(len(__import__("os").sched_getaffinity(0)))
steps = int(sys.argv[1])
SCALE, LIMIT, THRESH = math.sqrt(3) / math.pi, 0.1 * math.pi, 0.1

class Direct(gym.Env):
    """Task A in numpy/scipy: tangent observations, tangent actions, geodesic truncation."""
    def __init__(self):
        box = spaces.Box(-math.sqrt(3), math.sqrt(3), (3,), np.float32)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1, 1, (3,), np.float32)
    def _obs(self):
        s = (self.s.as_rotvec() * SCALE).astype(np.float32)
        return {"observation": s, "achieved_goal": s.copy(), "desired_goal": (self.g.as_rotvec() * SCALE).astype(np.float32)}
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s, self.g, self.t = R.random(random_state=self.np_random), R.random(random_state=self.np_random), 0
        return self._obs(), {}
    def step(self, a):
        delta = R.from_rotvec(np.asarray(a, np.float64) * (math.pi / math.sqrt(3))).as_rotvec()
        angle = np.linalg.norm(delta)
        if angle > LIMIT:
            delta *= LIMIT / angle
        self.s = self.s * R.from_rotvec(delta)
        self.t += 1
        r = 0.0 if (self.s.inv() * self.g).magnitude() <= THRESH else -1.0
        return self._obs(), r, False, self.t >= 50, {"is_success": r == 0.0}
    def compute_reward(self, achieved, desired, info):
        a, d = R.from_rotvec(np.asarray(achieved).reshape(-1, 3) / SCALE), R.from_rotvec(np.asarray(desired).reshape(-1, 3) / SCALE)
        return np.where((a.inv() * d).magnitude() <= THRESH, 0.0, -1.0).astype(np.float32)

env = DummyVecEnv([Direct for _ in range(32)])
model = DDPG("MultiInputPolicy", env, learning_rate=1e-3, buffer_size=steps, learning_starts=0, batch_size=4096,
             tau=0.05, gamma=0.98, train_freq=(50, "step"), gradient_steps=40, replay_buffer_class=HerReplayBuffer,
             replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
             action_noise=NormalActionNoise(np.zeros(3), 0.2 * np.ones(3)), policy_kwargs={"net_arch": [256, 256, 256]},
             seed=0, device="cpu", verbose=0)
model.set_logger(Logger(None, []))
train_seconds = 0.0
original = model.train
def timed(*args, **kwargs):
    global train_seconds
    t = time.perf_counter(); original(*args, **kwargs); train_seconds += time.perf_counter() - t
model.train = timed
start = time.perf_counter()
model.learn(total_timesteps=steps)
print(json.dumps({"wall_seconds": time.perf_counter() - start, "train_seconds": train_seconds}))
'''


UPDATES_AB = r'''
import json, statistics, sys, time
from pathlib import Path
import torch
from stable_baselines3 import TD3
from lierl_worker import job as job_module, train
job = job_module.parse(json.loads(sys.argv[1]), Path("unused/job.json"))
rounds, steps, batch = int(sys.argv[2]), job.algorithm.gradient_steps, job.algorithm.batch_size
train._pin_threads()
train.keep_freed_memory()
env = train.make_vec_env_factory(job)(job.algorithm.n_envs)
env.seed(job.seed)
model = train.build_model(job, env)
model.learning_starts = 10**9  # 32,000 env steps into the replay buffer, no updates
model.learn(32_000)
model.learning_starts = 0
from lierl_worker import openblas
trunks = openblas.fuse([model.actor, model.actor_target, model.critic, model.critic_target])  # used in openblas() only
model._fused_trunks = []
relus = [m for m in model.policy.modules() if isinstance(m, torch.nn.ReLU)]
def sb3():  # SB3's own TD3/DDPG update on the same model: its ReLUs, no frozen critic, per-step target update
    for m in relus:
        m.inplace = False
    TD3.train(model, steps, batch)
def worker():
    for m in relus:
        m.inplace = True
    model.train(steps, batch)
def worker_openblas():  # the worker's update with matmul_library = "openblas"
    model._fused_trunks = trunks
    try:
        model.train(steps, batch)
    finally:
        model._fused_trunks = []
a, b = torch.randn(batch, 256), torch.randn(256, 256)
def matmul():  # the rate of the networks' largest product, between the rounds: the same minutes of the machine
    start = time.perf_counter()
    for _ in range(50):
        a @ b
    return 2 * batch * 256 * 256 * 50 / (time.perf_counter() - start) / 1e9
times = {"sb3": [], "worker": [], "worker_openblas": [], "matmul_gflops": []}
for _ in range(rounds):
    for name, update in (("sb3", sb3), ("worker", worker), ("worker_openblas", worker_openblas)):
        start = time.perf_counter()
        update()
        times[name].append((time.perf_counter() - start) / steps * 1000)
    times["matmul_gflops"].append(matmul())
print(json.dumps({name: statistics.median(ms) for name, ms in times.items()}))
'''
UPDATE_ROUNDS = 8


def cores() -> list[int]:
    return sorted(os.sched_getaffinity(0))[:CORES]


def pinned_env() -> dict:
    return {**os.environ, "OMP_NUM_THREADS": str(len(cores())), "MKL_NUM_THREADS": str(len(cores()))}


def pinned_command(cmd: list[str]) -> list[str]:
    return ["taskset", "-c", ",".join(map(str, cores())), *cmd]


def pinned(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(pinned_command(cmd), capture_output=True, text=True, env=pinned_env())


def matmul_gflops(dtype: str = "float32") -> float:
    import torch

    torch.set_num_threads(len(cores()))
    kind = getattr(torch, dtype)
    a, b = torch.randn(BATCH, 256, dtype=kind), torch.randn(256, 256, dtype=kind)
    for _ in range(10):
        a @ b
    n, start = 200, time.perf_counter()
    for _ in range(n):
        a @ b
    return 2 * BATCH * 256 * 256 * n / (time.perf_counter() - start) / 1e9


def update_flops() -> float:
    """FLOPs of one DDPG gradient step, in forward passes' worth per sample (a backward pass with weight
    gradients is 2): actor 4 (target 1, actor loss 1 + 2), critic 6 (target 1, critic loss 1 + 2, actor
    loss 1 + 1: frozen there, so input gradients only)."""
    def forward(sizes):
        return sum(2 * i * o for i, o in zip(sizes, sizes[1:]))
    actor = forward([6, *HIDDEN, 3])
    critic = forward([9, *HIDDEN, 1])
    return BATCH * (4 * actor + 6 * critic)


def worker_command(directory: Path, precision: str, library: str) -> list[str]:
    job = paper_job(STEPS)
    job["algorithm"].update(update_precision=precision, matmul_library=library)
    directory.mkdir()
    (directory / "job.json").write_text(json.dumps(job))
    return pinned_command([sys.executable, "-m", "lierl_worker", "run", "--job", str(directory / "job.json")])


def precisions() -> list[str]:
    """float32, and bfloat16 where this CPU's oneDNN multiplies bfloat16 matrices (the worker refuses it
    elsewhere)."""
    from lierl_worker import fused

    return ["float32", "bfloat16"] if fused.cpu_matmul() else ["float32"]


def configurations() -> dict[str, tuple[str, str]]:
    """The worker's configurations, by the table's name: (update precision, matmul library) — each
    precision with torch's products, and float32 with OpenBLAS's."""
    return {**{p: (p, "torch") for p in precisions()}, "float32, openblas": ("float32", "openblas")}


def main() -> int:
    tmp = Path(tempfile.mkdtemp(prefix="lierl-bench-worker-"))
    setups = configurations()
    names = list(setups)
    commands = [worker_command(tmp / "-".join(setup), *setup) for setup in setups.values()]
    commands.append(pinned_command([sys.executable, "-c", BASELINE, str(STEPS)]))
    runs = side_by_side(commands, pinned_env(), SLICE_SECONDS)
    for name, run in zip([*names, "baseline"], runs):
        if run["returncode"] != 0:
            raise SystemExit(f"the {name} run failed:\n{run['stderr'][-3000:]}")
    results = {}
    for precision, run in zip(names, runs):
        result = json.loads((tmp / "-".join(setups[precision]) / "result.json").read_text())
        # The run's own timers count its stopped turns too: its parts in proportion, on its active time.
        share = run["active_seconds"] / result["wall_seconds"]
        results[precision] = {**result, "wall_seconds": run["active_seconds"],
                              **{k: result.get(k, 0) * share for k in ("train_seconds", "rollout_seconds", "eval_seconds", "checkpoint_seconds")}}
    baseline_run = runs[-1]
    own = json.loads(baseline_run["stdout"].strip().splitlines()[-1])
    baseline = {"wall_seconds": baseline_run["active_seconds"],
                "train_seconds": own["train_seconds"] * baseline_run["active_seconds"] / own["wall_seconds"]}
    ab_proc = pinned([sys.executable, "-c", UPDATES_AB, json.dumps(paper_job(STEPS)), str(UPDATE_ROUNDS)])
    if ab_proc.returncode != 0:
        raise SystemExit(f"the interleaved update comparison failed:\n{ab_proc.stderr[-3000:]}")
    ab = json.loads(ab_proc.stdout.strip().splitlines()[-1])
    peak = {dtype: matmul_gflops(dtype) for dtype in precisions()}
    updates = STEPS // 1600 * GRADIENT_STEPS_PER_1600
    lines = [
        "# Worker vs plain SB3",
        "",
        "Written by `python_workers/benchmarks/bench_worker.py` (`make bench`): task A, tangent state and action,",
        f"{STEPS:,} env steps (paper: 200,000), the authors' settings (32 envs, 40 gradient steps per 1,600 env steps,",
        f"batch 4,096, 3×256 networks), every run pinned to the same {CORES} core{'s' if CORES > 1 else ''}: the worker with float32 updates (torch's",
        "products, and `matmul_library = \"openblas\"`'s, on one OpenBLAS thread: `openblas.py`), the",
        "worker with bfloat16 updates where the CPU multiplies bfloat16 (fused oneDNN trunks, `fused.py`), and the",
        "baseline, SB3 DDPG + HerReplayBuffer + a numpy/scipy env in a DummyVecEnv (Gaussian noise, SB3's",
        "per-step target update), which does the same number of gradient updates. The runs take turns on the",
        f"cores, {SLICE_SECONDS:.0f} s each (the others stopped), so a drift of the shared machine's speed falls on",
        "all of them alike; \"wall s\" is the time each was let run, its parts (train s, rollout, eval) its own",
        "timers' shares of it.",
        "",
        "| | wall s | train s | outside updates | × baseline wall | target | final success |",
        "|---|---:|---:|---|---:|---|---:|",
    ]
    # The issues' goals: float32 ≤ 0.8× on AVX2 kernels (issue 47), ≤ 0.7× with AVX-512; bfloat16 ≤ 0.25×.
    targets = {"float32": 0.8 if kind() == "amd-avx2" else 0.7, "bfloat16": 0.25}
    for precision, result in results.items():
        dtype = setups[precision][0]
        outside = 1 - result["train_seconds"] / result["wall_seconds"]
        ratio = result["wall_seconds"] / baseline["wall_seconds"]
        lines.append(
            f"| lierl worker, {precision} | {result['wall_seconds']:.1f} | {result['train_seconds']:.1f} | {outside:.1%} "
            f"(rollout {result['rollout_seconds']:.1f} s, eval {result['eval_seconds']:.1f} s, checkpoint "
            f"{result.get('checkpoint_seconds', 0):.1f} s) | **{ratio:.2f}×** | ≤ {targets[dtype]}×: "
            f"{'met' if ratio <= targets[dtype] else 'missed'} | {result['final_success_rate']:.3f} |"
        )
    lines.append(
        f"| plain SB3 baseline, float32 | {baseline['wall_seconds']:.1f} | {baseline['train_seconds']:.1f} | "
        f"{1 - baseline['train_seconds'] / baseline['wall_seconds']:.1%} (no evaluations) | 1.00× | | |"
    )
    lines.append("")
    for precision, result in results.items():
        achieved = update_flops() * updates / result["train_seconds"] / 1e9
        dtype = setups[precision][0]
        goal = " (target ≥ 35 %)" if dtype == "bfloat16" else ""
        lines.append(
            f"- {precision} updates: {achieved:.0f} GFLOP/s achieved ({updates:,} updates × {update_flops() / 1e9:.2f} GFLOP) "
            f"against {peak[dtype]:.0f} GFLOP/s measured for torch's {dtype} 4096×256 · 256×256 matmul on the same cores "
            f"(**{achieved / peak[dtype]:.0%}**{goal}); where the rest goes: `profile.md`."
        )
    lines.append(
        f"- The float32 updates alone, interleaved in one process (the worker's model and replay buffer after 32,000 env "
        f"steps; {UPDATE_ROUNDS} rounds of {GRADIENT_STEPS_PER_1600} updates each way, medians; so machine drift between "
        f"the runs above does not enter): SB3's own update {ab['sb3']:.1f} ms, the worker's {ab['worker']:.1f} ms "
        f"per update (**{ab['worker'] / ab['sb3']:.2f}×**; frozen critic in the actor step, in-place ReLUs, one target "
        "update per training call, plus the TD clamp and grad clip SB3 lacks). The worker's update there: "
        f"{update_flops() / ab['worker'] / 1e6:.0f} GFLOP/s against {ab['matmul_gflops']:.0f} GFLOP/s for the 4096×256 · "
        f"256×256 product measured between the rounds (**{update_flops() / ab['worker'] / 1e6 / ab['matmul_gflops']:.0%}**; "
        "the rate above it is measured once, after the runs, and moves with the machine's minute). With OpenBLAS's "
        f"products (`matmul_library = \"openblas\"`, other bits) {ab['worker_openblas']:.1f} ms: **{ab['worker_openblas'] / ab['worker']:.2f}×** "
        f"the worker's, **{ab['worker_openblas'] / ab['sb3']:.2f}×** SB3's."
    )
    text = "\n".join(lines) + "\n"
    write_table(OUT, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
