"""What produced a result: the worker's own sources, the orientation wheel's build and the `lierl`
binary that launched the worker, each with its git commit and whether its sources differed from it,
and where they disagree; and the CPU it ran on (its model and matrix units: the seconds of a run,
and with other kernels the last bits of its numbers, depend on them) with the kernels torch used there
(`kernels`: a CPU can be held to another CPU's kernels, and then computes that CPU's numbers).

The worker is installed in editable mode, so the code that runs is the checkout's: its commit and
dirty state are read at run time. The wheel and lierl are compiled: their build scripts embed the
commit and the git tree hash of their sources (`lierl_orientation.BUILD`; lierl passes its own in
``LIERL_BUILD_COMMIT``, ``LIERL_BUILD_DIRTY``, ``LIERL_BUILD_SOURCE_TREE``). A compiled part whose
source tree differs from the checkout's (a wheel or binary not rebuilt after a change) is named in
``mismatch``: the result may not come from the code the checkout shows.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

WORKER_DIR = Path(__file__).resolve().parent


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def _checkout() -> tuple[Path, str] | None:
    root = _git(WORKER_DIR, "rev-parse", "--show-toplevel")
    commit = root and _git(Path(root), "rev-parse", "HEAD")
    return (Path(root), commit) if root and commit else None


def _dirty(root: Path, path: str) -> bool | None:
    status = _git(root, "status", "--porcelain", "--untracked-files=no", "--", path)
    return None if status is None else bool(status)


def code() -> dict:
    """The provenance record of the code running this worker (for result.json's ``code``)."""
    import lierl_orientation as lo

    checkout = _checkout()
    record: dict = {"worker": {"git_commit": None, "git_dirty": None}, "wheel": dict(lo.BUILD), "lierl": None}
    mismatch: list[str] = []
    env = os.environ
    if env.get("LIERL_BUILD_COMMIT"):
        record["lierl"] = {
            "git_commit": env["LIERL_BUILD_COMMIT"], "git_dirty": env.get("LIERL_BUILD_DIRTY") == "true",
            "source_tree": env.get("LIERL_BUILD_SOURCE_TREE", "unknown"),
        }
    if checkout is None:
        return {**record, "mismatch": mismatch}
    root, commit = checkout
    worker_path = os.path.relpath(WORKER_DIR, root)
    record["worker"] = {"git_commit": commit, "git_dirty": _dirty(root, worker_path)}
    compiled = [("wheel", "lierl_orientation", "python_workers/orientation", record["wheel"])]
    if record["lierl"]:
        compiled.append(("lierl", "lierl", "src", record["lierl"]))
    for _, name, path, built in compiled:
        if built.get("git_dirty"):
            mismatch.append(f"{name} was built from uncommitted changes to {path} (at {built.get('git_commit')})")
            continue
        tree = _git(root, "rev-parse", f"HEAD:{path}")
        if tree and built.get("source_tree") not in (None, "unknown") and built["source_tree"] != tree:
            mismatch.append(
                f"{name} was built from {path} at commit {built.get('git_commit')}, which differs from the "
                f"checkout's (at {commit}): rebuild it (make setup)"
            )
        elif _dirty(root, path):
            mismatch.append(f"{path} has uncommitted changes that {name} may not have been built with")
    return {**record, "mismatch": mismatch}


# The CPU features that decide which kernels torch's matrix products use: bfloat16 runs fast only with
# AMX-BF16 or AVX512-BF16 (without them it is emulated, ~12x slower than float32 on an AVX2-only CPU),
# and float32's kernels differ between AVX2 and AVX-512.
MATRIX_FLAGS = ("amx_bf16", "amx_tile", "avx512_bf16", "avx512f", "avx2", "fma")


def cpu(cpuinfo: str | None = None) -> dict:
    """The CPU model name and which of ``MATRIX_FLAGS`` it has (from /proc/cpuinfo; "unknown" and no
    flags where that cannot be read), for result.json's ``machine``."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            cpuinfo = ""
    model, flags = "unknown", set()
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and model == "unknown":
            model = " ".join(value.split()) or "unknown"
        elif key == "flags" and not flags:
            flags = set(value.split())
    return {"cpu_model": model, "cpu_flags": [f for f in MATRIX_FLAGS if f in flags]}


# The environment variables that hold torch's, oneDNN's and MKL's kernels below what the CPU has (set,
# for example, to AVX2 on an AVX-512 CPU: docs/performance.md, "Another CPU's numbers, here").
# OPENBLAS_CORETYPE does the same for numpy's OpenBLAS (`openblas`, ``matmul_library = "openblas"``).
KERNEL_LIMITS = ("ATEN_CPU_CAPABILITY", "ONEDNN_MAX_CPU_ISA", "MKL_ENABLE_INSTRUCTIONS", "OPENBLAS_CORETYPE")


def kernels(uses_openblas: bool = False) -> dict:
    """The kernels torch's CPU operators use in this process (``torch``: its CPU capability, "AVX2",
    "AVX512", ...), with ``openblas`` those numpy's OpenBLAS picked (its corename: "Haswell", ...), and
    whichever of `KERNEL_LIMITS` are set, for result.json: with the CPU's model and flags they say which
    float32 kernels made a run's numbers."""
    import torch

    products = {}
    if uses_openblas:
        from lierl_worker import openblas

        products["openblas"] = openblas.describe()["corename"]
    return {"torch": torch.backends.cpu.get_cpu_capability(), **products,
            **{k: os.environ[k] for k in KERNEL_LIMITS if k in os.environ}}


def here(uses_openblas: bool = False) -> dict:
    """This CPU (`cpu`) and the kernels used on it (`kernels`, as ``cpu_kernels``): what result.json
    records of each part of a run and of its machine."""
    return {**cpu(), "cpu_kernels": kernels(uses_openblas)}
