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
    write_table(OUT, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
