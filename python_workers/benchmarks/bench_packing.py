"""Benchmark: sweep throughput on this machine for the two ways to pack paper-scale task-A jobs onto
its cores — one worker with all cores (``--cores-per-worker 2``) or one worker per core
(``--cores-per-worker 1``) — in float32 and in bfloat16, side by side in one run. Each configuration
runs the same jobs (tangent/tangent, the authors' settings, seeds 0 and 1) through ``lierl run`` itself,
so pinning, thread counts and start-up are what a sweep gets; jobs per hour = jobs / wall time of the
sweep. Writes results/packing.md. At 200,000 env steps (the default) about 50 minutes on 2 idle cores;
LIERL_BENCH_PACKING_STEPS shortens it (the table says which budget ran).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from bench_common import write_table
from bench_worker import precisions

OUT = Path(__file__).parent / "results" / "packing.md"
STEPS = int(os.environ.get("LIERL_BENCH_PACKING_STEPS", "200000"))
SEEDS = 2


def lierl() -> Path:
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return target / "debug" / "lierl"


def sweep(tmp: Path, precision: str, cores_per_worker: int) -> dict:
    name = f"packing-{precision}-{cores_per_worker}"
    grid = tmp / f"{name}.toml"
    grid.write_text(
        f'name = "{name}"\nresults = "{tmp / name}"\nstate_reprs = ["tangent"]\naction_reprs = ["tangent"]\n'
        f'seeds = {SEEDS}\n[algorithm]\nupdate_precision = "{precision}"\n'
        f'[[tasks]]\nname = "direct"\ntotal_steps = {STEPS}\n'
    )
    start = time.perf_counter()
    done = subprocess.run([str(lierl()), "run", str(grid), "--cores-per-worker", str(cores_per_worker)],
                          cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{name} failed:\n{done.stderr[-3000:]}")
    results = [json.loads(p.read_text()) for p in (tmp / name).rglob("result.json")]
    return {"wall": wall, "jobs": len(results), "per_hour": len(results) / wall * 3600,
            "job_seconds": sorted(r["wall_seconds"] for r in results),
            "success": sorted(r["final_success_rate"] for r in results)}


def main() -> int:
    cores = len(os.sched_getaffinity(0))
    tmp = Path(tempfile.mkdtemp(prefix="lierl-bench-packing-"))
    rows = {}
    for precision in precisions():
        for per_worker in sorted({1, min(2, cores)}, reverse=True):
            rows[(precision, per_worker)] = sweep(tmp, precision, per_worker)
    lines = [
        "# Packing: jobs per hour",
        "",
        "Written by `python_workers/benchmarks/bench_packing.py` (`make bench`): task A tangent/tangent at the authors'",
        f"settings, {STEPS:,} env steps (paper: 200,000), seeds 0–{SEEDS - 1}, each configuration a `lierl run` of its own",
        f"on this machine's {cores} cores, one after the other in one run.",
        "",
        "| precision | cores per worker | workers | sweep wall s | jobs per hour | per-job wall s |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for (precision, per_worker), r in rows.items():
        lines.append(f"| {precision} | {per_worker} | {max(1, cores // per_worker)} | {r['wall']:.0f} | **{r['per_hour']:.1f}** | "
                     f"{', '.join(f'{s:.0f}' for s in r['job_seconds'])} |")
    lines.append("")
    for precision in precisions():
        one, two = rows.get((precision, 1)), rows.get((precision, 2))
        if one and two:
            lines.append(f"- {precision}: one core per worker gives **{one['per_hour'] / two['per_hour']:.2f}×** the jobs per hour "
                         "of one worker with both cores.")
    text = "\n".join(lines) + "\n"
    write_table(OUT, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
