"""An update's numbers that do not depend on the torch thread count: the products that sum over the
batch run on one thread.

The worker's torch threads are the cores in its CPU mask (issues 5, 6, 8), and MKL's float32 matmul
splits a long contraction between its threads and adds the parts: a weight
gradient, ``grad.T @ activations``, sums over the 4,096 samples of a batch, so its last bits, and after a
few updates a run's numbers, change with the thread count (measured: a study job's mean final angle after
6,400 env steps 2.2899 on one thread, 2.3338 on two). The other products of the networks (forward
``x @ W.T`` and input gradients ``grad @ W``, whose contraction is a layer's width) come out the same on
any thread count on this MKL (every shape the networks use, checked in the tests), as do torch's own
reductions (``sum``, ``mean``, the norm of the gradient clip) and, on a CPU with AMX-BF16, oneDNN's
bfloat16 products, weight gradients included (the fused trunks of ``update_precision = "bfloat16"``).
Without AMX (an AMD EPYC with AVX512-BF16, measured 2026-12-24) oneDNN splits a bfloat16 weight
gradient's 4,096-sample sum between threads too, so there the bfloat16 products join the mode.

So inside `batch_sums_on_one_thread` (the worker enters it around each backward pass) a float32 CPU product
whose contraction is long (≥ 512), whose left factor is a transposed view (how autograd writes a
weight gradient) or a single row (a weight gradient of a one-output layer, MKL's
matrix-vector path) runs with torch set to one thread, and everything else on all of them.
A run then gives, on any number of cores, the numbers it gives on one — which is how every committed job
ran, so each re-runs to its committed numbers however it is pinned. It costs a worker of more than one
core the parallelism of its weight gradients (measured in ``benchmarks/results/threads.md``); a worker
of one thread never enters the mode.
"""

from __future__ import annotations

import contextlib

import torch as th
from torch.utils._python_dispatch import TorchDispatchMode

_aten = th.ops.aten
_PRODUCTS = {_aten.mm.default, _aten.addmm.default, _aten.bmm.default, _aten.baddbmm.default}

def _bfloat16_sums_split() -> bool:
    """Whether oneDNN may split a bfloat16 product's sum between threads on this CPU: not with AMX-BF16
    (the Intel Xeon: the same on any thread count), yes without it (see the module's text)."""
    from lierl_worker.provenance import cpu

    return "amx_bf16" not in cpu()["cpu_flags"]


# The dtypes whose CPU products may split a long sum between threads.
_MKL_DTYPES = {th.float32, th.float64} | ({th.bfloat16} if _bfloat16_sums_split() else set())
LONG_CONTRACTION = 512  # from here on MKL may split the contraction between threads (measured: 1,024 does)


def sums_over_a_batch(func, args) -> bool:
    """Whether this product may split its contraction between threads (see the module's text)."""
    if func not in _PRODUCTS:
        return False
    left = args[1] if func in (_aten.addmm.default, _aten.baddbmm.default) else args[0]
    if left.dim() < 2 or left.dtype not in _MKL_DTYPES or left.device.type != "cpu":  # a GPU's products use no CPU threads
        return False
    transposed = left.size(-1) > 1 and left.stride(-1) != 1
    one_row = left.size(-2) == 1  # a matrix-vector product, which MKL splits along the contraction
    return transposed or one_row or left.size(-1) >= LONG_CONTRACTION


class _OneThreadSums(TorchDispatchMode):
    def __init__(self, threads: int):
        super().__init__()
        self.threads = threads

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if not sums_over_a_batch(func, args):
            return func(*args, **kwargs)
        th.set_num_threads(1)
        try:
            return func(*args, **kwargs)
        finally:
            th.set_num_threads(self.threads)


def batch_sums_on_one_thread():
    """Context manager: inside it, the products that sum over a batch run on one torch thread."""
    threads = th.get_num_threads()
    if threads == 1:
        return contextlib.nullcontext()
    return _OneThreadSums(threads)
