"""What every benchmark table says of the machine it was measured on, and how the table is written.

One owner for both: each `bench_*.py` hands its text to `write_table`, which writes it into the folder
of this kind of CPU (results/<kind>/, `kind`) and ends it with the machine's
line — the CPU's model and matrix units as a job's result.json records them (`lierl_worker.provenance.cpu`),
so a table read later says which kind of CPU its seconds are of (a float32 update takes about 3.7× as
long on an AVX2-only AMD EPYC as on an AVX-512 Intel Xeon with AMX, and bfloat16 does not run there).
"""

from __future__ import annotations

import os
import platform
from pathlib import Path


def machine() -> str:
    """"AMD EPYC (avx2, fma), 2 logical CPUs, 2 in this process's CPU mask, torch's AVX2 kernels, load
    average 0.3 when written, Python 3.11.7", with the kernel limits where set (docs/performance.md)."""
    from lierl_worker.provenance import cpu, kernels  # here: importing the worker imports torch, after the measurements

    record = cpu()
    units = ", ".join(record["cpu_flags"]) or "no AVX2"
    mask = len(os.sched_getaffinity(0))
    load = os.getloadavg()[0]  # other work on the cores slows every row: compare within one table
    used = kernels()
    limits = [f"{k}={v}" for k, v in used.items() if k != "torch"]
    held = f", held by {' '.join(limits)}" if limits else ""
    return (f"{record['cpu_model']} ({units}), {os.cpu_count()} logical CPUs, {mask} in this process's CPU mask, "
            f"torch's {used['torch']} kernels{held}, load average {load:.1f} when written, "
            f"Python {platform.python_version()}")


def kind() -> str:
    """The kind of CPU a table's seconds are of, as its folder under results/ names it: the vendor, the
    kernels torch runs (held or not) and the matrix units oneDNN may use — "intel-avx512-amx",
    "amd-avx512-bf16", "amd-avx2" (an AVX2-only AMD EPYC, or an AVX-512 one held to AVX2 kernels: the
    same MKL, oneDNN and torch kernels, docs/performance.md)."""
    from lierl_worker.provenance import cpu, kernels

    return kind_of(cpu(), kernels())


def kind_of(record: dict, used: dict) -> str:
    """`kind` from a CPU record (`provenance.cpu`) and the kernels in use (`provenance.kernels`)."""
    model = record["cpu_model"].lower()
    vendor = "intel" if "intel" in model else "amd" if "amd" in model else "other"
    capability = used["torch"].lower()
    held = "ONEDNN_MAX_CPU_ISA" in used
    units = "" if held or capability == "avx2" else "-amx" if "amx_bf16" in record["cpu_flags"] else (
        "-bf16" if "avx512_bf16" in record["cpu_flags"] else "")
    return f"{vendor}-{capability}{units}"


def write_table(out: Path, text: str) -> None:
    """Write `text` (Markdown) as `out`'s file name in the folder of this kind of CPU (`kind`) beside
    `out`, ended by the machine's line, and print it."""
    text = text.rstrip("\n") + f"\n\nMachine: {machine()}.\n"
    path = out.parent / kind() / out.name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(text)
    print(f"written to {path}")


def side_by_side(commands: list[list[str]], env: dict, slice_seconds: float = 5.0) -> list[dict]:
    """Run `commands` as processes on the same cores, taking turns: one runs for `slice_seconds` while the
    others are stopped (SIGSTOP), round robin until every one has exited. So runs compared in one table
    share the machine's slow and fast minutes alike (on a shared machine the speed drifts by a third within
    an hour, which a comparison of runs one after the other reads as a difference between them). Returns,
    per command, its exit code, stdout, stderr and ``active_seconds``: the wall time it was let run, its
    wall time had it run alone. A process's own timers count its stopped turns too."""
    import signal
    import subprocess
    import tempfile
    import time

    runs = []
    for command in commands:
        out, err = tempfile.TemporaryFile(), tempfile.TemporaryFile()
        process = subprocess.Popen(command, stdout=out, stderr=err, env=env)
        process.send_signal(signal.SIGSTOP)
        runs.append({"process": process, "out": out, "err": err, "active_seconds": 0.0})
    while any(run["process"].poll() is None for run in runs):
        for run in runs:
            process = run["process"]
            if process.poll() is not None:
                continue
            start = time.perf_counter()
            process.send_signal(signal.SIGCONT)
            try:
                process.wait(timeout=slice_seconds)
            except subprocess.TimeoutExpired:
                process.send_signal(signal.SIGSTOP)
            run["active_seconds"] += time.perf_counter() - start
    results = []
    for run in runs:
        run["out"].seek(0)
        run["err"].seek(0)
        results.append({"returncode": run["process"].returncode, "stdout": run["out"].read().decode(),
                        "stderr": run["err"].read().decode(), "active_seconds": run["active_seconds"]})
    return results
