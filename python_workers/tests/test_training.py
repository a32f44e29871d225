"""The worker end to end on task A: a short run learns, and writes its metrics and DONE last."""

import copy
import csv
import json
import os
import subprocess
import sys

import pytest

from lierl_worker import fused

from test_job import VALID


def run_worker(tmp_path, **changes):
    job = copy.deepcopy(VALID)
    job["action_repr"] = "tangent"
    for key, value in changes.items():
        section, _, field = key.partition("__")
        if field:
            job[section][field] = value
        else:
            job[section] = value
    path = tmp_path / "job.json"
    path.write_text(json.dumps(job))
    done = subprocess.run(
        [sys.executable, "-m", "lierl_worker", "run", "--job", str(path)], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    return job, done


def test_a_short_run_learns_and_writes_its_metrics(tmp_path):
    # About 15 s on 2 free cores: 25,600 env steps, 1,280 gradient steps of batch 256 on 2×256 networks.
    job, done = run_worker(
        tmp_path, total_steps=25600, algorithm__buffer_size=25600,
        algorithm__net_arch=[256, 256], algorithm__gradient_steps=80, eval__every=3200, eval__episodes=64,
    )
    with open(tmp_path / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    # The untrained policy at step 0, then every 3,200 steps after that step's training call.
    assert [int(r["env_steps"]) for r in rows] == list(range(0, 25601, 3200))
    assert [int(r["updates"]) for r in rows] == [k // 1600 * 80 for k in range(0, 25601, 3200)]
    first, last = float(rows[0]["mean_final_angle"]), float(rows[-1]["mean_final_angle"])
    # Untrained, the final angle to a uniform goal averages π/2 + 2/π ≈ 2.2 rad; learning pulls it down.
    assert first > 1.8, rows[0]
    # Measured over seeds 0-2 at this budget: 2.0-2.2 rad untrained, 1.5-1.8 at the end (one seed is noisy).
    assert last < 1.8 and first - last > 0.3, f"no learning: mean final angle {first:.2f} → {last:.2f} rad"
    assert float(rows[-1]["mean_reward"]) >= float(rows[0]["mean_reward"])
    assert (tmp_path / "DONE").read_text().strip() == job["job_id"]
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["evaluations"] == 9 and result["total_steps"] == 25600
    assert result["train_seconds"] > result["rollout_seconds"] > 0
    assert result["packages"]["stable-baselines3"] == "2.9.2" and "lierl-orientation" in result["packages"]
    events = [json.loads(line)["event"] for line in done.stdout.splitlines()]
    assert events[0] == "start" and events[-1] == "done" and events.count("eval") == 9
    # Every file's columns are the contract's (src/contract.rs, read from job_schema.json), in its order.
    from lierl_worker import contract

    for name, columns in [("eval", contract.EVAL_COLUMNS), ("summary", contract.SUMMARY_COLUMNS), ("train", contract.TRAIN_COLUMNS)]:
        header = (tmp_path / contract.FILES[name]).read_text().splitlines()[0].split(",")
        assert header == columns, name
    with open(tmp_path / contract.FILES["train"]) as f:
        train = list(csv.DictReader(f))
    # A row per training call (16 of them), each a mean over its 80 gradient steps: losses finite,
    # the saturated fraction a fraction, the norms before clipping positive.
    assert [int(r["env_steps"]) for r in train] == list(range(1600, 25601, 1600))
    assert [int(r["updates"]) for r in train] == [80 * k for k in range(1, 17)]
    for r in train:
        assert 0.0 <= float(r["action_saturated"]) <= 1.0 and 0.0 < float(r["action_abs_mean"]) <= 1.0
        assert float(r["critic_loss"]) >= 0.0 and float(r["critic_grad_norm"]) > 0.0 and float(r["actor_grad_norm"]) > 0.0
    assert (tmp_path / "policy" / "final.pt").is_file()


PAGE_FAULTS = r"""
import resource, sys
import torch
if sys.argv[1] == "kept":
    from lierl_worker.train import keep_freed_memory
    assert keep_freed_memory()
x = torch.randn(4096, 256)
def update():  # what an update's activations do: allocate, use and free 4 MB buffers
    buffers = [torch.relu(x) for _ in range(8)]
    del buffers
update()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
counts = []
for rounds in (20, 40):
    for _ in range(rounds):
        update()
    counts.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(*counts)
"""


def test_the_worker_keeps_freed_activation_memory_instead_of_page_faulting_it_back():
    faults = {
        mode: [int(n) for n in subprocess.run([sys.executable, "-c", PAGE_FAULTS, mode], capture_output=True, text=True,
                                              check=True).stdout.split()]
        for mode in ("default", "kept")
    }
    # Rounds of 8 freed 4 MB buffers (1,024 pages each), counted after 20 and after 60 rounds. Kept, the
    # heap grows once and is reused: less than one round's buffers in all (measured 0–6,144 pages), and
    # nothing more from round 20 to 60. glibc's defaults fault pages back every round or not, depending on
    # where its dynamic thresholds settle (measured 16,000–490,000 pages), so only the kept side is asserted.
    after_20, after_60 = faults["kept"]
    assert after_60 <= 8 * 1024, faults
    assert after_60 - after_20 <= 1024, faults

def run_on_cores(job_file, cores: int = 1, env=None):
    """The worker on `job_file`, pinned to the first `cores` cores of this process's mask (torch then
    takes as many threads: the cores in its mask), with `env` added to its environment. Every committed
    job ran on one core."""
    available = sorted(os.sched_getaffinity(0))
    if len(available) < cores:
        pytest.skip(f"needs {cores} cores in the CPU mask, this process has {len(available)}")
    mask = set(available[:cores])
    done = subprocess.run(
        [sys.executable, "-m", "lierl_worker", "run", "--job", str(job_file)], capture_output=True,
        text=True, timeout=900, preexec_fn=lambda: os.sched_setaffinity(0, mask),
        env={**os.environ, "OMP_NUM_THREADS": str(cores), **(env or {})},
    )
    assert done.returncode == 0, done.stderr
    assert json.loads((job_file.parent / "result.json").read_text())["torch_threads"] == cores
    return done


def same_cpu_kind_as(committed) -> bool:
    """Whether this CPU runs the float32 kernels the committed job ran with. Its result.json names the CPU's
    matrix units since 2026-12-16; every job committed before ran on the development machine's Intel Xeon
    (AVX-512, AMX-BF16). Another kind (an AVX2-only AMD EPYC) rounds the same products differently in the
    last bits — the untrained policy's mean final angle 2.2653365195 against 2.2653364734 — and over
    hundreds of updates the runs part: a job re-runs to its numbers on the kind of CPU that made it."""
    from lierl_worker.provenance import cpu

    from lierl_worker.provenance import kernels

    here = set(cpu()["cpu_flags"])
    result = json.loads((committed / "result.json").read_text())
    if result.get("segments"):  # every part of the run (since 2026-12-17): all of them on this kind
        # and, where a part recorded them, with this process's kernels (a CPU held to another's is that one)
        return all(s["cpu_flags"] is not None and set(s["cpu_flags"]) == here and s.get("cpu_kernels", kernels()) == kernels()
                   for s in result["segments"])
    recorded = result.get("machine", {}).get("cpu_flags")
    if recorded is None:
        return "avx512f" in here and "amx_bf16" in here
    return set(recorded) == here


def test_a_committed_schema_1_job_reruns_to_its_committed_numbers(tmp_path):
    """The reproduction's jobs were made under job schema 1; their job files, run by today's worker,
    give the committed evaluations to the last digit (on one thread, as they ran: provenance.json)."""
    from pathlib import Path

    committed = Path(__file__).resolve().parents[2] / "experiments/results/quick_direct/direct/tangent/tangent/seed-0"
    assert json.loads((committed / "provenance.json").read_text())["cores"] == [1]  # one core, one torch thread
    if not same_cpu_kind_as(committed):
        pytest.skip("the committed job ran on another kind of CPU (an AVX-512 Intel Xeon): its float32 kernels round "
                    "differently, so its numbers are not this CPU's to the last digit (same_cpu_kind_as); the "
                    "paper-scale test below checks what does carry over")
    (tmp_path / "job.json").write_text((committed / "job.json").read_text())
    run_on_cores(tmp_path / "job.json")

    def metrics(path):
        with open(path) as f:
            return [{k: r[k] for k in ("env_steps", "success_rate", "mean_reward", "mean_final_angle")} for r in csv.DictReader(f)]

    assert metrics(tmp_path / "eval.csv") == metrics(committed / "eval.csv")


def first_evaluations(path, upto: int = 6400):
    """An eval.csv's rows up to `upto` env steps: the values a re-run of a committed job must give."""
    with open(path) as f:
        keys = ("env_steps", "updates", "success_rate", "mean_reward", "mean_final_angle")
        return [{k: r[k] for k in keys} for r in csv.DictReader(f) if int(r["env_steps"]) <= upto]


@pytest.mark.parametrize("cores", [1, 2])
@pytest.mark.parametrize("job", [
    "study_direct/direct/tangent/tangent/seed-0",  # the paper-scale study: float32, on the Intel Xeon
    "study_direct/direct/quat_plus/tangent/seed-2",  # the same study on the AMD EPYC (AVX2 only), resumed once
    "study_direct_td3/direct/quat/rm/seed-0",  # the TD3 cross-check (two critics, delayed actor): RM actions, AMD EPYC
    # its bfloat16 comparison: another head and action map
    pytest.param("precision_direct/direct/matrix/matrix/seed-1", marks=pytest.mark.skipif(not fused.cpu_matmul(), reason=fused.NO_CPU_MATMUL)),
])
def test_a_committed_paper_scale_job_reruns_to_its_committed_numbers(tmp_path, job, cores):
    """A committed job of the paper-scale study, run from its own job file by today's worker, gives the
    committed evaluations to the last digit — here its first 6,400 env steps (4 training calls, 160
    gradient updates of batch 4,096), the job file's total_steps shortened and nothing else changed (the
    buffer size and every schedule before it are the same). It ran on one core (one torch thread); on
    two cores (two torch threads) the weight gradients still sum on one (`lierl_worker.reproducible`),
    so the numbers are the same — before that they were not (mean final angle 2.3338 against 2.2899)."""
    from pathlib import Path

    committed = Path(__file__).resolve().parents[2] / "experiments/results" / job
    assert json.loads((committed / "provenance.json").read_text())["cores"] in ([0], [1])  # one core, one torch thread
    settings = json.loads((committed / "job.json").read_text())
    settings["total_steps"] = 6400
    (tmp_path / "job.json").write_text(json.dumps(settings))
    done = run_on_cores(tmp_path / "job.json", cores)
    # Shortened, the file no longer holds its job_id's settings: it runs, and the worker says so.
    assert f"not to its job_id {settings['job_id']}: it was edited after lierl wrote it" in done.stderr, done.stderr

    rerun, original = first_evaluations(tmp_path / "eval.csv"), first_evaluations(committed / "eval.csv")
    assert [r["env_steps"] for r in rerun] == ["0", "6400"]
    if same_cpu_kind_as(committed):
        assert rerun == original
    else:
        # Another kind of CPU: the same schedule, and the untrained policy (the same weights, envs and
        # evaluation seeds) evaluates alike but for float32 rounding; after 160 updates the runs part.
        assert [(r["env_steps"], r["updates"]) for r in rerun] == [(r["env_steps"], r["updates"]) for r in original]
        (a, b) = (rerun[0], original[0])
        assert (a["success_rate"], a["mean_reward"]) == (b["success_rate"], b["mean_reward"])
        assert float(a["mean_final_angle"]) == pytest.approx(float(b["mean_final_angle"]), rel=1e-6)


# Torch's, oneDNN's and MKL's kernels held to AVX2 (docs/performance.md, "Another CPU's numbers, here").
AVX2_KERNELS = {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"}


@pytest.mark.parametrize("job", [
    "study_direct/direct/quat_plus/tangent/seed-2",  # the study on the AVX2-only AMD EPYC
    "study_direct_time_avx2/direct/tangent/tangent/seed-0",  # the time table's twin there
])
def test_an_avx2_machines_job_reruns_on_an_amd_cpu_to_its_numbers_with_avx2_kernels(tmp_path, job):
    """A job committed from an AVX2-only AMD EPYC re-runs to its digits on another AMD CPU with AVX2, an
    AVX-512 one included, once torch, oneDNN and MKL are held to their AVX2 kernels: its first 6,400 env
    steps (160 updates) as the paper-scale test above, every evaluation value the same. Measured on an
    AVX-512 AMD EPYC (Zen 5) to 32,000 env steps; Intel CPUs are not checked (MKL picks its code path by
    vendor), so the test runs on AMD CPUs only."""
    from pathlib import Path

    from lierl_worker.provenance import cpu

    committed = Path(__file__).resolve().parents[2] / "experiments/results" / job
    result = json.loads((committed / "result.json").read_text())
    for part in result.get("segments") or [result["machine"]]:
        assert "avx2" in part["cpu_flags"] and "avx512f" not in part["cpu_flags"], f"{job} ran on an AVX2-only CPU"
    here = cpu()
    if "avx2" not in here["cpu_flags"] or "AMD" not in (here["cpu_model"] or ""):
        pytest.skip(f"needs an AMD CPU with AVX2 (this one: {here['cpu_model']}): the AVX2 kernels' numbers were "
                    "checked against an AVX2-only AMD EPYC's on AMD CPUs only")
    settings = json.loads((committed / "job.json").read_text())
    settings["total_steps"] = 6400
    (tmp_path / "job.json").write_text(json.dumps(settings))
    run_on_cores(tmp_path / "job.json", 1, env=AVX2_KERNELS)

    rerun, original = first_evaluations(tmp_path / "eval.csv"), first_evaluations(committed / "eval.csv")
    assert [r["env_steps"] for r in rerun] == ["0", "6400"]
    assert rerun == original
