"""Benchmark: what it costs a worker of two threads that its updates give the numbers of one
(`lierl_worker.reproducible`: the products that sum over the batch, the weight gradients, run on one
thread). The worker's gradient update at the authors' sizes (batch 4,096, 3×256 ReLU, task A
tangent/tangent), in float32 and in bfloat16, on 1 thread, on 2 threads as torch runs it (the mode
switched off: the baseline) and on 2 threads as the worker runs it — each in a fresh process pinned to
its cores, from the same seeded start: 30 updates timed after 5 warm-up ones, then a hash of every
network parameter, which says whether the 2-thread run computed the 1-thread run's numbers.
Writes results/threads.md. About 6 minutes on 2 idle cores.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from bench_common import write_table
from bench_worker import precisions
from lierl_worker.reproducible import _bfloat16_sums_split

OUT = Path(__file__).parent / "results" / "threads.md"

CHILD = r'''
import contextlib, hashlib, json, sys, time
from pathlib import Path
import torch
threads, precision, mode = int(sys.argv[1]), sys.argv[2], sys.argv[3]
torch.set_num_threads(threads)
sys.path.insert(0, sys.argv[4])
from bench_worker import warm_paper_model
from lierl_worker import reproducible
if mode == "off":  # torch's own threading for every product: the baseline
    reproducible.batch_sums_on_one_thread = contextlib.nullcontext
model = warm_paper_model(precision)
start = time.perf_counter()
model.train(gradient_steps=30, batch_size=4096)
per_update = (time.perf_counter() - start) / 30
digest = hashlib.sha256()
for p in model.policy.parameters():
    digest.update(p.detach().numpy().tobytes())
split = reproducible.split_products()
print(json.dumps({"per_update_ms": per_update * 1e3, "threads": torch.get_num_threads(), "params": digest.hexdigest()[:16],
                  "split": split}))
'''

ROUNDS = 3
CONFIGS = [(1, "on", "1 thread"), (2, "off", "2 threads, torch's threading (baseline)"), (2, "on", "2 threads, batch sums on one (the worker)")]


def main() -> None:
    here = Path(__file__).parent
    cores = sorted(os.sched_getaffinity(0))
    load = os.getloadavg()[0]
    if len(cores) < 2:
        sys.exit("bench_threads: needs 2 cores in the CPU mask, has 1")
    runs: dict[tuple, list[dict]] = {}
    for _ in range(ROUNDS):  # round robin, so that a change of load falls on every configuration alike
        for precision in precisions():
            for threads, mode, _ in CONFIGS:
                env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
                out = subprocess.run(
                    [sys.executable, "-c", CHILD, str(threads), precision, mode, str(here)], capture_output=True,
                    text=True, env=env, check=True, preexec_fn=lambda t=threads: os.sched_setaffinity(0, cores[:t]),
                )
                runs.setdefault((precision, threads, mode), []).append(json.loads(out.stdout.strip().splitlines()[-1]))
    results = {}
    for key, rs in runs.items():
        assert len({r["params"] for r in rs}) == 1, f"{key}: the same configuration computed different parameters"
        results[key] = {"per_update_ms": statistics.median(r["per_update_ms"] for r in rs), "params": rs[0]["params"],
                        "spread": (min(r["per_update_ms"] for r in rs), max(r["per_update_ms"] for r in rs))}
    lines = [
        "# Two threads that compute one thread's numbers: the cost",
        "",
        "`python_workers/benchmarks/bench_threads.py` (`make bench`). The worker's gradient update (critic and",
        "actor step) at the authors' sizes, task A tangent/tangent, batch 4,096, 30 updates after 5 warm-up ones,",
        f"each configuration in a fresh process pinned to its cores from the same seeded start, {ROUNDS} rounds",
        "round robin (the median, and the range in brackets). \"Parameters\" is",
        "a hash of every network parameter at the end (6,400 env steps of learning, 160 updates, then these 35):",
        "equal to the 1-thread hash means the run",
        "computed the 1-thread run's numbers, bit for bit.",
        f"Load average when it started: {load:.2f} on {len(cores)} cores (timings are ratios within this run).",
        "",
        "| precision | configuration | ms per update [range] | × 1 thread | parameters | same as 1 thread |",
        "|---|---|---:|---:|---|---|",
    ]
    for precision in precisions():
        one = results[(precision, 1, "on")]
        for threads, mode, label in CONFIGS:
            r = results[(precision, threads, mode)]
            same = "yes" if r["params"] == one["params"] else "**no**"
            lines.append(
                f"| {precision} | {label} | {r['per_update_ms']:.1f} [{r['spread'][0]:.1f}, {r['spread'][1]:.1f}] "
                f"| {r['per_update_ms'] / one['per_update_ms']:.2f} "
                f"| `{r['params']}` | {same} |"
            )
    lines.append("")
    for precision in precisions():
        off, on = results[(precision, 2, "off")], results[(precision, 2, "on")]
        split = runs[(precision, 2, "on")][0]["split"]
        which = ("the float32 products probed as splitting their sum here: " + ", ".join(f"`{s}` (left factor)" for s in split)
                 if split else "no float32 product probed as splitting its sum here") if precision == "float32" else (
            "bfloat16 weight gradients split by the CPU: " + ("yes (no AMX-BF16)" if _bfloat16_sums_split() else "no (AMX-BF16)"))
        lines.append(f"- {precision}: keeping a 2-thread run's numbers those of one thread costs its updates "
                     f"{on['per_update_ms'] / off['per_update_ms']:.2f}× the time of torch's own threading ({which}).")
    lines.append("- A worker of one thread, the default packing (packing.md), never enters the mode.")
    write_table(OUT, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
