"""An update's numbers that do not depend on the torch thread count: a product that would split a
batch's sum between threads runs on one.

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
gradient's 4,096-sample sum between threads too.

Whether a product splits its sum depends on the CPU and the product's layout, not on its numbers. On
the AVX-512 Xeon, MKL splits the 256 × 256 weight gradients. On a Zen 5 AMD EPYC (measured 2026-12-25) it
splits none of tangent's, only the 9 × 256 and 6 × 256 ones of the matrix and r6 actions' last layers.

So inside `batch_sums_on_one_thread` (the worker enters it around each backward pass) a CPU product that
may sum over a batch (`sums_over_a_batch`: a long contraction, ≥ 512; a transposed left factor, how
autograd writes a weight gradient; or a single row, MKL's matrix-vector path) is probed once per process
and layout (`splits_between_threads`): the same product of random operands of its sizes, strides, dtype
and address modulo 64 bytes, on one thread and on the worker's threads. Where any bit differs, products of
that layout run with torch set to one thread; where none does, on all threads, which then computes the
same bits. bfloat16 products are not probed, because a bfloat16 result hides most changes of a sum's
order: they split by the CPU, always without AMX-BF16, never with it. Everything else runs on all threads.

A run then gives, on any number of cores, the numbers it gives on one — which is how every committed job
ran, so each re-runs to its committed numbers however it is pinned. Where a product splits, a worker of
more than one core loses that product's parallelism (`benchmarks/results/*/threads.md`: 1.1–1.5× the update's
time on the Xeon, 0.99× on the AMD EPYC); a worker of one thread never enters the mode.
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


# The dtypes whose CPU products may split a long sum between threads (MKL's float32 and float64,
# oneDNN's bfloat16).
_SPLITTABLE_DTYPES = {th.float32, th.float64, th.bfloat16}
LONG_CONTRACTION = 512  # from here on MKL may split the contraction between threads (measured: 1,024 does)
ALIGNMENT = 64  # bytes: a probe's operands sit at their originals' address modulo this


def sums_over_a_batch(func, args) -> bool:
    """Whether this product may split its contraction between threads (see the module's text): the
    products that are probed."""
    if func not in _PRODUCTS:
        return False
    left = args[1] if func in (_aten.addmm.default, _aten.baddbmm.default) else args[0]
    if left.dim() < 2 or left.dtype not in _SPLITTABLE_DTYPES or left.device.type != "cpu":  # a GPU's products use no CPU threads
        return False
    transposed = left.size(-1) > 1 and left.stride(-1) != 1
    one_row = left.size(-2) == 1  # a matrix-vector product, which MKL splits along the contraction
    return transposed or one_row or left.size(-1) >= LONG_CONTRACTION


def _layout(value):
    if isinstance(value, th.Tensor):
        return ("tensor", tuple(value.shape), value.stride(), value.dtype, value.data_ptr() % ALIGNMENT)
    return ("value", value)


PROBES = 2  # draws of operands per probe, each of its own magnitudes


def _like(tensor: th.Tensor, generator: th.Generator) -> th.Tensor:
    """Random numbers in `tensor`'s sizes, strides and dtype, at its address modulo `ALIGNMENT`: normal
    numbers times powers of two from 2⁻¹⁰ to 2¹⁰, so that a sum's partial sums differ widely in size and
    any change of its order shows in its float32 bits."""
    span = 1 + sum((size - 1) * stride for size, stride in zip(tensor.shape, tensor.stride()))
    pad = ALIGNMENT // tensor.element_size()
    exponents = th.randint(-10, 11, (span + pad,), generator=generator).to(th.float64)
    storage = (th.randn(span + pad, generator=generator, dtype=th.float64) * th.exp2(exponents)).to(tensor.dtype)
    offset = ((tensor.data_ptr() - storage.data_ptr()) % ALIGNMENT) // tensor.element_size()
    return storage.as_strided(tuple(tensor.shape), tensor.stride(), offset)


_SPLITS: dict = {}  # probe key -> whether the product's bits change with the thread count


def splits_between_threads(func, args, kwargs, threads: int) -> bool:
    """Whether this product, at its operands' layout, gives other bits on `threads` threads than on one
    on this CPU: probed once per key with random operands of the same layout, then remembered."""
    if any(isinstance(a, th.Tensor) and a.dtype == th.bfloat16 for a in args):
        # A bfloat16 result rounds most changes of the sum's order away, so a probe can miss a split
        # (measured: a 256 × 22 weight gradient split on two threads, with the same bits for one draw of
        # operands out of two): by the CPU instead.
        return _bfloat16_sums_split()
    if any(isinstance(a, th.Tensor) and a.numel() == 0 for a in args):
        return False  # an empty product sums nothing
    key = (func, tuple(_layout(a) for a in args), tuple(sorted((k, _layout(v)) for k, v in kwargs.items())), threads)
    if key not in _SPLITS:
        generator = th.Generator().manual_seed(0)
        _SPLITS[key] = False
        for _ in range(PROBES):
            probe_args = [_like(a, generator) if isinstance(a, th.Tensor) else a for a in args]
            probe_kwargs = {k: _like(v, generator) if isinstance(v, th.Tensor) else v for k, v in kwargs.items()}
            th.set_num_threads(1)
            try:
                one = func(*probe_args, **probe_kwargs)
            finally:
                th.set_num_threads(threads)
            if not th.equal(one, func(*probe_args, **probe_kwargs)):
                _SPLITS[key] = True
                break
    return _SPLITS[key]


def split_products() -> list[str]:
    """The left factors' shapes ("256×4096") of the products probed so far in this process whose bits change
    with the thread count (for the benchmarks' tables)."""
    return sorted({"×".join(map(str, key[1][0][1])) for key, splits in _SPLITS.items() if splits})


class _OneThreadSums(TorchDispatchMode):
    def __init__(self, threads: int):
        super().__init__()
        self.threads = threads

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if not sums_over_a_batch(func, args) or not splits_between_threads(func, args, kwargs, self.threads):
            return func(*args, **kwargs)
        th.set_num_threads(1)
        try:
            return func(*args, **kwargs)
        finally:
            th.set_num_threads(self.threads)


def batch_sums_on_one_thread():
    """Context manager: inside it, the products that sum over a batch and split that sum between threads
    on this CPU run on one torch thread."""
    threads = th.get_num_threads()
    if threads == 1:
        return contextlib.nullcontext()
    return _OneThreadSums(threads)
