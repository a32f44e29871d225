"""Benchmark: bfloat16 autocast of the gradient updates (`algorithm.update_precision`, issue 5) against
float32, side by side in one run: the same task-A jobs (tangent/tangent, the authors' settings,
128,000 env steps: at these settings the success rate rises from ~0.05 at 64,000 steps to ~0.65 at
83,000 and near 1 after, so a change in learning shows) for 3 seeds in each precision, through the
worker, pinned to the same 2 cores, interleaved seed by seed.

Reported per run and as means: the seconds in gradient updates (speed); and for learning, the final
success rate and mean final angle, the mean success rate over all evaluations (the area under the
learning curve, which sees a slower rise that a final value near 1 hides) and the first evaluation
with success ≥ 0.5. Writes results/bf16.md and prints it. About 35 minutes on 2 idle cores;
LIERL_BENCH_BF16_STEPS shortens it for a quick look (the table says which budget ran).
"""

from __future__ import annotations

import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from bench_worker import paper_job, pinned

from bench_common import write_table

OUT = Path(__file__).parent / "results" / "bf16.md"
STEPS = int(os.environ.get("LIERL_BENCH_BF16_STEPS", "128000"))
SEEDS = (0, 1, 2)
PRECISIONS = ("float32", "bfloat16")


def run(tmp: Path, precision: str, seed: int) -> dict:
    job = paper_job(STEPS)
    job["seed"] = seed
    job["job_id"] = f"bf16{int(precision == 'bfloat16'):01x}{seed:011x}"
    job["algorithm"]["update_precision"] = precision
    job["eval"]["every"] = 6400
    directory = tmp / f"{precision}-{seed}"
    directory.mkdir()
    (directory / "job.json").write_text(json.dumps(job))
    done = pinned([sys.executable, "-m", "lierl_worker", "run", "--job", str(directory / "job.json")])
    if done.returncode != 0:
        raise SystemExit(f"the {precision} run failed:\n{done.stderr[-3000:]}")
    result = json.loads((directory / "result.json").read_text())
    with (directory / "eval.csv").open() as f:
        curve = [(int(row["env_steps"]), float(row["success_rate"])) for row in csv.DictReader(f)]
    result["curve_mean_success"] = statistics.mean(success for _, success in curve)
    result["steps_to_half"] = next((steps for steps, success in curve if success >= 0.5), None)
    return result


def steps_text(steps) -> str:
    return "never" if steps is None else f"{steps:,}"


def main() -> int:
    tmp = Path(tempfile.mkdtemp(prefix="lierl-bench-bf16-"))
    results = {p: [] for p in PRECISIONS}
    for seed in SEEDS:  # interleaved, so that drifts of the machine hit both precisions alike
        for precision in PRECISIONS:
            results[precision].append(run(tmp, precision, seed))
            r = results[precision][-1]
            print(f"{precision} seed {seed}: train {r['train_seconds']:.1f} s, final success {r['final_success_rate']:.3f}",
                  file=sys.stderr)
    keys = ("train_seconds", "wall_seconds", "final_success_rate", "final_mean_final_angle", "curve_mean_success")
    mean = {p: {k: statistics.mean(r[k] for r in results[p]) for k in keys} for p in PRECISIONS}
    speedup = mean["float32"]["train_seconds"] / mean["bfloat16"]["train_seconds"]
    lines = [
        "# bfloat16 autocast of the gradient updates",
        "",
        f"Written by `python_workers/benchmarks/bench_bf16.py` (`make bench`): task A, tangent/tangent, the authors' "
        f"settings (batch 4,096, 3×256) but {STEPS:,} env steps, seeds {', '.join(map(str, SEEDS))}, each precision "
        f"through the worker, pinned to the same 2 cores, interleaved.",
        "",
        "| precision | seed | train s | wall s | final success | mean final angle (rad) | mean success over the curve | first eval ≥ 0.5 |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for p in PRECISIONS:
        for seed, r in zip(SEEDS, results[p]):
            lines.append(f"| {p} | {seed} | {r['train_seconds']:.1f} | {r['wall_seconds']:.1f} | {r['final_success_rate']:.3f} | "
                         f"{r['final_mean_final_angle']:.3f} | {r['curve_mean_success']:.3f} | {steps_text(r['steps_to_half'])} |")
        m = mean[p]
        lines.append(f"| {p} | mean | {m['train_seconds']:.1f} | {m['wall_seconds']:.1f} | {m['final_success_rate']:.3f} | "
                     f"{m['final_mean_final_angle']:.3f} | {m['curve_mean_success']:.3f} | |")
    lines += [
        "",
        f"Gradient updates: bfloat16 takes {1 / speedup:.2f}× the float32 time ({speedup:.2f}× faster). "
        f"Final success {mean['bfloat16']['final_success_rate']:.3f} vs {mean['float32']['final_success_rate']:.3f} "
        f"(float32), mean success over the curve {mean['bfloat16']['curve_mean_success']:.3f} vs "
        f"{mean['float32']['curve_mean_success']:.3f}, over {len(SEEDS)} seeds.",
        "",
    ]
    text = "\n".join(lines)
    write_table(OUT, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
