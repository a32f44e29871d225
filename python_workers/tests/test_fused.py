"""The fused bfloat16 trunk (lierl_worker.fused) against float32 autograd: the same function and
gradients to bfloat16's precision, no weight gradients for a frozen trunk, the same modules and
state_dict as SB3's, bit-identical updates from the same seed. The frozen-trunk and module tests run
for the OpenBLAS trunk too (lierl_worker.openblas; its own tests: test_openblas.py)."""

import copy

import pytest
import torch as th
from torch import nn

from lierl_worker import fused, openblas

bfloat16 = pytest.mark.skipif(not fused.available(th.device("cpu")), reason="this torch has no oneDNN, or " + fused.NO_CPU_MATMUL)
# Both trunks that replace SB3's forward and backward in the updates: the bfloat16 one and OpenBLAS's.
KINDS = [pytest.param(fused.fuse, fused.FusedSequential, id="bfloat16", marks=bfloat16),
         pytest.param(openblas.fuse, openblas.OpenblasSequential, id="openblas")]


def trunk(inputs=11, outputs=4, tail=True, seed=0):
    th.manual_seed(seed)
    layers = [nn.Linear(inputs, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, outputs)]
    return nn.Sequential(*layers, *([nn.Tanh()] if tail else []))


def rel(a, b):
    return float((a - b).norm() / b.norm().clamp_min(1e-30))


@bfloat16
def test_fused_trunk_matches_float32_autograd_to_bfloat16_precision():
    reference = trunk()
    model = copy.deepcopy(reference)
    (fast,) = fused.fuse([model])
    x = th.randn(512, 11)
    target = th.randn(512, 4)
    results = []
    for net, fuse_on in ((reference, False), (fast, True)):
        xi = x.clone().requires_grad_(True)
        with fused.fused_updates([fast] if fuse_on else []):
            y = net(xi)
        ((y - target) ** 2).mean().backward()
        results.append((y.detach(), xi.grad, [p.grad for p in net.parameters()]))
    (y0, gx0, g0), (y1, gx1, g1) = results
    assert y1.dtype == th.float32 and rel(y1, y0) < 2e-2
    assert rel(gx1, gx0) < 5e-2
    assert len(g0) == len(g1) == 6
    for a, b in zip(g1, g0):
        assert a.dtype == th.float32 and rel(a, b) < 5e-2, rel(a, b)
    # outside the context the fused trunk is the plain float32 forward, bit for bit
    assert th.equal(fast(x), reference(x))


@pytest.mark.parametrize("fuse, kind", KINDS)
def test_a_frozen_fused_trunk_returns_the_input_gradient_only(fuse, kind):
    (fast,) = fuse([trunk(tail=False)])
    fast.requires_grad_(False)
    x = th.randn(256, 11, requires_grad=True)
    with fused.fused_updates([fast]):
        fast(x).sum().backward()
    assert x.grad is not None and x.grad.abs().sum() > 0
    assert all(p.grad is None for p in fast.parameters())


@pytest.mark.parametrize("fuse, kind", KINDS)
def test_fuse_keeps_modules_names_and_parameters(fuse, kind):
    net = nn.Sequential(trunk(), nn.Linear(4, 2))
    keys = list(net.state_dict())
    params = [id(p) for p in net.parameters()]
    trunks = fuse([net])
    assert len(trunks) == 1 and type(net[0]) is kind  # the outer one is not a trunk
    assert list(net.state_dict()) == keys and [id(p) for p in net.parameters()] == params


@bfloat16
def test_the_bfloat16_copies_follow_every_weight_change():
    (fast,) = fused.fuse([trunk()])
    x = th.randn(64, 11)
    with fused.fused_updates([fast]):
        before = fast(x)
        fast[0].weight.data.add_(1.0)  # as SB3's target update writes: through .data, no version bump
        after = fast(x)
    assert not th.equal(before, after)
    with fused.fused_updates([fast]):
        again = fast(x)
    assert th.equal(after, again)


@bfloat16
def test_fused_updates_are_bit_identical_from_the_same_seed():
    def train():
        (net,) = fused.fuse([trunk(seed=3)])
        opt = th.optim.Adam(net.parameters(), 1e-3)
        g = th.Generator().manual_seed(7)
        for _ in range(5):
            x, t = th.randn(300, 11, generator=g), th.randn(300, 4, generator=g)
            with fused.fused_updates([net]):
                loss = ((net(x) - t) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        return [p.detach().clone() for p in net.parameters()]

    for a, b in zip(train(), train()):
        assert th.equal(a, b)
