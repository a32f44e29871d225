"""A stand-in worker for the scheduler's fast tests (the real one is exercised in end_to_end.rs).

Speaks the worker's contract: reads --job, writes eval.csv, summary.csv, DONE (last) and protocol
lines. FAKE_WORKER_MODE picks a behaviour: ok (default), crash (always), crash_once (first attempt),
bad_job (exit 2, like the real worker rejecting a job file), sleep (hang for 60 s).
"""

import json
import os
import sys
import time
from pathlib import Path

job_path = Path(sys.argv[sys.argv.index("--job") + 1])
job = json.loads(job_path.read_text())
out = job_path.parent
mode = os.environ.get("FAKE_WORKER_MODE", "ok")
attempt_file = out / "fake_attempts"
attempt = int(attempt_file.read_text()) + 1 if attempt_file.exists() else 1
attempt_file.write_text(str(attempt))


def emit(event, **fields):
    print(json.dumps({"event": event, "job_id": job["job_id"], **fields}), flush=True)


emit("start", total_steps=job["total_steps"], torch_threads=len(os.sched_getaffinity(0)))
if mode == "crash" or (mode == "crash_once" and attempt == 1):
    print("fake worker: boom in", job["state_repr"], job["action_repr"], file=sys.stderr)
    sys.exit(3)
if mode == "bad_job":
    print("lierl-worker: bad job file: state_repr: unknown", file=sys.stderr)
    sys.exit(2)
if mode == "sleep":
    time.sleep(60)
(out / "affinity").write_text(",".join(map(str, sorted(os.sched_getaffinity(0)))) + " " + os.environ.get("OMP_NUM_THREADS", ""))
cols = ["job_id", "task", "state_repr", "action_repr", "seed"]
rows = []
for k, steps in enumerate(range(job["eval"]["every"], job["total_steps"] + 1, job["eval"]["every"])):
    rate = min(1.0, 0.1 * (k + 1))
    rows.append([job[c] for c in cols] + [steps, rate, -1.0 + rate, 1.0, 0.1])
    emit("eval", env_steps=steps, success_rate=rate)
with open(out / "eval.csv", "w") as f:
    f.write(",".join(cols + ["env_steps", "success_rate", "mean_reward", "mean_final_angle", "wall_seconds"]) + "\n")
    for r in rows:
        f.write(",".join(map(str, r)) + "\n")
summary_cols = ["schema_version", "job_id", "sweep", "task", "state_repr", "action_repr", "seed", "total_steps",
                "evaluations", "final_success_rate", "final_mean_reward", "final_mean_final_angle",
                "train_seconds", "rollout_seconds", "eval_seconds", "wall_seconds", "torch_threads"]
summary = {**job, "evaluations": len(rows), "final_success_rate": rows[-1][6], "final_mean_reward": rows[-1][7],
           "final_mean_final_angle": 1.0, "train_seconds": 1.0, "rollout_seconds": 0.5, "eval_seconds": 0.1,
           "wall_seconds": 2.0, "torch_threads": 1}
with open(out / "summary.csv", "w") as f:
    f.write(",".join(summary_cols) + "\n" + ",".join(str(summary[c]) for c in summary_cols) + "\n")
(out / "DONE").write_text(job["job_id"] + "\n")
emit("done")
