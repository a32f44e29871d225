"""A stand-in worker for the scheduler's fast tests (the real one is exercised in end_to_end.rs).

Speaks the worker's contract: reads --job, writes eval.csv, summary.csv, DONE (last) and protocol
lines. FAKE_WORKER_MODE picks a behaviour: ok (default), crash (always), crash_once (first attempt),
binary (prints bytes that are not UTF-8 and a 3 MB line first), binary_crash (the same, then crashes),
huge_line (a 400 MB line on stderr and a 100 MB one on stdout, then crashes),
bad_job (exit 2, like the real worker rejecting a job file), sleep (hang for 60 s), sleep_once
(hang on the first attempt only; of the whole sweep if FAKE_WORKER_ONCE_FILE names a shared file),
slow_checkpoint (hang; on SIGTERM take FAKE_WORKER_CHECKPOINT_SECONDS, default 7, to write
`fake_checkpoint` and exit 75, as the real worker checkpoints a paper-scale run; a SIGINT, which it
does not handle, kills it as KeyboardInterrupt kills the real one), done_then_crash (finish, then
exit 1 as a worker killed past its DONE would), done_then_hang (finish, then hang: a `--timeout` ends it), drop_last_row (finish, but leave the last evaluation
out of eval.csv: a DONE beside a truncated result), leave_child (finish, leaving a background
`sleep` that holds its output pipes and writes its pid to `fake_child`).
FAKE_WORKER_METRICS=by_repr makes the numbers depend on the representations (the action's far more
than the state's, in the paper's order) and a little on the seed, and the times on the
representation, for the report's tests; without it every job records the same numbers.
FAKE_WORKER_SHIFT adds a number to every by_repr success rate (two sweeps that differ, for --compare).
FAKE_WORKER_SLEEP makes each job take that many seconds more; every job writes when it ran to fake_span.
FAKE_WORKER_WALL is the wall seconds result.json records (default 2.0, the estimates' tests), and
FAKE_WORKER_CPU_MODEL the CPU model it records (default: this machine's, read as the real worker does).
FAKE_WORKER_CPU_SECONDS: the CPU seconds result.json records (none by default, as before the worker did).
FAKE_WORKER_WARNING: a `warning` protocol line with that message after `start`.
"""

import json
import os
import sys
import time
from pathlib import Path

T0 = time.time()
# The files, columns and exit codes the real worker writes: the contract lierl states (src/contract.rs),
# from the worker's copy of it.
CONTRACT = json.loads((Path(__file__).resolve().parents[1] / "python_workers/lierl_worker/job_schema.json").read_text())["contract"]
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
if os.environ.get("FAKE_WORKER_WARNING"):
    emit("warning", message=os.environ["FAKE_WORKER_WARNING"])
if mode in ("binary", "binary_crash"):  # output that is not UTF-8, and a line far longer than any protocol line
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
        stream.buffer.write(b"latin-1 warning: caf\xe9 \xff\xfe\n")
        stream.buffer.flush()
    sys.stderr.buffer.write(b"x" * 3_000_000 + b"\n")
    sys.stderr.buffer.flush()
    if mode == "binary_crash":
        sys.stderr.buffer.write(b"fatal: \xff boom\n")
        sys.exit(3)
if mode == "huge_line":  # a 400 MB line on stderr and a 100 MB one on stdout, then a crash
    chunk = b"y" * (1 << 20)
    for stream, megabytes in ((sys.stderr, 400), (sys.stdout, 100)):
        stream.flush()
        for _ in range(megabytes):
            stream.buffer.write(chunk)
        stream.buffer.write(b"\n")
        stream.buffer.flush()
    print("fatal: after the huge line", file=sys.stderr, flush=True)
    time.sleep(1)  # lierl's memory is measured while it still runs
    sys.exit(3)
if mode == "crash" or (mode == "crash_once" and attempt == 1):
    print("fake worker: boom in", job["state_repr"], job["action_repr"], file=sys.stderr)
    sys.exit(3)
if mode == "bad_job":
    print("lierl-worker: bad job file: state_repr: unknown", file=sys.stderr)
    sys.exit(CONTRACT["exit"]["bad_job"])
if mode == "slow_checkpoint":
    import signal

    # As the real worker: SIGTERM asks for a checkpoint, which the main loop writes at its next step
    # (the end of a training interval); a SIGINT interrupts the loop itself (KeyboardInterrupt).
    asked = []
    signal.signal(signal.SIGTERM, lambda signum, frame: asked.append(signum))
    (out / "fake_waiting").write_text("1")
    for _ in range(1200):
        if asked:
            time.sleep(float(os.environ.get("FAKE_WORKER_CHECKPOINT_SECONDS", "7")))
            (out / "fake_checkpoint").write_text("1")
            sys.exit(CONTRACT["exit"]["interrupted"])
        time.sleep(0.1)
once = Path(os.environ.get("FAKE_WORKER_ONCE_FILE", out / "slept"))
if mode == "sleep" or (mode == "sleep_once" and not once.exists()):
    once.write_text("1")
    time.sleep(60)
