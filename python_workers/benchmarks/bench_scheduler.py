"""Benchmark: lierl's scheduler and results scan, with a fake worker (issue 6).

1. 1,000 jobs of fixed length L on W workers: wall time against the ideal 1,000 × L / W, and the
   per-job scheduling overhead in ms. The fake worker is a shell script that sleeps L and writes
   the job's DONE marker and minimal metrics, so the measured overhead is lierl's (spawn, pinning,
   pipes, job files, progress), not Python's start-up.
2. `lierl plan` over a results directory of 10,000 finished jobs (target: under 1 s).

Writes results/scheduler.md and prints it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from bench_common import write_table

OUT = Path(__file__).parent / "results" / "scheduler.md"
JOB_SECONDS = 0.1
WORKERS = 4
TARGET = os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))
LIERL = Path(TARGET) / "debug" / "lierl"

FAKE = r"""#!/bin/sh
# $1 = --job, $2 = path/job.json
dir=$(dirname "$2")
id=$(sed -n 's/.*"job_id": "\([0-9a-f]*\)".*/\1/p' "$2")
sleep @SECONDS@
printf 'job_id,env_steps,success_rate\n%s,1,0\n' "$id" > "$dir/eval.csv"
printf 'job_id,total_steps\n%s,1\n' "$id" > "$dir/summary.csv"
printf '{"job_id": "%s", "total_steps": 32, "wall_seconds": @SECONDS@}\n' "$id" > "$dir/result.json"
printf '%s\n' "$id" > "$dir/DONE"
"""


def grid(path: Path, name: str, results: Path, seeds: int, worker: Path) -> Path:
    path.write_text(
        f'name = "{name}"\nresults = "{results}"\nstate_reprs = "all"\naction_reprs = "all"\n'
        f"seeds = {seeds}\n[[tasks]]\nname = \"direct\"\ntotal_steps = 32\n"
        f'[worker]\ncommand = ["{worker}"]\n'
    )
    return path


def scheduling(tmp: Path) -> dict:
    worker = tmp / "fake.sh"
    worker.write_text(FAKE.replace("@SECONDS@", str(JOB_SECONDS)))
    worker.chmod(0o755)
    # 6 states × 7 actions × 24 seeds = 1,008 jobs.
    g = grid(tmp / "sched.toml", "sched", tmp / "sched", 24, worker)
    jobs = 6 * 7 * 24
    start = time.perf_counter()
    done = subprocess.run(
        [str(LIERL), "run", str(g), "--workers", str(WORKERS), "--cores-per-worker", "1"],
        capture_output=True, text=True,
    )
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"lierl run failed:\n{done.stderr[-2000:]}")
    ideal = jobs * JOB_SECONDS / WORKERS
    # The fake worker's own cost beyond its sleep (sh, sed, file writes), run directly on one job dir.
    probe = next((tmp / "sched").rglob("job.json"))
    worker.write_text(FAKE.replace("@SECONDS@", "0"))
    start = time.perf_counter()
    for _ in range(50):
        subprocess.run([str(worker), "--job", str(probe)], check=True)
    fake_ms = (time.perf_counter() - start) / 50 * 1e3
    per_job_ms = (wall - ideal) / (jobs / WORKERS) * 1e3
    return {"jobs": jobs, "wall": wall, "ideal": ideal, "overhead_ms": per_job_ms, "fake_ms": fake_ms}


def scan(tmp: Path) -> dict:
    # 6 × 7 × 240 = 10,080 finished jobs, written directly in the layout lierl reads.
    g = grid(tmp / "scan.toml", "scan", tmp / "scan", 240, Path("/bin/false"))
    plan = subprocess.run([str(LIERL), "plan", str(g), "--json"], capture_output=True, text=True, check=True)
    jobs = json.loads(plan.stdout)["jobs"]
    for entry in jobs:
        d = Path(entry["dir"])
        d.mkdir(parents=True, exist_ok=True)
        job = entry["job"]
        (d / "job.json").write_text(json.dumps(job))
        (d / "eval.csv").write_text(f"job_id,env_steps\n{job['job_id']},32\n")
        (d / "summary.csv").write_text(f"job_id,total_steps\n{job['job_id']},32\n")
        (d / "result.json").write_text(json.dumps({"wall_seconds": 1.0, "total_steps": 32}))
        (d / "DONE").write_text(job["job_id"] + "\n")
    times = []
    for _ in range(3):
        start = time.perf_counter()
        out = subprocess.run([str(LIERL), "plan", str(g)], capture_output=True, text=True, check=True)
        times.append(time.perf_counter() - start)
    assert f"{len(jobs)} done" in out.stdout, out.stdout[-500:]
    start = time.perf_counter()
    out = subprocess.run([str(LIERL), "run", str(g)], capture_output=True, text=True, check=True)
    resume = time.perf_counter() - start
    assert "nothing to run" in out.stderr
    return {"jobs": len(jobs), "plan": min(times), "resume": resume}


def main() -> int:
    if not LIERL.exists():
        raise SystemExit(f"{LIERL} is missing: run `make setup`")
    tmp = Path(tempfile.mkdtemp(prefix="lierl-bench-"))
    try:
        s = scheduling(tmp)
        c = scan(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    within = s["wall"] <= 1.05 * s["ideal"]
    lines = [
        "# Scheduler and results scan",
        "",
        "Written by `python_workers/benchmarks/bench_scheduler.py` (`make bench`) with a fake worker (a shell",
        f"script sleeping {JOB_SECONDS} s per job), the debug build of lierl that `make setup` makes, on "
        f"{os.cpu_count()} cores.",
        "",
        "| measurement | result | target |",
        "|---|---|---|",
        f"| {s['jobs']} jobs × {JOB_SECONDS} s on {WORKERS} workers | {s['wall']:.1f} s vs ideal {s['ideal']:.1f} s "
        f"({s['wall'] / s['ideal']:.3f}×) | within 5 %: {'met' if within else 'missed'} |",
        f"| overhead per job (wall − ideal, per worker slot) | {s['overhead_ms']:.1f} ms | — |",
        f"| of which the fake worker's own start-up and writes (measured alone) | {s['fake_ms']:.1f} ms | — |",
        f"| lierl's own scheduling overhead per job | {s['overhead_ms'] - s['fake_ms']:.1f} ms | — |",
        f"| `lierl plan` over {c['jobs']:,} finished jobs | {c['plan']:.2f} s | under 1 s: "
        f"{'met' if c['plan'] < 1 else 'missed'} |",
        f"| `lierl run` resume over the same (nothing to run) | {c['resume']:.2f} s | — |",
    ]
    if not within:
        lines += ["", f"Missed at {JOB_SECONDS} s jobs: within 5 % needs under {0.05 * JOB_SECONDS * 1e3:.0f} ms per job. "
                  "lierl's part is spawning the pinned worker, writing job.json, RUNNING.json and provenance.json "
                  "atomically and reading the pipes; jobs of one second or more (real ones take minutes) are "
                  "within 5 %."]
    text = "\n".join(lines) + "\n"
    write_table(OUT, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
