"""Checkpoints: a worker killed mid-run and started again on its job ends exactly as an uninterrupted run."""

import copy
import csv
import json
import os
import signal
import subprocess
import sys

import pytest
import torch

from lierl_worker import checkpoint, provenance
from lierl_worker.job import JobError, parse
from test_job import VALID, with_change

# Small and quick (a few seconds a run on 2 cores): 8 envs, a training call every 160 env steps.
# Training starts once every env finished an episode (HER samples from finished ones only).
# A checkpoint every 2,500 env steps falls at the end of the interval at 2,560, in the middle of
# every env's 7th episode (2,560 / 8 = 320 steps, episodes of 50), and is the run's only one.
SMALL = {
    "total_steps": 4800,
    "algorithm": {"n_envs": 8, "train_freq": 160, "gradient_steps": 10, "batch_size": 64, "learning_starts": 400,
                  "net_arch": [32, 32], "buffer_size": 4800},
    "eval": {"every": 800, "episodes": 16},
    "checkpoint": {"every": 2500},
}
EVALS = [0, *range(800, 4801, 800)]  # the untrained policy first
CHECKPOINT_AT = 2560


def small_job(tmp_path, name, algorithm="ddpg", task="direct", **checkpoint_table):
    job = copy.deepcopy(VALID)
    job["action_repr"] = "tangent"
    for key, value in SMALL.items():
        if isinstance(value, dict):
            job[key].update(value)
        else:
            job[key] = value
    job["algorithm"]["name"] = algorithm
    if task == "pickplace":  # 100-step episodes, the expert acting half of them
        job["task"] = "pickplace"
        job["algorithm"].update(learning_starts=800, gamma=0.99, expert_fraction=0.5)
        job["env"].update(episode_steps=100, max_angle=0.2 * 3.141592653589793)
    job["checkpoint"].update(checkpoint_table)
    directory = tmp_path / name
    directory.mkdir()
    (directory / "job.json").write_text(json.dumps(job))
    return directory


def command(directory):
    return [sys.executable, "-m", "lierl_worker", "run", "--job", str(directory / "job.json")]


