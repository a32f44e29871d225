"""What every benchmark table says of the machine it was measured on, and how the table is written.

One owner for both: each `bench_*.py` hands its text to `write_table`, which ends it with the machine's
line — the CPU's model and matrix units as a job's result.json records them (`lierl_worker.provenance.cpu`),
so a table read later says which kind of CPU its seconds are of (a float32 update takes about 3.7× as
long on an AVX2-only AMD EPYC as on an AVX-512 Intel Xeon with AMX, and bfloat16 does not run there).
"""

from __future__ import annotations

import os
import platform
from pathlib import Path


def machine() -> str:
    """"AMD EPYC (avx2, fma), 2 logical CPUs, 2 in this process's CPU mask, load average 0.3 when written,
    Python 3.11.7"."""
    from lierl_worker.provenance import cpu  # here: importing the worker imports torch, after the measurements

    record = cpu()
    units = ", ".join(record["cpu_flags"]) or "no AVX2"
    mask = len(os.sched_getaffinity(0))
    load = os.getloadavg()[0]  # other work on the cores slows every row: compare within one table
    return (f"{record['cpu_model']} ({units}), {os.cpu_count()} logical CPUs, {mask} in this process's CPU mask, "
            f"load average {load:.1f} when written, Python {platform.python_version()}")


def write_table(out: Path, text: str) -> None:
    """Write `text` (Markdown) to `out`, ended by the machine's line, and print it."""
    text = text.rstrip("\n") + f"\n\nMachine: {machine()}.\n"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
