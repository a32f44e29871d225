"""Benchmark: where a gradient update's time goes (issue "paper-scale runs at this CPU's bfloat16
limit"): the worker's update at the authors' sizes (batch 4,096, 3×256 ReLU, task A tangent/tangent)
per torch operator, in float32, in bfloat16 through autocast (the baseline) and through the fused trunks, on 1 and on 2 threads, beside the same run's matmul
rates (4096×256 · 256×256, in both precisions). Each configuration in a fresh process pinned to its
cores; 30 updates timed after 5 warm-up ones, 10 profiled. Writes results/profile.md.
About 3 minutes on 2 idle cores.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from bench_common import write_table
from bench_worker import precisions

OUT = Path(__file__).parent / "results" / "profile.md"

CHILD = r'''
import copy, json, sys, time
from pathlib import Path
import torch
threads, precision = int(sys.argv[1]), sys.argv[2]
torch.set_num_threads(threads)
sys.path.insert(0, sys.argv[3])
from bench_worker import warm_paper_model
# "autocast": the bfloat16 path before the fused trunks, autocast around SB3's modules
model = warm_paper_model("float32" if precision == "float32" else "bfloat16", fused=precision != "autocast")
start = time.perf_counter()
model.train(gradient_steps=30, batch_size=4096)
per_update = (time.perf_counter() - start) / 30
start = time.perf_counter()
for _ in range(30):
    model.replay_buffer.sample(4096, env=None)
her = (time.perf_counter() - start) / 30
from stable_baselines3 import HerReplayBuffer
start = time.perf_counter()
for _ in range(30):
    HerReplayBuffer.sample(model.replay_buffer, 4096)
her_sb3 = (time.perf_counter() - start) / 30
dtype = torch.float32 if precision == "float32" else torch.bfloat16
a, b = torch.randn(4096, 256, dtype=dtype), torch.randn(256, 256, dtype=dtype)
for _ in range(5):
    a @ b
start = time.perf_counter()
for _ in range(50):
    a @ b
matmul = 2 * 4096 * 256 * 256 * 50 / (time.perf_counter() - start) / 1e9
from torch.profiler import ProfilerActivity, profile
with profile(activities=[ProfilerActivity.CPU]) as prof:
    model.train(gradient_steps=10, batch_size=4096)
rows = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)[:12]
print(json.dumps({"per_update_ms": per_update * 1e3, "her_ms": her * 1e3, "her_sb3_ms": her_sb3 * 1e3, "matmul_gflops": matmul,
                  "ops": [(e.key, e.self_cpu_time_total / 1e3 / 10, e.count // 10) for e in rows]}))
'''


# SB3's own update (its TD3.train: SB3's ReLUs, no frozen critic, per-step target update) and the worker's on
# one model in one process, profiled in turns, so that each operator's time is compared on the same machine
# minutes (the same replay buffer sample, the worker's, in both).
CHILD_SB3 = r"""
import collections, json, sys
import torch
from torch.profiler import ProfilerActivity, profile
threads = int(sys.argv[1])
torch.set_num_threads(threads)
sys.path.insert(0, sys.argv[2])
from bench_worker import warm_paper_model
from stable_baselines3 import TD3
model = warm_paper_model("float32")
relus = [m for m in model.policy.modules() if isinstance(m, torch.nn.ReLU)]
def sb3():
    for m in relus:
        m.inplace = False
    TD3.train(model, 10, 4096)
def worker():
    for m in relus:
        m.inplace = True
    model.train(gradient_steps=10, batch_size=4096)
ops = {"sb3": collections.Counter(), "worker": collections.Counter()}
calls = {"sb3": collections.Counter(), "worker": collections.Counter()}
for _ in range(ROUNDS):
    for name, update in (("sb3", sb3), ("worker", worker)):
        with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
            update()
        for e in prof.key_averages(group_by_input_shape=True):
            shapes = ", ".join("×".join(map(str, s)) for s in e.input_shapes if s)
            key = f"{e.key} ({shapes})" if shapes else e.key
            ops[name][key] += e.self_cpu_time_total / 1e3 / (10 * ROUNDS)
            calls[name][key] += e.count / (10 * ROUNDS)
