"""What the benchmarks' tables rest on (`benchmarks/bench_common.py`): the runs compared in one table take
turns on the cores, each one's time is the time it was let run, and each table goes into the folder of
the kind of CPU it measured."""

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import bench_common  # noqa: E402

BUSY = """
import time
start = time.process_time()
while time.process_time() - start < {cpu}:
    pass
print(round(time.process_time() - start, 3))
"""


def test_runs_side_by_side_take_turns_and_each_is_timed_by_its_own_turns():
    cpu = 0.6
    commands = [[sys.executable, "-c", BUSY.format(cpu=cpu)] for _ in range(2)]
    commands.append([sys.executable, "-c", "import sys; sys.exit(3)"])  # a failing run is reported, not hidden
    start = time.perf_counter()
    runs = bench_common.side_by_side(commands, dict(os.environ), slice_seconds=0.1)
    elapsed = time.perf_counter() - start
    assert [r["returncode"] for r in runs] == [0, 0, 3]
    for run in runs[:2]:
        assert float(run["stdout"]) >= cpu
        assert run["active_seconds"] >= cpu  # a busy run needs at least its CPU time of turns
    # One at a time: the two busy runs' CPU seconds do not overlap (two cores would finish them in ~0.6 s),
    # and the turns add up to the elapsed time.
    assert elapsed >= 2 * cpu
    assert sum(r["active_seconds"] for r in runs) == __import__("pytest").approx(elapsed, abs=0.5)


def test_a_table_goes_to_its_kind_of_cpu():
    xeon = {"cpu_model": "Intel(R) Xeon(R) Platinum 8488C", "cpu_flags": ["amx_bf16", "amx_tile", "avx512_bf16", "avx512f", "avx2", "fma"]}
    zen5 = {"cpu_model": "AMD EPYC", "cpu_flags": ["avx512_bf16", "avx512f", "avx2", "fma"]}
    zen2 = {"cpu_model": "AMD EPYC 7B12", "cpu_flags": ["avx2", "fma"]}
    assert bench_common.kind_of(xeon, {"torch": "AVX512"}) == "intel-avx512-amx"
    assert bench_common.kind_of(zen5, {"torch": "AVX512"}) == "amd-avx512-bf16"
    assert bench_common.kind_of(zen2, {"torch": "AVX2"}) == "amd-avx2"
    # Held to AVX2 kernels, the Zen 5 runs the AVX2 EPYC's kernels: its tables go beside that one's.
    held = {"torch": "AVX2", "ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"}
    assert bench_common.kind_of(zen5, held) == "amd-avx2"


def test_write_table_writes_into_the_kind_folder_with_the_machine_line(tmp_path, capsys):
    bench_common.write_table(tmp_path / "example.md", "# A table\n")
    path = tmp_path / bench_common.kind() / "example.md"
    text = path.read_text()
    assert text.startswith("# A table\n") and "\nMachine: " in text and "kernels" in text
    assert not (tmp_path / "example.md").exists()
