"""The update's numbers do not depend on the torch thread count (`lierl_worker.reproducible`): on every
shape the networks use, forward products and input gradients are the same on one thread and on two,
the weight gradients are too inside the mode, the probe says which weight gradients split on this CPU,
and a whole training run (DDPG and TD3, float32 and bfloat16, torch's products and OpenBLAS's) computes on
two threads exactly the parameters it computes on one."""

import hashlib
import json
import os
import subprocess
import sys

import pytest
import torch
from torch import nn

from lierl_worker import fused, reproducible

BATCHES = [1, 2, 32, 160, 256, 1024, 4096]  # a rollout's envs, an evaluation's episodes, the batch sizes
LAYERS = [(3, 256), (9, 256), (12, 256), (22, 256), (30, 256), (256, 256), (256, 1), (256, 3), (256, 4), (256, 6), (256, 9)]  # (in, out)


def on_threads(threads, fn):
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        return fn()
    finally:
        torch.set_num_threads(before)


def linear_products(batch, width_in, width_out, mode):
    """Forward, input gradient and parameter gradients of one Linear through autograd."""
    gen = torch.Generator().manual_seed(batch * 1000 + width_in * 10 + width_out)
    layer = nn.Linear(width_in, width_out)
    with torch.no_grad():
        layer.weight.copy_(torch.randn(width_out, width_in, generator=gen))
        layer.bias.copy_(torch.randn(width_out, generator=gen))
    x = torch.randn(batch, width_in, generator=gen, requires_grad=True)
    grad = torch.randn(batch, width_out, generator=gen)
    y = layer(x)
    with mode():
        y.backward(grad)
    return y.detach(), x.grad, layer.weight.grad, layer.bias.grad


@pytest.mark.parametrize("batch", BATCHES)
def test_every_product_of_the_networks_is_the_same_on_one_thread_and_on_two(batch):
    for width_in, width_out in LAYERS:
        one = on_threads(1, lambda: linear_products(batch, width_in, width_out, reproducible.batch_sums_on_one_thread))
        two = on_threads(2, lambda: linear_products(batch, width_in, width_out, reproducible.batch_sums_on_one_thread))
        for name, a, b in zip(("forward", "input gradient", "weight gradient", "bias gradient"), one, two):
            assert torch.equal(a, b), (name, batch, width_in, width_out)


def test_without_the_mode_a_batch_s_weight_gradient_changes_with_the_thread_count():
    """What the mode is for: MKL splits the 4,096-sample sum of a weight gradient between two threads
    (if a future MKL stops doing so, this fails, and the mode may no longer be needed)."""
    one = on_threads(1, lambda: linear_products(4096, 256, 256, reproducible.batch_sums_on_one_thread))
    two = on_threads(2, lambda: linear_products(4096, 256, 256, __import__("contextlib").nullcontext))
    assert torch.equal(one[0], two[0]) and torch.equal(one[1], two[1])  # forward, input gradient
    if torch.equal(one[2], two[2]):
        from lierl_worker.provenance import cpu

        pytest.skip(f"on this CPU ({cpu()['cpu_model']}: {' '.join(cpu()['cpu_flags'])}) MKL sums the weight gradient "
                    "the same way on one thread and two: the mode is not needed here (it is on the AVX-512 Xeon)")
    assert not torch.equal(one[2], two[2])  # the weight gradient