def run_to_end(directory):
    done = subprocess.run(command(directory), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return [json.loads(line) for line in done.stdout.splitlines()]


def eval_rows(directory):
    with open(directory / "eval.csv", newline="") as f:
        return list(csv.DictReader(f))


def without_wall(rows):
    return [{k: v for k, v in row.items() if k != "wall_seconds"} for row in rows]


METRICS = ("total_steps", "evaluations", "final_success_rate", "final_mean_reward", "final_mean_final_angle")


def kill_past_the_checkpoint(directory):
    """Run the job and SIGKILL it at its 3,200-step evaluation, after the checkpoint at 2,560."""
    with open(directory / "stderr.log", "w") as stderr:
        worker = subprocess.Popen(command(directory), stdout=subprocess.PIPE, stderr=stderr, text=True)
        events = []
        for line in worker.stdout:
            events.append(json.loads(line))
            if events[-1]["event"] == "eval" and events[-1]["env_steps"] == 3200:
                worker.send_signal(signal.SIGKILL)
                break
        worker.wait(timeout=60)
        worker.stdout.close()
    assert worker.returncode == -signal.SIGKILL
    return events


@pytest.mark.parametrize("damage", ["truncated", "flipped", "missing"])
def test_a_damaged_replay_buffer_is_found_and_the_run_starts_over_to_the_same_numbers(tmp_path, damage):
    """state.pt records the buffer's size and SHA-256: a buffer damaged after the checkpoint was written
    is not restored from (a torn pickle would fail every retry, a silently altered one change the run)."""
    reference = small_job(tmp_path, "reference", every=0)
    run_to_end(reference)
    damaged = small_job(tmp_path, "damaged")
    kill_past_the_checkpoint(damaged)
    buffer = damaged / "checkpoint" / f"step-{CHECKPOINT_AT}" / checkpoint.BUFFER_FILE
    data = buffer.read_bytes()
    if damage == "truncated":
        buffer.write_bytes(data[: len(data) // 2])
    elif damage == "flipped":  # same size, one byte changed
        buffer.write_bytes(data[:100] + bytes([data[100] ^ 0xFF]) + data[101:])
    else:
        buffer.unlink()
    done = subprocess.run(command(damaged), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "replay buffer replay_buffer.pkl" in done.stderr and "starting over" in done.stderr, done.stderr
    events = [json.loads(line) for line in done.stdout.splitlines()]
    assert events[0]["event"] == "start" and events[0]["resumed_from"] == 0
    # Started over, so it ends as the uninterrupted run: every evaluation to the last digit.
    assert without_wall(eval_rows(damaged)) == without_wall(eval_rows(reference))


@pytest.mark.parametrize("algorithm", ["ddpg", "td3"])
def test_a_killed_run_resumes_from_its_checkpoint_and_ends_as_an_uninterrupted_run(tmp_path, algorithm):
    # The reference never checkpoints: saving must not change the run either.
    reference = small_job(tmp_path, "reference", algorithm, every=0)
    run_to_end(reference)
    assert not (reference / "checkpoint").exists()

    killed = small_job(tmp_path, "killed", algorithm)
    events = kill_past_the_checkpoint(killed)  # with an evaluation row written after the checkpoint
    assert [e["env_steps"] for e in events if e["event"] == "checkpoint"] == [CHECKPOINT_AT]
    assert not (killed / "DONE").exists()
    assert [int(r["env_steps"]) for r in eval_rows(killed)] == [0, 800, 1600, 2400, 3200]
    assert [p.name for p in (killed / "checkpoint").iterdir()] == [f"step-{CHECKPOINT_AT}"]

    events = run_to_end(killed)
    assert events[0]["event"] == "start" and events[0]["resumed_from"] == CHECKPOINT_AT
    # Evaluated again from the checkpoint on: 2,400 was before it, so the first is 3,200.
    assert [e["env_steps"] for e in events if e["event"] == "eval"] == [3200, 4000, 4800]
    rows = eval_rows(killed)
    assert [int(r["env_steps"]) for r in rows] == EVALS  # none lost, none duplicated
    # Exact: every evaluation and total equals the uninterrupted run's, to the last digit.
    assert without_wall(rows) == without_wall(eval_rows(reference))
    result, expected = (json.loads((d / "result.json").read_text()) for d in (killed, reference))
    assert {k: result[k] for k in METRICS} == {k: expected[k] for k in METRICS}
    assert result["total_steps"] == 4800 and result["evaluations"] == len(EVALS)
    assert result["resumed_from"] == [CHECKPOINT_AT] and expected["resumed_from"] == []
    here = provenance.here()
    assert result["segments"] == [{"from_env_steps": 0, **here}, {"from_env_steps": CHECKPOINT_AT, **here}]
    assert expected["segments"] == [{"from_env_steps": 0, **here}]
    assert result["checkpoint_seconds"] > 0 and expected["checkpoint_seconds"] == 0
    # CPU seconds over the same span as the wall seconds, carried across the resume: at most the
    # wall time on every thread the run had.
    for r in (result, expected):
        assert 0 < r["cpu_seconds"] <= r["wall_seconds"] * r["torch_threads"] * 1.05 + 0.5, r
    # DONE last, then the checkpoint goes.
    assert (killed / "DONE").read_text().strip() == VALID["job_id"]
    assert not (killed / "checkpoint").exists()


def rewrite_progress(directory, change):
    """Edit the progress the job's one checkpoint holds, as another machine's worker would have written it."""
    (state_file,) = (directory / "checkpoint").glob(f"step-*/{checkpoint.STATE_FILE}")
    state = torch.load(state_file, map_location="cpu", weights_only=False)
    change(state["progress"])
    torch.save(state, state_file)


def test_a_run_resumed_on_another_kind_of_cpu_says_so_and_records_each_parts_cpu(tmp_path):
    """A sweep stopped on one machine goes on on another: the run resumes (its numbers are still a run
    of the job), warns that it is no longer one CPU's run to the last digit, with the fix, and
    result.json's segments names the CPU of each part. A checkpoint from before the record (no
    segments) resumes without the warning, its first part's CPU unknown."""
    here = provenance.here()
    elsewhere = {"from_env_steps": 0, "cpu_model": "Intel(R) Xeon(R) Processor", "cpu_flags": ["avx512f", "amx_bf16"]}
    if (elsewhere["cpu_model"], elsewhere["cpu_flags"]) == (here["cpu_model"], here["cpu_flags"]):
        elsewhere["cpu_model"] = "Another CPU"
    moved = small_job(tmp_path, "moved")
    kill_past_the_checkpoint(moved)
    rewrite_progress(moved, lambda progress: progress.update(segments=[elsewhere]))
    done = subprocess.run(command(moved), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"resumes at {CHECKPOINT_AT:,} env steps on {here['cpu_model']}" in done.stderr, done.stderr
    assert f"its checkpoint was made on {elsewhere['cpu_model']} (avx512f, amx_bf16)" in done.stderr, done.stderr
    assert f"delete {moved / 'checkpoint'} and run it again" in done.stderr, done.stderr
    warnings = [e for e in map(json.loads, done.stdout.splitlines()) if e["event"] == "warning"]
    assert len(warnings) == 1 and warnings[0]["message"].startswith(f"resumes at {CHECKPOINT_AT:,} env steps"), warnings
    result = json.loads((moved / "result.json").read_text())
    assert result["segments"] == [elsewhere, {"from_env_steps": CHECKPOINT_AT, **here}]

    old = small_job(tmp_path, "old")
    kill_past_the_checkpoint(old)
    rewrite_progress(old, lambda progress: (progress.pop("segments"), progress["seconds"].pop("cpu")))
    done = subprocess.run(command(old), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "another kind of CPU" not in done.stderr, done.stderr
    result = json.loads((old / "result.json").read_text())
    assert result["segments"] == [{"from_env_steps": 0, "cpu_model": None, "cpu_flags": None},
                                  {"from_env_steps": CHECKPOINT_AT, **here}]
    assert result["cpu_seconds"] is None, "the CPU seconds before an old checkpoint are unknown"


def test_a_resume_with_other_kernels_on_the_same_cpu_says_so(tmp_path, capsys):
    """A part of a run on the same CPU held to other kernels (docs/performance.md) is another kind of
    CPU's part as far as its numbers go: the warning names the kernels. Parts that recorded none (before
    the record) are compared by model and flags alone."""
    from lierl_worker.train import _warn_of_another_cpu

    job = parse(VALID, tmp_path / "job.json")
    here = {"from_env_steps": 0, "cpu_model": "AMD EPYC", "cpu_flags": ["avx512f", "avx2"], "cpu_kernels": {"torch": "AVX512"}}
    held = {**here, "from_env_steps": 1600, "cpu_kernels": {"torch": "AVX2", "ATEN_CPU_CAPABILITY": "avx2"}}
    _warn_of_another_cpu([here, {**here, "from_env_steps": 1600}], job)
    assert capsys.readouterr().err == ""
    _warn_of_another_cpu([here, held], job)
    err = capsys.readouterr().err
    assert "resumes at 1,600 env steps on AMD EPYC (avx512f, avx2; kernels held to ATEN_CPU_CAPABILITY=avx2)" in err, err
    assert "its checkpoint was made on AMD EPYC (avx512f, avx2)" in err, err
    before_the_record = {k: v for k, v in here.items() if k != "cpu_kernels"}
    _warn_of_another_cpu([before_the_record, held], job)
    assert capsys.readouterr().err == ""


def test_the_newest_complete_checkpoint_is_found_and_unfinished_ones_are_removed(tmp_path):
    job = parse(VALID, tmp_path / "job.json")
    base = tmp_path / "checkpoint"
    state = {"format": checkpoint.FORMAT_VERSION, "job_id": job.job_id, "env_steps": 0}
    for name in ("step-1600", "step-3200", "step-4800.tmp"):  # 4800: killed while writing it
        (base / name).mkdir(parents=True)
        torch.save(state, base / name / "state.pt")
    state = checkpoint.find(job)
    assert state["path"] == base / "step-3200"
    assert sorted(p.name for p in base.iterdir()) == ["step-1600", "step-3200"]


@pytest.mark.parametrize("state", [{"format": checkpoint.FORMAT_VERSION, "job_id": "fedcba9876543210"},
                                   {"format": 99, "job_id": VALID["job_id"]}, None])
def test_a_checkpoint_of_another_job_or_format_or_unreadable_is_removed(tmp_path, state, capfd):
    job = parse(VALID, tmp_path / "job.json")
    path = tmp_path / "checkpoint" / "step-1600"
    path.mkdir(parents=True)
    if state is None:
        (path / "state.pt").write_bytes(b"torn")
    else:
        torch.save(state, path / "state.pt")
    assert checkpoint.find(job) is None
    assert not (tmp_path / "checkpoint").exists()
    assert "starting over" in capfd.readouterr().err


@pytest.mark.parametrize(
    "path,value,message",
    [
        ("checkpoint", KeyError, "checkpoint: missing field"),
        ("checkpoint.every", KeyError, "checkpoint.every: missing field"),
        ("checkpoint.every", -1, "checkpoint.every: -1 is out of range (0 to 1000000000000)"),
        ("checkpoint.every", 1.5, "checkpoint.every: expected an integer"),
        ("checkpoint.keep", 2, "checkpoint.keep: unknown field"),
    ],
)
def test_bad_checkpoint_fields_are_named(tmp_path, path, value, message):
    with pytest.raises(JobError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse(with_change(path, value), tmp_path / "job.json")


def test_checkpoints_can_be_turned_off(tmp_path):
    assert parse(with_change("checkpoint.every", 0), tmp_path / "job.json").checkpoint.every == 0


@pytest.mark.parametrize("sig, task", [(signal.SIGTERM, "direct"), (signal.SIGUSR1, "direct"), (signal.SIGTERM, "pickplace")])
def test_a_signalled_run_checkpoints_exits_75_and_resumes_exactly(tmp_path, sig, task):
    """A scheduler's stop request (Slurm's time-limit signal, preemption, Ctrl-C) loses no work; on
    task C also with the expert acting some episodes (its per-env choice is part of the checkpoint)."""
    reference = small_job(tmp_path, "reference", task=task, every=0)
    run_to_end(reference)

    stopped = small_job(tmp_path, "stopped", task=task, every=100_000)  # no regular checkpoint in this run
    with open(stopped / "stderr.log", "w") as stderr:
        worker = subprocess.Popen(command(stopped), stdout=subprocess.PIPE, stderr=stderr, text=True)
        events = []
        for line in worker.stdout:
            events.append(json.loads(line))
            if events[-1]["event"] == "eval" and events[-1]["env_steps"] == 1600:
                worker.send_signal(sig)
        worker.wait(timeout=60)
        worker.stdout.close()
    assert worker.returncode == 75, (stopped / "stderr.log").read_text()
    stop = events[-1]
    assert stop["event"] == "interrupted" and stop["signal"] == sig.name and stop["checkpointed"] is True
    assert 1600 <= stop["env_steps"] < 4800
    assert [e["env_steps"] for e in events if e["event"] == "checkpoint"] == [stop["env_steps"]]
    assert not (stopped / "DONE").exists()

    events = run_to_end(stopped)
    assert events[0]["resumed_from"] == stop["env_steps"]
    assert without_wall(eval_rows(stopped)) == without_wall(eval_rows(reference))
    result = json.loads((stopped / "result.json").read_text())
    assert result["resumed_from"] == [stop["env_steps"]] and result["total_steps"] == 4800


def test_a_run_killed_on_one_core_and_resumed_on_two_ends_as_the_uninterrupted_one_core_run(tmp_path):
    """A sweep continued on another machine may give its worker more cores (more torch threads): the
    resumed run still ends with the uninterrupted run's numbers, to the last digit, because the
    products that sum over a batch run on one thread (`lierl_worker.reproducible`). Batch 1,024 and
    256-wide layers, so that MKL would split those sums between two threads."""
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        pytest.skip(f"needs 2 cores in the CPU mask, this process has {len(cores)}")

    def pinned(n):
        return {"preexec_fn": lambda: os.sched_setaffinity(0, set(cores[:n])), "env": {**os.environ, "OMP_NUM_THREADS": str(n)}}

    def wide(name, **checkpoint_table):
        directory = small_job(tmp_path, name, **checkpoint_table)
        job = json.loads((directory / "job.json").read_text())
        job["algorithm"].update(batch_size=1024, net_arch=[256, 256])
        (directory / "job.json").write_text(json.dumps(job))
        return directory

    reference = wide("reference", every=0)
    done = subprocess.run(command(reference), capture_output=True, text=True, timeout=300, **pinned(1))
    assert done.returncode == 0, done.stderr

    killed = wide("killed")
    with open(killed / "stderr.log", "w") as stderr:
        worker = subprocess.Popen(command(killed), stdout=subprocess.PIPE, stderr=stderr, text=True, **pinned(1))
        for line in worker.stdout:
            if json.loads(line)["event"] == "eval" and json.loads(line)["env_steps"] == 3200:
                worker.send_signal(signal.SIGKILL)
                break
        worker.wait(timeout=60)
        worker.stdout.close()
    assert (killed / "checkpoint" / f"step-{CHECKPOINT_AT}").exists()

    done = subprocess.run(command(killed), capture_output=True, text=True, timeout=300, **pinned(2))
    assert done.returncode == 0, done.stderr
    result, expected = (json.loads((d / "result.json").read_text()) for d in (killed, reference))
    assert (result["torch_threads"], expected["torch_threads"]) == (2, 1)
    assert result["resumed_from"] == [CHECKPOINT_AT]
    assert without_wall(eval_rows(killed)) == without_wall(eval_rows(reference))
    assert {k: result[k] for k in METRICS} == {k: expected[k] for k in METRICS}
