"""The status line of REPRODUCTION.md's paper-scale study, from a results directory's finished jobs.

`make figures` runs it on the committed results (the same copy the figures come from), so the line
"**Status: N of 210 jobs done** (…)" always says what is committed; tests/reproduction.rs checks N
against the committed jobs. Usage: python3 experiments/study_status.py RESULTS_DIR REPRODUCTION.md
"""

import csv
import json
import sys
from pathlib import Path

STUDY = "study_direct"
TOTAL = 210  # 6 states × 7 actions × 5 seeds (experiments/study_direct.toml)
CELLS = 42


def finished(job_dir: Path) -> bool:
    """The store's rule, as far as a status line needs it: DONE holds the job file's id."""
    try:
        job_id = json.loads((job_dir / "job.json").read_text())["job_id"]
        return (job_dir / "DONE").read_text().strip() == job_id and (job_dir / "summary.csv").is_file()
    except (OSError, ValueError, KeyError):
        return False


def main(results: Path, reproduction: Path) -> str:
    rows = []
    for job_dir in sorted((results / STUDY).glob("*/*/*/seed-*")):
        if finished(job_dir):
            rows.append(next(csv.DictReader((job_dir / "summary.csv").open())))
    seeds: dict[tuple[str, str], int] = {}
    for r in rows:
        key = (r["state_repr"], r["action_repr"])
        seeds[key] = seeds.get(key, 0) + 1
    by_count = [sum(1 for n in seeds.values() if n == k) for k in range(1, 6)]
    walls = [float(r["wall_seconds"]) for r in rows]
    spread = f"; {min(walls):.0f}–{max(walls):.0f} s per job on one thread" if walls else ""
    text = (
        f"**Status: {len(rows)} of {TOTAL} jobs done** (cells with 5 / 4 / 3 / 2 / 1 seeds: "
        f"{by_count[4]} / {by_count[3]} / {by_count[2]} / {by_count[1]} / {by_count[0]}, "
        f"{CELLS - len(seeds)} cells not started; every run's numbers in "
        f"[`figures/{STUDY}/jobs.csv`](figures/{STUDY}/jobs.csv), per cell in `cells.csv` and the heatmaps{spread}). "
    )
    s = reproduction.read_text()
    a, b = s.index("**Status: "), s.index("No claim below rests on it yet")
    reproduction.write_text(s[:a] + text + s[b:])
    return text


if __name__ == "__main__":
    print(main(Path(sys.argv[1]), Path(sys.argv[2])))