total = {name: sum(c.values()) for name, c in ops.items()}
keys = sorted(set(ops["sb3"]) | set(ops["worker"]), key=lambda k: -max(ops["sb3"][k], ops["worker"][k]))[:16]
print(json.dumps({"total": total, "rows": [(k, ops["sb3"][k], ops["worker"][k], calls["sb3"][k], calls["worker"][k]) for k in keys]}))
""".replace("ROUNDS", "3")


def main() -> None:
    here = Path(__file__).parent
    cores = sorted(os.sched_getaffinity(0))
    load = os.getloadavg()[0]
    results = {}
    for threads in (1, 2):
        if threads > len(cores):
            continue
        for precision in ("float32", "autocast", "bfloat16") if "bfloat16" in precisions() else ("float32",):
            env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
            out = subprocess.run(
                [sys.executable, "-c", CHILD, str(threads), precision, str(here)], capture_output=True, text=True,
                env=env, check=True, preexec_fn=lambda t=threads: os.sched_setaffinity(0, cores[:t]),
            )
            results[(threads, precision)] = json.loads(out.stdout.strip().splitlines()[-1])
    lines = ["# Where a gradient update's time goes", "",
             "The worker's update at the authors' sizes (batch 4,096, 3×256 ReLU networks, DDPG, task A tangent/tangent, "
             "independent actor and critic minibatches), per torch operator (self CPU time per update, 10 profiled "
             "updates), beside the same process's matmul rate for a 4096×256·256×256 product. "
             "`python_workers/benchmarks/bench_profile.py`; each configuration in its own pinned process.", "",
             f"Load average when it started: {load:.1f} on {len(cores)} cores (other work on the cores makes every "
             "row slower; compare within one run).", "",
             "`autocast` is the bfloat16 path before the fused trunks (autocast around SB3's modules), `bfloat16` the fused "
             "one (`lierl_worker/fused.py`); the HER sample is the worker's (`PaperHerReplayBuffer.sample`) beside SB3's "
             "`HerReplayBuffer.sample` on the same buffer (the same draws and tensors, bit for bit).", "",
             "| threads | precision | ms per update | HER sample (ms) | SB3's HER sample (ms) | matmul GFLOP/s |",
             "|---:|---|---:|---:|---:|---:|"]
    for (threads, precision), r in results.items():
        lines.append(f"| {threads} | {precision} | {r['per_update_ms']:.1f} | {r['her_ms']:.2f} | {r['her_sb3_ms']:.2f} | "
                     f"{r['matmul_gflops']:.0f} |")
    for (threads, precision), r in results.items():
        lines += ["", f"## {precision}, {threads} thread(s): the 12 costliest operators", "",
                  "| operator | ms per update | calls per update |", "|---|---:|---:|"]
        lines += [f"| `{name}` | {ms:.2f} | {calls} |" for name, ms, calls in r["ops"]]
    for threads in (1, 2):
        if threads > len(cores):
            continue
        out = subprocess.run(
            [sys.executable, "-c", CHILD_SB3, str(threads), str(here)], capture_output=True, text=True, check=True,
            env={**os.environ, "OMP_NUM_THREADS": str(threads)},
            preexec_fn=lambda t=threads: os.sched_setaffinity(0, cores[:t]),
        )
        r = json.loads(out.stdout.strip().splitlines()[-1])
        lines += ["", f"## float32, {threads} thread(s): SB3's update against the worker's, per operator", "",
                  "One model, one process, the two updates profiled in turns (3 rounds of 10 updates each way): self CPU "
                  "time per update of the 16 costliest operators (with their operands' shapes; a weight gradient is "
                  "`256×4096` times `4096×…`), and the total over every operator.", "",
                  "| operator (shapes) | SB3 ms | worker ms | SB3 calls | worker calls |", "|---|---:|---:|---:|---:|"]
        lines += [f"| `{name}` | {a:.2f} | {b:.2f} | {ca:.0f} | {cb:.0f} |" for name, a, b, ca, cb in r["rows"]]
        lines.append(f"| every operator | **{r['total']['sb3']:.1f}** | **{r['total']['worker']:.1f}** | | |")
    write_table(OUT, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
