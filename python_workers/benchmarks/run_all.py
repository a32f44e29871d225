"""`make bench`: run every benchmark in this folder, each writing its table under results/."""

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent
BENCHMARKS = ["bench_orientation.py", "bench_scheduler.py", "bench_arm.py", "bench_worker.py", "bench_packing.py", "bench_bf16.py", "bench_profile.py", "bench_threads.py", "bench_envs.py", "bench_report.py"]

failed = [b for b in BENCHMARKS if subprocess.call([sys.executable, str(HERE / b)]) != 0]
if failed:
    sys.exit(f"benchmarks failed: {', '.join(failed)}")