@pytest.mark.parametrize("batch", BATCHES)
def test_bfloat16_products_are_the_same_on_one_thread_and_two(batch):
    """oneDNN's bfloat16 products (the fused trunks) are the same on one thread and two inside the mode
    (which takes the weight gradients whose sums oneDNN splits: without AMX-BF16, not with it)."""
    if not fused.cpu_matmul():
        pytest.skip(fused.NO_CPU_MATMUL)
    gen = torch.Generator().manual_seed(batch)
    for width_in, width_out in LAYERS:
        grad = torch.randn(batch, width_out, generator=gen).bfloat16()
        x = torch.randn(batch, width_in, generator=gen).bfloat16()
        w = torch.randn(width_out, width_in, generator=gen).bfloat16()

        def products():
            with reproducible.batch_sums_on_one_thread():
                return grad.t() @ x, grad @ w, x @ w.t()

        one, two = (on_threads(n, products) for n in (1, 2))
        for name, a, b in zip(("weight gradient", "input gradient", "forward"), one, two):
            assert torch.equal(a, b), (name, batch, width_in, width_out)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_probe_says_which_weight_gradients_split_on_this_cpu(dtype):
    """For every layer of the networks at the paper's batch, the probe's answer (random operands of the
    same layout) is what the real product does: other bits on two threads than on one, or the same."""
    mm = torch.ops.aten.mm.default
    gen = torch.Generator().manual_seed(7)
    found = {}
    for width_in, width_out in LAYERS:
        grad = torch.randn(4096, width_out, generator=gen).to(dtype)
        x = torch.randn(4096, width_in, generator=gen).to(dtype)
        one, two = (on_threads(n, lambda: mm(grad.t(), x)) for n in (1, 2))
        probed = on_threads(2, lambda: reproducible.splits_between_threads(mm, (grad.t(), x), {}, 2))
        assert probed == (not torch.equal(one, two)), (width_in, width_out)
        found[(width_in, width_out)] = probed
    print(f"{dtype} weight gradients that split on two threads here: {[k for k, v in found.items() if v] or 'none'}")


def test_the_probe_runs_once_per_layout_and_thread_count():
    calls = []

    def threads_in_the_bits(a, b):  # a product whose result shows the thread count it ran on
        calls.append(torch.get_num_threads())
        return torch.full((1,), float(torch.get_num_threads()))

    def same_on_any(a, b):
        calls.append(torch.get_num_threads())
        return torch.zeros(1)

    a, b = torch.randn(64, 8).t(), torch.randn(64, 8)
    assert on_threads(2, lambda: reproducible.splits_between_threads(threads_in_the_bits, (a, b), {}, 2))
    assert calls == [1, 2]
    assert on_threads(2, lambda: reproducible.splits_between_threads(threads_in_the_bits, (a, b), {}, 2))
    assert calls == [1, 2]  # remembered
    splits, threads_after = on_threads(
        2, lambda: (reproducible.splits_between_threads(same_on_any, (a, b), {}, 2), torch.get_num_threads()))
    assert not splits and threads_after == 2  # the probe gives the thread count back
    assert calls == [1, 2] + [1, 2] * reproducible.PROBES  # "the same" only after every draw
    # Another layout (a view at another address modulo 64 bytes) is another key: probed afresh.
    shifted = torch.randn(65, 8)[1:]
    on_threads(2, lambda: reproducible.splits_between_threads(threads_in_the_bits, (shifted.t(), b), {}, 2))
    assert calls[-2:] == [1, 2] and len(calls) == 4 + 2 * reproducible.PROBES


def test_an_empty_product_is_not_probed():
    mm = torch.ops.aten.mm.default
    assert not on_threads(2, lambda: reproducible.splits_between_threads(mm, (torch.randn(0, 8).t(), torch.randn(0, 3)), {}, 2))


def test_a_probe_operand_has_its_original_s_layout():
    gen = torch.Generator().manual_seed(0)
    for original in (torch.randn(4096, 9).t(), torch.randn(100, 7)[3:, 1:], torch.randn(1, 256), torch.randn(5, 3).bfloat16()):
        probe = reproducible._like(original, gen)
        assert probe.shape == original.shape and probe.stride() == original.stride() and probe.dtype == original.dtype
        assert probe.data_ptr() % reproducible.ALIGNMENT == original.data_ptr() % reproducible.ALIGNMENT
        assert probe.float().abs().sum() > 0  # random numbers, not zeros


