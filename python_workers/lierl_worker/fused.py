"""The bfloat16 update path (``algorithm.update_precision = "bfloat16"`` on CPU): each actor and critic
trunk (SB3's ``Sequential`` of Linear → ReLU → … → Linear, then the actor's Tanh) runs its forward and
backward as one autograd function whose products are oneDNN bfloat16 matmuls on the CPU's AMX units.

Mixed precision as usual: the parameters, their gradients, the optimizer, the losses, the TD targets
and the actor's heads stay float32; the trunk reads a bfloat16 copy of its weights made at each call, its
activations are bfloat16, and its weight gradients come back as float32. What this saves against
autocast (which casts every weight and activation again at every Linear, and runs bias, ReLU and their
backward as separate bfloat16 passes): the weight casts, the activation casts, the bias add and the
ReLU (fused into the matmul by oneDNN), and the weight-gradient products of a frozen network (the
critic in the actor's loss: autograd asks for the input gradient only).

The update stays deterministic on CPU (fixed order of every sum; oneDNN's bfloat16 matmul is
deterministic for a fixed thread count). float32 updates never take this trunk; the OpenBLAS path
(`openblas`, float32) reuses its class swap (`fuse`, `FusedSequential`) with a trunk of its own.
"""

from __future__ import annotations

import torch as th
from torch import nn

BF16 = th.bfloat16


_CPU_MATMUL: bool | None = None


def cpu_matmul() -> bool:
    """Whether oneDNN multiplies bfloat16 matrices on this CPU: it needs AVX-512 (AMX or AVX512-BF16 to be
    fast); on an AVX2-only CPU (e.g. an AMD EPYC of the Zen 1 family) it cannot create the primitive.
    Probed once with a 2 × 4 product."""
    global _CPU_MATMUL
    if _CPU_MATMUL is None:
        try:
            x, w, b = th.zeros(2, 4, dtype=BF16), th.zeros(4, 4, dtype=BF16), th.zeros(4, dtype=BF16)
            th.ops.mkldnn._linear_pointwise(x, w, b, "none", [], "")
            _CPU_MATMUL = True
        except (RuntimeError, AttributeError):
            _CPU_MATMUL = False
    return _CPU_MATMUL


# Why the bfloat16 tests do not run where `cpu_matmul()` is false (their skip reason).
NO_CPU_MATMUL = "this CPU's oneDNN has no bfloat16 matmul (it needs AVX-512): bfloat16 jobs are refused here"


def available(device: th.device) -> bool:
    """Whether the fused path serves this device (a CPU whose oneDNN runs bfloat16 matmuls); on other
    devices (CUDA) autocast does."""
    return (device.type == "cpu" and th.backends.mkldnn.is_available() and hasattr(th.ops.mkldnn, "_linear_pointwise")
            and cpu_matmul())


class _Trunk(th.autograd.Function):
    """y = L_n(relu(… relu(L_1(x)))) with bfloat16 products; ``params`` are the float32 masters
    (weight, bias per layer), ``weights``/``biases`` their bfloat16 copies."""

    @staticmethod
    def forward(ctx, x, weights, biases, *params):
        linear = th.ops.mkldnn._linear_pointwise
        h = x.to(BF16)
        activations = [h]
        last = len(weights) - 1
        for i, (w, b) in enumerate(zip(weights, biases)):
            h = linear(h, w, b, "relu" if i < last else "none", [], "")
            activations.append(h)
        ctx.activations, ctx.weights = activations, weights
        return h.float()

    @staticmethod
    def backward(ctx, grad_out):
        activations, weights = ctx.activations, ctx.weights
        need_params = any(ctx.needs_input_grad[3:])
        n = len(weights)
        grads: list[th.Tensor | None] = [None] * (2 * n)
        g = grad_out.to(BF16)
        for i in range(n - 1, -1, -1):
            if i < n - 1:  # through the ReLU after layer i
                g = th.ops.aten.threshold_backward(g, activations[i + 1], 0)
            if need_params:
                grads[2 * i] = (g.t() @ activations[i]).float()
                grads[2 * i + 1] = g.sum(0).float()
            if i > 0 or ctx.needs_input_grad[0]:
                g = g @ weights[i]
        grad_x = g.float() if ctx.needs_input_grad[0] else None
        ctx.activations = ctx.weights = None
        return (grad_x, None, None, *grads)


class FusedSequential(nn.Sequential):
    """SB3's trunk ``Sequential`` (same modules, same state_dict) whose forward takes the fused
    bfloat16 path while ``fused`` is set (the algorithm sets it around its gradient updates);
    otherwise, as in rollouts and evaluation, the plain float32 forward."""

    fused = False

    def _split(self):
        linears, tail = [], []
        for module in self:
            if tail or not isinstance(module, (nn.Linear, nn.ReLU)):
                tail.append(module)
            elif isinstance(module, nn.Linear):
                linears.append(module)
        return linears, tail

    def forward(self, x: th.Tensor) -> th.Tensor:
        if not self.fused or x.dim() != 2:
            return super().forward(x)
        linears, tail = self._split()
        # bfloat16 copies at every call: a few µs against the trunk's milliseconds, and never stale
        # (SB3's target update writes through ``.data``, which no version counter sees).
        weights = [l.weight.detach().to(BF16) for l in linears]
        biases = [l.bias.detach().to(BF16) for l in linears]
        params = [p for l in linears for p in (l.weight, l.bias)]
        y = _Trunk.apply(x, weights, biases, *params)
        for module in tail:
            y = module(y)
        return y


def fuse(networks, kind: type = FusedSequential) -> list[FusedSequential]:
    """Turn every trunk ``Sequential`` of the given networks into a `FusedSequential` (or `kind`, a
    subclass: `openblas.OpenblasSequential`) in place (a class swap: the same parameter tensors, names
    and checkpoints) and return them."""
    trunks = []
    for network in networks:
        for module in network.modules():
            if type(module) is nn.Sequential and any(isinstance(m, nn.Linear) for m in module):
                linears = [m for m in module if isinstance(m, nn.Linear)]
                if all(l.bias is not None for l in linears) and _is_trunk(module):
                    module.__class__ = kind
                    trunks.append(module)
    return trunks


def _is_trunk(seq: nn.Sequential) -> bool:
    """Linear (ReLU Linear)* followed by anything that is neither: the shape `_Trunk` computes."""
    modules = list(seq)
    i = 0
    if not modules or not isinstance(modules[0], nn.Linear):
        return False
    i = 1
    while i + 1 < len(modules) and isinstance(modules[i], nn.ReLU) and isinstance(modules[i + 1], nn.Linear):
        i += 2
    return not any(isinstance(m, (nn.Linear, nn.ReLU)) for m in modules[i:])


class fused_updates:
    """Context manager: the given trunks take the fused path inside it."""

    def __init__(self, trunks):
        self.trunks = trunks

    def __enter__(self):
        for t in self.trunks:
            t.fused = True

    def __exit__(self, *exc):
        for t in self.trunks:
            t.fused = False