(out / "affinity").write_text(",".join(map(str, sorted(os.sched_getaffinity(0)))) + " " + os.environ.get("OMP_NUM_THREADS", ""))
by_repr = os.environ.get("FAKE_WORKER_METRICS") == "by_repr"
ACTION_SKILL = {"tangent": 0.9, "matrix": 0.8, "r6": 0.75, "quat_plus": 0.7, "quat": 0.35, "euler": 0.3, "rm": 0.2}
ACTION_SKILL.update(json.loads(os.environ.get("FAKE_WORKER_ACTION_SKILL", "{}")))  # e.g. a later action that wins
STATE_SKILL = {"tangent": 0.02, "matrix": 0.02, "r6": 0.01, "quat_plus": 0.0, "quat": -0.02, "euler": -0.03}
# The paper's time table (train, rollout seconds) divided by 10, keyed by the action representation.
TIMES = {"tangent": (1.88, 1.95), "matrix": (2.90, 3.86), "r6": (2.05, 2.48), "quat_plus": (2.70, 2.13),
         "quat": (2.59, 1.99), "euler": (4.51, 2.00), "rm": (2.89, 3.27)}
final_rate = ACTION_SKILL[job["action_repr"]] + STATE_SKILL[job["state_repr"]] + 0.01 * (job["seed"] % 3 - 1)
final_rate += float(os.environ.get("FAKE_WORKER_SHIFT", "0"))  # a sweep that learns better (the --compare tests)
evals = list(range(job["eval"]["every"], job["total_steps"] + 1, job["eval"]["every"]))
if not evals or evals[-1] != job["total_steps"]:
    evals.append(job["total_steps"])  # the real worker's final evaluation, after the last training call
EVAL_COLUMNS = CONTRACT["columns"][CONTRACT["files"]["eval"]]
summary_cols = CONTRACT["columns"][CONTRACT["files"]["summary"]]
alg = job["algorithm"]
rows = []
for k, steps in enumerate(evals):
    rate = round(final_rate * (k + 1) / len(evals), 6) if by_repr else min(1.0, 0.1 * (k + 1))
    updates = steps // alg["train_freq"] * alg["gradient_steps"]
    rows.append({**job, "env_steps": steps, "updates": updates, "success_rate": rate, "mean_reward": -1.0 + rate,
                 "mean_final_angle": 1.0, "wall_seconds": 0.1})
    emit("eval", env_steps=steps, success_rate=rate)
with open(out / CONTRACT["files"]["eval"], "w") as f:
    f.write(",".join(EVAL_COLUMNS) + "\n")
    for r in rows:
        f.write(",".join(str(r[c]) for c in EVAL_COLUMNS) + "\n")
summary = {**job, "schema_version": CONTRACT["metrics_schema_version"], "evaluations": len(rows),
           "final_success_rate": rows[-1]["success_rate"], "final_mean_reward": rows[-1]["mean_reward"],
           "final_mean_final_angle": 1.0, "train_seconds": 1.0, "rollout_seconds": 0.5, "eval_seconds": 0.1,
           "checkpoint_seconds": 0.0, "wall_seconds": float(os.environ.get("FAKE_WORKER_WALL", "2.0")), "torch_threads": 1}
if os.environ.get("FAKE_WORKER_CPU_SECONDS"):
    summary["cpu_seconds"] = float(os.environ["FAKE_WORKER_CPU_SECONDS"])
if by_repr:
    train, rollout = TIMES[job["action_repr"]]
    spread = 1.0 + 0.1 * (job["seed"] % 3 - 1)
    summary.update(train_seconds=round(train * spread, 4), rollout_seconds=round(rollout * spread, 4))
with open(out / "summary.csv", "w") as f:
    f.write(",".join(summary_cols) + "\n" + ",".join(str(summary[c]) for c in summary_cols) + "\n")
def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines() if Path("/proc/cpuinfo").exists() else []:
        key, _, value = line.partition(":")
        if key.strip() == "model name":
            return " ".join(value.split()) or "unknown"
    return "unknown"


machine = {"hostname": "fake-host", "processor": "fake-cpu", "cpu_affinity": sorted(os.sched_getaffinity(0)),
           "cpu_model": os.environ.get("FAKE_WORKER_CPU_MODEL") or cpu_model()}
extra = {"cpu_seconds": summary["cpu_seconds"]} if "cpu_seconds" in summary else {}
(out / "result.json").write_text(json.dumps({**{c: summary[c] for c in summary_cols}, **extra, "machine": machine}))
time.sleep(float(os.environ.get("FAKE_WORKER_SLEEP", "0")))  # a job that takes a while (concurrency tests)
(out / "fake_span").write_text(f"{T0} {time.time()}")  # when it ran, for the concurrency tests
if mode == "drop_last_row":
    text = (out / "eval.csv").read_text().splitlines(keepends=True)
    (out / "eval.csv").write_text("".join(text[:-1]))
if mode == "leave_child":
    import subprocess

    child = subprocess.Popen(["sleep", "300"])  # inherits stdout and stderr: lierl's pipes stay open
    (out / "fake_child").write_text(str(child.pid))
(out / "DONE").write_text(job["job_id"] + "\n")
emit("done")
if mode == "done_then_crash":
    sys.exit(1)
if mode == "done_then_hang":
    time.sleep(60)