def test_which_products_run_on_one_thread():
    aten = torch.ops.aten
    grad, x, w = torch.randn(4096, 256), torch.randn(4096, 256), torch.randn(256, 256)
    assert reproducible.sums_over_a_batch(aten.mm.default, (grad.t(), x))  # a weight gradient
    assert reproducible.sums_over_a_batch(aten.mm.default, (torch.randn(8, 1024), torch.randn(1024, 8)))  # long
    assert not reproducible.sums_over_a_batch(aten.mm.default, (grad, w))  # an input gradient
    assert not reproducible.sums_over_a_batch(aten.addmm.default, (torch.randn(256), x, w.t()))  # forward
    assert reproducible.sums_over_a_batch(aten.addmm.default, (torch.randn(256), grad.t(), x))
    assert not reproducible.sums_over_a_batch(aten.add.Tensor, (grad.t(), x))  # not a product
    # oneDNN's bfloat16 weight gradients: split by the CPU (without AMX-BF16), not probed.
    bf16 = (grad.t().bfloat16(), x.bfloat16())
    assert reproducible.sums_over_a_batch(aten.mm.default, bf16)
    assert reproducible.splits_between_threads(aten.mm.default, bf16, {}, 2) == reproducible._bfloat16_sums_split()
    on_meta = torch.empty(4096, 256, device="meta")
    assert not reproducible.sums_over_a_batch(aten.mm.default, (on_meta.t(), on_meta))  # not the CPU's threads
    assert reproducible.sums_over_a_batch(aten.mm.default, (torch.randn(256, 1).t(), torch.randn(256, 3)))  # one row
    assert not reproducible.sums_over_a_batch(aten.mm.default, (torch.randn(4096, 3), torch.randn(3, 3)))


def test_on_one_thread_the_mode_is_not_entered():
    assert on_threads(1, lambda: type(reproducible.batch_sums_on_one_thread())).__name__ == "nullcontext"
    assert on_threads(2, lambda: type(reproducible.batch_sums_on_one_thread())) is reproducible._OneThreadSums


TRAIN = r'''
import hashlib, json, sys
from pathlib import Path
import torch
from lierl_worker.job import parse
from lierl_worker.train import build_model, make_vec_env_factory
raw = json.loads(sys.argv[1])
job = parse(raw, Path(sys.argv[2]) / "job.json")
env = make_vec_env_factory(job)(job.algorithm.n_envs)
env.seed(0)
model = build_model(job, env)
model.learn(raw["total_steps"])
digest = hashlib.sha256()
for p in model.policy.parameters():
    digest.update(p.detach().numpy().tobytes())
print(json.dumps({"threads": torch.get_num_threads(), "params": digest.hexdigest()}))
'''


@pytest.mark.parametrize("name, precision, action, library", [
    ("ddpg", "float32", "matrix", "torch"), ("td3", "float32", "tangent", "torch"), ("ddpg", "float32", "r6", "openblas"),
    pytest.param("td3", "bfloat16", "rm", "torch", marks=pytest.mark.skipif(not fused.cpu_matmul(), reason=fused.NO_CPU_MATMUL)),
])
def test_a_run_on_two_threads_computes_the_parameters_of_one(tmp_path, name, precision, action, library):
    """3,200 env steps (two training calls of 40 updates at batch 1,024 and 4,096-sample HER batches
    once the buffer holds them), from the same seeds, in fresh processes pinned to 1 and to 2 cores."""
    from test_job import VALID

    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        pytest.skip(f"needs 2 cores in the CPU mask, this process has {len(cores)}")
    job = json.loads(json.dumps(VALID))
    job["action_repr"] = action
    job["total_steps"] = 3200
    job["algorithm"].update(name=name, update_precision=precision, matmul_library=library, batch_size=1024, gradient_steps=40, train_freq=1600,
                            learning_starts=800, buffer_size=3200, net_arch=[256, 256, 256])
    digests = []
    for n in (1, 2):
        done = subprocess.run(
            [sys.executable, "-c", TRAIN, json.dumps(job), str(tmp_path)], capture_output=True, text=True, timeout=600,
            preexec_fn=lambda n=n: os.sched_setaffinity(0, set(cores[:n])), env={**os.environ, "OMP_NUM_THREADS": str(n)},
        )
        assert done.returncode == 0, done.stderr
        result = json.loads(done.stdout.strip().splitlines()[-1])
        assert result["threads"] == n
        digests.append(result["params"])
    assert digests[0] == digests[1]
