"""Benchmark: every batched orientation operation of the wheel against scipy's Rotation (and numpy
where scipy has no equivalent), at batch sizes 1, 32, 4,096 and 1,000,000, single thread, side by
side in one process. Writes results/orientation.md and prints it.

Each timing is the median of several repeats of a loop sized to run ~50 ms (at least one call), so
per-call overhead dominates at small batches and throughput at large ones. Both sides include
building their inputs' wrappers (scipy's `Rotation.from_*`), as an RL pipeline would per call.
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import time
from pathlib import Path

import lierl_orientation as lo
import numpy as np
import scipy
from scipy.spatial.transform import Rotation as R

BATCHES = [1, 32, 4096, 1_000_000]

from bench_common import write_table

OUT = Path(__file__).parent / "results" / "orientation.md"


def timeit(fn, budget: float = 0.05, repeats: int = 5) -> float:
    fn()
    start = time.perf_counter()
    fn()
    one = max(time.perf_counter() - start, 1e-7)
    loops = max(1, int(budget / one))
    samples = []
    for _ in range(repeats if one < 0.5 else 2):
        start = time.perf_counter()
        for _ in range(loops):
            fn()
        samples.append((time.perf_counter() - start) / loops)
    return statistics.median(samples)


def numpy_gram_schmidt(a):
    a1, a2 = a[..., 0:3], a[..., 3:6]
    b1 = a1 / np.linalg.norm(a1, axis=-1, keepdims=True)
    b2 = a2 - np.sum(a2 * b1, axis=-1, keepdims=True) * b1
    b2 /= np.linalg.norm(b2, axis=-1, keepdims=True)
    return np.concatenate([b1, b2], axis=-1)


def numpy_svd_projection(m):
    u, _, vt = np.linalg.svd(m.reshape(-1, 3, 3))
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def scipy_tangent_action(q, a, max_angle):
    s = R.from_quat(q)
    desired = s * R.from_rotvec(a * (math.pi / math.sqrt(3)))
    delta = (s.inv() * desired).as_rotvec()
    angle = np.linalg.norm(delta, axis=-1, keepdims=True)
    scale = np.minimum(1.0, max_angle / np.maximum(angle, 1e-12))
    return (s * R.from_rotvec(delta * scale)).as_quat()


def numpy_rm_action(q, a):
    """Parallel transport of (a, 0) from the identity to q on S³, then the sphere exponential at q."""
    v = np.concatenate([a, np.zeros(a.shape[:-1] + (1,))], axis=-1)
    p = np.zeros_like(q)
    p[..., 3] = 1.0
    coef = np.sum(q * v, axis=-1, keepdims=True) / (1.0 + np.sum(p * q, axis=-1, keepdims=True))
    w = v - coef * (p + q)
    n = np.linalg.norm(w, axis=-1, keepdims=True)
    out = q * np.cos(n) + np.where(n > 1e-12, w / np.maximum(n, 1e-12), 0.0) * np.sin(n)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def cases(n: int, rng: np.random.Generator):
    q = lo.random_quat(n, 1)
    q2 = lo.random_quat(n, 2)
    rot = R.from_quat(q)
    m = rot.as_matrix().reshape(n, 9)
    m33 = m.reshape(n, 3, 3)
    tau = rot.as_rotvec()
    eul = rot.as_euler("xyz")
    raw6 = rng.normal(size=(n, 6))
    raw9 = rng.normal(size=(n, 9))
    act3 = rng.uniform(-1, 1, (n, 3))
    ma = 0.1 * math.pi
    return [
        ("quat → matrix", lambda: lo.from_quat(q, "matrix"), lambda: R.from_quat(q).as_matrix()),
        ("matrix → quat", lambda: lo.to_quat(m, "matrix"), lambda: R.from_matrix(m33).as_quat()),
        ("Log (quat → tangent)", lambda: lo.log(q), lambda: R.from_quat(q).as_rotvec()),
        ("Exp (tangent → quat)", lambda: lo.exp(tau), lambda: R.from_rotvec(tau).as_quat()),
        ("quat → euler", lambda: lo.from_quat(q, "euler"), lambda: R.from_quat(q).as_euler("xyz")),
        ("euler → quat", lambda: lo.to_quat(eul, "euler"), lambda: R.from_euler("xyz", eul).as_quat()),
        ("matrix → tangent", lambda: lo.convert(m, "matrix", "tangent"), lambda: R.from_matrix(m33).as_rotvec()),
        ("compose", lambda: lo.compose(q, q2), lambda: (R.from_quat(q) * R.from_quat(q2)).as_quat()),
        ("inverse", lambda: lo.inverse(q), lambda: R.from_quat(q).inv().as_quat()),
        ("distance", lambda: lo.distance(q, q2), lambda: (R.from_quat(q).inv() * R.from_quat(q2)).magnitude()),
        ("random rotations", lambda: lo.random_quat(n, 3), lambda: R.random(n, random_state=3).as_quat()),
        ("tangent action + truncation", lambda: lo.apply_action(q, act3, "tangent", ma), lambda: scipy_tangent_action(q, act3, ma)),
        ("r6 projection (Gram–Schmidt) [numpy]", lambda: lo.project(raw6, "r6"), lambda: numpy_gram_schmidt(raw6)),
        ("matrix projection (SVD) [numpy]", lambda: lo.project(raw9, "matrix"), lambda: numpy_svd_projection(raw9)),
        ("rm action [numpy]", lambda: lo.apply_action(q, act3, "rm", math.pi), lambda: numpy_rm_action(q, act3)),
    ]


def fmt(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.1f} µs"
    if seconds < 1:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.2f} s"


def main() -> int:
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # single thread, single core
    except OSError:
        pass
    rng = np.random.default_rng(0)
    rows = {}
    for n in BATCHES:
        for name, ours, theirs in cases(n, rng):
            rows.setdefault(name, {})[n] = (timeit(ours), timeit(theirs))
            print(f"{name:40s} n={n:>8d}  lierl {fmt(rows[name][n][0]):>10s}  baseline {fmt(rows[name][n][1]):>10s}", file=sys.stderr)
    lines = [
        "# Orientation wheel vs scipy's Rotation",
        "",
        "Written by `python_workers/benchmarks/bench_orientation.py` (`make bench`). Single thread, one process,",
        f"both sides measured in the same run. "
        f"numpy {np.__version__}, scipy {scipy.__version__}, "
        f"lierl_orientation {lo.__version__}. Baseline is scipy unless marked [numpy].",
        "Targets (issue 3): ≥ 10× faster at batch 1 and 32, ≥ 2× at 1,000,000, for every operation scipy has.",
        "",
        "| operation | " + " | ".join(f"n = {n:,}" for n in BATCHES) + " |",
        "|---|" + "---|" * len(BATCHES),
    ]
    misses = []
    for name, by_n in rows.items():
        cells = []
        for n in BATCHES:
            ours, theirs = by_n[n]
            speedup = theirs / ours
            target = 10 if n <= 32 else (2 if n >= 1_000_000 else None)
            mark = ""
            if target and "[numpy]" not in name and speedup < target:
                mark = " ✗"
                misses.append(f"{name} at n={n:,}: {speedup:.1f}× (target {target}×)")
            cells.append(f"{fmt(ours)} vs {fmt(theirs)} (**{speedup:.1f}×**{mark})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "Cells: lierl vs baseline (speed-up). ✗ marks a missed target."]
    lines += ["", "Missed targets: " + ("; ".join(misses) if misses else "none.")]
    text = "\n".join(lines) + "\n"
    write_table(OUT, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
