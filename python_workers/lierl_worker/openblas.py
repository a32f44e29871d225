"""The OpenBLAS update path (``algorithm.matmul_library = "openblas"``, float32 on CPU, opt-in): each
actor and critic trunk (Linear → ReLU → … → Linear) runs its forward and backward as one autograd
function whose matrix products are numpy's, that is the OpenBLAS numpy ships with, instead of torch's
(MKL on x86). Everything else (bias, ReLU and its backward, the bias gradients, losses, heads, optimizer)
stays torch's.

Why: on AVX2 cores OpenBLAS multiplies the networks' 4096 × 256 products ~1.15× faster than MKL (issue
47; `benchmarks/results/amd-avx2/profile.md`). Its sums run in another order, so a job's numbers are not
torch's: that is why it is a job setting with its own job ids, off by default, never mixed into a sweep
that started without it, and compared for learning before it is relied on (REPRODUCTION.md).

The products run on one OpenBLAS thread whatever the worker's core count: OpenBLAS's result depends on
how it splits a product between threads (measured: 22 of the 72 shapes the networks use differ between 1
and 2 threads), and a run must give on any number of cores the numbers it gives on one. So a worker of
more than one core gains nothing on its products here; one core per worker (lierl's default packing) is
this path's use. OpenBLAS picks its kernels by CPU, or as ``OPENBLAS_CORETYPE`` says (set to Haswell on
the AMD EPYC these numbers come from). Each job's provenance records the kernels it picked
(``cpu_kernels.openblas``, its corename). Whether two CPUs with the same corename give the same bits is
not checked yet.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os

import numpy as np
import torch as th
from torch import nn

from lierl_worker import fused


@functools.cache
def _library() -> ctypes.CDLL:
    """numpy's bundled OpenBLAS (numpy.libs/libscipy_openblas64_*), the library np.matmul calls."""
    found = glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "libscipy_openblas64_*"))
    if not found:
        raise RuntimeError(f"numpy {np.__version__} ships no scipy-openblas library (numpy.libs): "
                           "algorithm.matmul_library = \"openblas\" needs numpy's wheel from PyPI")
    library = ctypes.CDLL(found[0])
    library.scipy_openblas_get_corename64_.restype = ctypes.c_char_p
    library.scipy_openblas_get_config64_.restype = ctypes.c_char_p
    return library


def one_thread() -> None:
    """Hold numpy's OpenBLAS to one thread (see the module's text)."""
    _library().scipy_openblas_set_num_threads64_(1)


def describe() -> dict:
    """The OpenBLAS build and the kernels it picked on this CPU (for a job's provenance)."""
    library = _library()
    return {"config": library.scipy_openblas_get_config64_().decode(),
            "corename": library.scipy_openblas_get_corename64_().decode(),
            "threads": int(library.scipy_openblas_get_num_threads64_())}


def _mm(a: th.Tensor, b: th.Tensor) -> th.Tensor:
    """a @ b by np.matmul on the tensors' memory (no copies; transposed views go to BLAS as such)."""
    out = th.empty(a.shape[0], b.shape[1])
    np.matmul(a.numpy(), b.numpy(), out=out.numpy())
    return out


class _Trunk(th.autograd.Function):
    """y = L_n(relu(… relu(L_1(x)))) with OpenBLAS products; ``params`` are (weight, bias) per layer."""

    @staticmethod
    def forward(ctx, x, *params):
        weights, biases = params[0::2], params[1::2]
        h = x.contiguous()
        activations = [h]
        last = len(weights) - 1
        for i, (w, b) in enumerate(zip(weights, biases)):
            h = _mm(h, w.t())
            h += b
            if i < last:
                h.clamp_min_(0)
            activations.append(h)
        ctx.activations, ctx.weights = activations, weights
        return h

    @staticmethod
    def backward(ctx, grad_out):
        activations, weights = ctx.activations, ctx.weights
        need_params = any(ctx.needs_input_grad[1:])  # not for a frozen network (the critic in the actor's loss)
        n = len(weights)
        grads: list[th.Tensor | None] = [None] * (2 * n)
        g = grad_out.contiguous()
        for i in range(n - 1, -1, -1):
            if i < n - 1:  # through the ReLU after layer i
                g = th.ops.aten.threshold_backward(g, activations[i + 1], 0)
            if need_params:
                grads[2 * i] = _mm(g.t(), activations[i])
                grads[2 * i + 1] = g.sum(0)
            if i > 0 or ctx.needs_input_grad[0]:
                g = _mm(g, weights[i])
        ctx.activations = ctx.weights = None
        return (g if ctx.needs_input_grad[0] else None, *grads)


class OpenblasSequential(fused.FusedSequential):
    """SB3's trunk ``Sequential`` whose forward takes the OpenBLAS path while ``fused`` is set (around the
    gradient updates); otherwise, as in rollouts and evaluation, torch's float32 forward."""

    def forward(self, x: th.Tensor) -> th.Tensor:
        if not self.fused or x.dim() != 2 or x.dtype != th.float32:
            return nn.Sequential.forward(self, x)
        linears, tail = self._split()
        y = _Trunk.apply(x, *[p for l in linears for p in (l.weight, l.bias)])
        for module in tail:
            y = module(y)
        return y


def fuse(networks) -> list[OpenblasSequential]:
    """Put the networks' trunks on the OpenBLAS path in place (the same parameters and checkpoints), with
    OpenBLAS on one thread, and return them."""
    one_thread()
    return fused.fuse(networks, OpenblasSequential)
