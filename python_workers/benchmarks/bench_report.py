"""Benchmark: `lierl report` on a synthetic results set the size of the full paper study (issue 7):
3 tasks × 42 state/action combinations × (100 seeds for task A, 10 for B, 5 for C) = 4,830 finished
jobs with 32 evaluation rows each, every table and figure rendered. Target: under 5 s on 2 cores.
Beside it, in the same run, its baselines: the same report on one core of the CPU mask (the report's
bootstraps one after another), and the report's costliest statistic, the probability of improvement
at 100 seeds a cell, on its ranked path against the sorting path it replaced
(`examples/bench_statistics.rs`, the same numbers to the last bit). Writes results/report.md and prints it.
"""

from __future__ import annotations

import csv
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from bench_common import write_table

OUT = Path(__file__).parent / "results" / "report.md"
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))) / "debug"
LIERL = TARGET / "lierl"
STATISTICS = TARGET / "examples" / "bench_statistics"
STATES = ["tangent", "matrix", "r6", "quat", "quat_plus", "euler"]
ACTIONS = STATES + ["rm"]
SEEDS = {"direct": 100, "arm": 10, "pickplace": 5}
EVALS = 32
EVAL_COLS = ["job_id", "task", "state_repr", "action_repr", "seed", "env_steps", "success_rate", "mean_reward",
             "mean_final_angle", "wall_seconds"]
SUMMARY_COLS = ["schema_version", "job_id", "sweep", "task", "state_repr", "action_repr", "seed", "total_steps",
                "evaluations", "final_success_rate", "final_mean_reward", "final_mean_final_angle", "train_seconds",
                "rollout_seconds", "eval_seconds", "checkpoint_seconds", "wall_seconds", "torch_threads"]


def write_results(root: Path) -> int:
    rng = np.random.default_rng(0)
    root.mkdir(parents=True)
    (root / "sweep.json").write_text(json.dumps({"name": "paper_size", "grid": "synthetic", "lierl_version": "bench"}))
    n = 0
    for task, seeds in SEEDS.items():
        for a_i, action in enumerate(ACTIONS):
            for state in STATES:
                for seed in range(seeds):
                    job_id = f"{n:016x}"
                    d = root / task / state / action / f"seed-{seed}"
                    d.mkdir(parents=True)
                    level = 0.9 - 0.1 * a_i
                    curve = np.clip(level * (1 - np.exp(-np.arange(1, EVALS + 1) / 8)) + rng.normal(0, 0.03, EVALS), 0, 1)
                    with open(d / "eval.csv", "w", newline="") as f:
                        w = csv.writer(f)
                        w.writerow(EVAL_COLS)
                        for k, rate in enumerate(curve):
                            w.writerow([job_id, task, state, action, seed, 6400 * (k + 1), rate, rate - 1, 1 - rate, k])
                    summary = {"schema_version": 1, "job_id": job_id, "sweep": "paper_size", "task": task,
                               "state_repr": state, "action_repr": action, "seed": seed, "total_steps": 6400 * EVALS,
                               "evaluations": EVALS, "final_success_rate": curve[-1], "final_mean_reward": curve[-1] - 1,
                               "final_mean_final_angle": 1 - curve[-1], "train_seconds": 20 + rng.normal(0, 1),
                               "rollout_seconds": 5 + rng.normal(0, 0.2), "eval_seconds": 1, "checkpoint_seconds": 0.1,
                               "wall_seconds": 30, "torch_threads": 2}
                    with open(d / "summary.csv", "w", newline="") as f:
                        w = csv.writer(f)
                        w.writerow(SUMMARY_COLS)
                        w.writerow([summary[c] for c in SUMMARY_COLS])
                    (d / "result.json").write_text(json.dumps({**summary, "machine": {"processor": "bench", "cpu_affinity": [0, 1]}}))
                    (d / "job.json").write_text(json.dumps({"job_id": job_id}))
                    (d / "DONE").write_text(job_id + "\n")
                    n += 1
    return n


def timed_report(results: Path, figures: Path, cores: set[int] | None) -> tuple[float, float]:
    """Best of 2 `lierl report` runs on `cores` (None: this process's CPU mask): (wall s, CPU s of that run)."""
    runs = []
    for _ in range(2):
        shutil.rmtree(figures, ignore_errors=True)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        done = subprocess.run([str(LIERL), "report", str(results), "--out", str(figures)], capture_output=True, text=True,
                              preexec_fn=(lambda: os.sched_setaffinity(0, cores)) if cores else None)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if done.returncode != 0:
            raise SystemExit(f"lierl report failed:\n{done.stderr[-3000:]}")
        runs.append((wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime))
    return min(runs)


def main() -> int:
    for binary in (LIERL, STATISTICS):
        if not binary.exists():
            raise SystemExit(f"{binary} is missing: run `make setup` (it builds every target)")
    mask = sorted(os.sched_getaffinity(0))
    tmp = Path(tempfile.mkdtemp(prefix="lierl-bench-report-"))
    try:
        jobs = write_results(tmp / "results")
        (wall, cpu) = timed_report(tmp / "results", tmp / "figures", None)
        files = sum(1 for _ in (tmp / "figures").rglob("*") if _.is_file())
        (wall_1, cpu_1) = timed_report(tmp / "results", tmp / "figures", {mask[0]})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    done = subprocess.run([str(STATISTICS), "3"], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{STATISTICS.name} failed:\n{done.stdout}{done.stderr[-3000:]}")
    stat = json.loads(done.stdout.strip().splitlines()[-1])
    lines = [
        "# Report at the paper's scale",
        "",
        "Written by `python_workers/benchmarks/bench_report.py` (`make bench`): `lierl report` (the debug build",
        f"`make setup` makes) over a synthetic results set of {jobs:,} finished jobs (3 tasks × 42 combinations ×",
        f"100/10/5 seeds, {EVALS} evaluation rows each), every table and figure written ({files} files), and its",
        "baselines, all in one run.",
        "",
        "| measurement | result | target or baseline |",
        "|---|---|---|",
        f"| `lierl report` wall time, {len(mask)} cores (best of 2) | {wall:.2f} s | under 5 s: {'met' if wall < 5 else 'missed'} |",
        f"| its CPU time, all threads (the same run) | {cpu:.2f} s | – |",
        f"| `lierl report` on 1 core of the mask (best of 2) | {wall_1:.2f} s ({cpu_1:.2f} s CPU) | "
        f"{len(mask)} cores: {wall_1 / wall:.2f}× faster |",
        f"| probability of improvement, {stat['strata']} states × {stat['seeds']} seeds a side, "
        f"{stat['resamples']:,} resamples and permutations: ranked (best of {stat['repeats']}) | "
        f"{stat['ranked_seconds'] * 1e3:.0f} ms | by sorting, the path it replaced: {stat['sorting_seconds'] * 1e3:.0f} ms, "
        f"{stat['sorting_seconds'] / stat['ranked_seconds']:.1f}× "
        f"({'the same numbers to the last bit' if stat['identical'] else 'DIFFERENT NUMBERS'}) |",
        "",
        "The report's independent bootstraps run on every core of its CPU mask, so other work on the cores "
        "(the machine's load average, below) lengthens the wall time more than the CPU time. The statistic's "
        "row is `examples/bench_statistics.rs`: one comparison of two actions pooled over the states, as the "
        "report's claims make dozens of.",
    ]
    text = "\n".join(lines) + "\n"
    write_table(OUT, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
