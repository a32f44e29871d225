"""The OpenBLAS trunk (lierl_worker.openblas, ``matmul_library = "openblas"``) against torch's float32
autograd: the same function and gradients to float32 rounding, torch's own forward outside the updates,
OpenBLAS held to one thread, and a job that records the kernels it ran with. (A frozen trunk and the
modules: test_fused; that a run computes on two threads the parameters of one: test_reproducible.)"""

import copy
import json

import torch as th

from lierl_worker import fused, openblas
from test_fused import rel, trunk


def test_the_openblas_trunk_is_torchs_function_and_gradients_to_float32_rounding(monkeypatch):
    reference = trunk()
    (fast,) = openblas.fuse([copy.deepcopy(reference)])
    products = []
    real = openblas._mm
    monkeypatch.setattr(openblas, "_mm", lambda a, b: products.append((tuple(a.shape), tuple(b.shape))) or real(a, b))
    x, target = th.randn(512, 11), th.randn(512, 4)
    results = []
    for net, on in ((reference, False), (fast, True)):
        xi = x.clone().requires_grad_(True)
        with fused.fused_updates([fast] if on else []):
            y = net(xi)
        ((y - target) ** 2).mean().backward()
        results.append((y.detach(), xi.grad, [p.grad for p in net.parameters()]))
    # 3 forward products, 3 weight gradients, 3 input gradients (the first layer's too: x asks for one)
    assert len(products) == 9 and products[0] == ((512, 11), (11, 64)), products
    (y0, gx0, g0), (y1, gx1, g1) = results
    assert y1.dtype == th.float32 and rel(y1, y0) < 1e-5
    assert rel(gx1, gx0) < 1e-5
    assert len(g0) == len(g1) == 6
    for a, b in zip(g1, g0):
        assert a.dtype == th.float32 and a.shape == b.shape and rel(a, b) < 1e-5, rel(a, b)
    # outside the updates the trunk is torch's float32 forward, bit for bit
    assert th.equal(fast(x), reference(x))


def test_fuse_holds_openblas_to_one_thread_and_says_which_kernels_it_picked():
    openblas._library().scipy_openblas_set_num_threads64_(2)
    openblas.fuse([trunk()])
    described = openblas.describe()
    assert described["threads"] == 1
    assert described["corename"] and "OpenBLAS" in described["config"], described


def test_products_through_numpy_are_numpys_on_the_tensors_memory():
    g = th.Generator().manual_seed(1)
    a, w = th.randn(300, 37, generator=g), th.randn(21, 37, generator=g)
    out = openblas._mm(a, w.t())  # a transposed view, as the forward passes it
    assert th.equal(out, th.from_numpy(a.numpy() @ w.numpy().T))
    assert out.is_contiguous() and out.dtype == th.float32


def test_an_openblas_job_records_its_kernels_and_computes_other_bits(tmp_path):
    """A short run each way from the same seeds: the same evaluations, other numbers after the first
    updates (OpenBLAS's sums run in another order), and result.json naming OpenBLAS's kernels."""
    import csv

    from test_training import run_worker

    angles = {}
    for library in ("torch", "openblas"):
        out = tmp_path / library
        out.mkdir()
        run_worker(out, total_steps=6400, algorithm__buffer_size=6400, algorithm__net_arch=[64, 64], algorithm__batch_size=256,
                   algorithm__gradient_steps=20, algorithm__matmul_library=library, eval__every=3200, eval__episodes=32)
        result = json.loads((out / "result.json").read_text())
        for kernels in (result["machine"]["cpu_kernels"], result["segments"][-1]["cpu_kernels"]):
            assert ("openblas" in kernels) == (library == "openblas"), kernels
        if library == "openblas":
            assert result["machine"]["cpu_kernels"]["openblas"] == openblas.describe()["corename"]
        with open(out / "eval.csv") as f:
            angles[library] = [(int(r["env_steps"]), float(r["mean_final_angle"])) for r in csv.DictReader(f)]
    torch_, openblas_ = angles["torch"], angles["openblas"]
    assert [s for s, _ in torch_] == [s for s, _ in openblas_] == [0, 3200, 6400]
    assert torch_[0] == openblas_[0], "the untrained policy acts alike"
    assert torch_[-1] != openblas_[-1], "the same numbers after 80 updates: were the products torch's?"
