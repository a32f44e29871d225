"""The knobs the paper's update adds to SB3 (lierl_worker.algorithm): TD clamp, grad clip, precision."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import HerReplayBuffer

from lierl_worker import fused
from lierl_worker.algorithm import PaperDDPG
from lierl_worker.envs.direct import DirectOrientationVecEnv
from lierl_worker.heads import HeadPolicy


def small_model(**paper):
    env = DirectOrientationVecEnv(8, state_repr="tangent", action_repr="quat")
    env.seed(0)
    model = PaperDDPG(
        HeadPolicy, env, batch_size=64, buffer_size=2000, learning_starts=0, train_freq=(50, "step"),
        gradient_steps=0, gamma=0.98, replay_buffer_class=HerReplayBuffer, seed=0,
        policy_kwargs={"net_arch": [32, 32], "action_repr": "quat", "actor_head": "manifold"},
    )
    settings = dict(sigma=0.2, uniform_prob=0.3, seed=0, td_target_clamp=True, grad_clip_norm=5.0,
                    target_update="per_train_call")
    settings.update(paper)
    model.configure_paper(**settings)
    model.learn(400)  # fills the replay buffer; no gradient steps (gradient_steps=0)
    return model


def paper_her_model(n_envs: int, buffer_size: int, steps: int, seed: int = 0, **buffer_kwargs):
    """A small DDPG with `PaperHerReplayBuffer`, `steps` env steps into it and no gradient step."""
    from lierl_worker.algorithm import PaperHerReplayBuffer

    env = DirectOrientationVecEnv(n_envs, state_repr="tangent", action_repr="quat")
    env.seed(seed)
    model = PaperDDPG(
        HeadPolicy, env, batch_size=64, buffer_size=buffer_size, learning_starts=0, train_freq=(50, "step"),
        gradient_steps=0, gamma=0.98, replay_buffer_class=PaperHerReplayBuffer, seed=0,
        replay_buffer_kwargs=buffer_kwargs,
        policy_kwargs={"net_arch": [16], "action_repr": "quat", "actor_head": "manifold"},
    )
    model.configure_paper(sigma=0.2, uniform_prob=0.3, seed=0, td_target_clamp=True, grad_clip_norm=5.0,
                          target_update="per_train_call")
    model.learn(steps)
    return model


@pytest.mark.parametrize("clamp", [True, False])
def test_td_targets_are_clamped_to_the_sparse_return_range_when_configured(clamp):
    model = small_model(td_target_clamp=clamp)
    rewards = th.tensor([[0.0], [-1.0], [-1.0]])
    dones = th.zeros(3, 1)
    next_q = th.tensor([[5.0], [-1000.0], [-10.0]])
    got = model.td_targets(rewards, dones, next_q).flatten().tolist()
    raw = [0.98 * 5.0, -1.0 - 980.0, -1.0 - 9.8]
    expected = [0.0, -1.0 / (1.0 - 0.98), raw[2]] if clamp else raw
    np.testing.assert_allclose(got, expected, rtol=1e-6)


def grad_norms_at_step(model, steps=5):
    """Trains `steps` gradient steps and returns each optimiser step's gradient norm (after clipping)."""
    norms = {"actor": [], "critic": []}
    for name in norms:
        optimizer = getattr(model, name).optimizer
        original = optimizer.step

        def step(*args, _name=name, _params=list(getattr(model, name).parameters()), _original=original, **kw):
            norms[_name].append(float(th.norm(th.stack([p.grad.norm() for p in _params if p.grad is not None]))))
            return _original(*args, **kw)

        optimizer.step = step
    model.train(gradient_steps=steps, batch_size=64)
    return norms


def test_gradient_norms_are_clipped_when_configured():
    clipped = grad_norms_at_step(small_model(grad_clip_norm=1e-3))
    free = grad_norms_at_step(small_model(grad_clip_norm=0.0))
    for name in ("actor", "critic"):
        assert len(clipped[name]) == 5 and max(clipped[name]) <= 1e-3 * (1 + 1e-4), (name, clipped[name])
        assert min(free[name]) > 1e-3, (name, free[name])  # the same updates unclipped are larger


def test_float32_updates_run_every_linear_in_float32():
    model = small_model(update_precision="float32")
    seen = []
    hooks = [m.register_forward_hook(lambda module, args, out: seen.append(out.dtype))
             for m in model.critic.modules() if isinstance(m, th.nn.Linear)]
    model.train(gradient_steps=2, batch_size=64)
    for h in hooks:
        h.remove()
    assert seen and set(seen) == {th.float32}
    assert model._fused_trunks == []


def test_a_bfloat16_job_is_refused_where_the_cpu_cannot_run_it():
    """Where oneDNN cannot multiply bfloat16 matrices (an AVX2-only CPU), a bfloat16 model is refused
    with the fix (a job error: exit 2, not a crash at the first update); elsewhere it takes the fused path."""
    from lierl_worker import fused
    from lierl_worker.job import JobError

    if fused.cpu_matmul():
        assert small_model(update_precision="bfloat16")._fused_trunks
    else:
        with pytest.raises(JobError, match='set update_precision = "float32"'):
            small_model(update_precision="bfloat16")


@pytest.mark.skipif(not fused.cpu_matmul(), reason=fused.NO_CPU_MATMUL)
def test_bfloat16_updates_take_the_fused_path_for_every_trunk_and_keep_float32_weights():
    from lierl_worker import fused

    model = small_model(update_precision="bfloat16")
    networks = (model.actor, model.actor_target, model.critic, model.critic_target)
    trunks = [m for n in networks for m in n.modules() if isinstance(m, fused.FusedSequential)]
    assert len(trunks) == 4 and {id(t) for t in trunks} == {id(t) for t in model._fused_trunks}
    linear_calls = []  # a fused trunk never calls its Linear modules in an update
    hooks = [m.register_forward_hook(lambda *a: linear_calls.append(1))
             for n in networks for m in n.modules() if isinstance(m, th.nn.Linear)]
    products = []
    original = fused._Trunk.forward

    def spy(ctx, x, weights, biases, *params):
        products.append({w.dtype for w in weights})
        return original(ctx, x, weights, biases, *params)

    fused._Trunk.forward = staticmethod(spy)
    try:
        before = [p.detach().clone() for p in model.actor.parameters()]
        model.train(gradient_steps=2, batch_size=64)
    finally:
        fused._Trunk.forward = staticmethod(original)
        for h in hooks:
            h.remove()
    assert not linear_calls and products and all(d == {th.bfloat16} for d in products)
    assert all(p.dtype == th.float32 for p in model.actor.parameters())  # the weights stay float32
    assert any(not th.equal(a, b) for a, b in zip(before, model.actor.parameters()))  # and were updated
    assert not any(t.fused for t in trunks)  # rollouts after the update: the plain float32 forward
    assert model.actor.optimizer.defaults.get("fused") is not True  # small_model builds its own optimizers


@pytest.mark.parametrize("fraction", [0.0, 1.0])
def test_expert_guidance_puts_expert_episodes_into_the_replay_buffer(fraction):
    from lierl_worker.envs.pickplace import CUBE_HALF, TABLE_TOP, PickPlaceExpert, PickPlaceVecEnv

    env = PickPlaceVecEnv(4, state_repr="tangent", action_repr="tangent")
    env.seed(0)
    model = PaperDDPG(
        HeadPolicy, env, batch_size=64, buffer_size=1000, learning_starts=0, train_freq=(50, "step"),
        gradient_steps=0, gamma=0.99, replay_buffer_class=HerReplayBuffer, seed=0,
        policy_kwargs={"net_arch": [32], "action_repr": "tangent", "actor_head": "manifold"},
    )
    model.configure_paper(sigma=0.2, uniform_prob=0.3, seed=0, td_target_clamp=True, grad_clip_norm=5.0,
                          target_update="per_train_call")
    model.configure_expert(PickPlaceExpert(env.core), fraction)
    model.learn(400)  # one 100-step episode in each of the 4 envs
    heights = model.replay_buffer.next_observations["achieved_goal"][:100, :, 2]
    lifted = (heights > TABLE_TOP + CUBE_HALF + 0.05).any(axis=0)
    assert model.expert_envs.all() == (fraction == 1.0)
    if fraction == 1.0:
        assert lifted.sum() >= 3, heights.max(axis=0)  # the expert picks most cubes up
    else:
        assert not lifted.any()  # noise does not


def test_the_actor_step_adds_nothing_to_the_critics_gradients():
    """The critic is frozen for the actor's loss: its weight gradients are the critic loss's alone."""
    model = small_model()
    seen = {}
    for name in ("critic", "actor"):
        optimizer = getattr(model, name).optimizer
        original = optimizer.step

        def step(*args, _name=name, _original=original, **kw):
            seen[_name] = [None if p.grad is None else p.grad.clone() for p in model.critic.parameters()]
            return _original(*args, **kw)

        optimizer.step = step
    model.train(gradient_steps=1, batch_size=64)
    assert len(seen["critic"]) == len(seen["actor"]) > 0
    for at_critic_step, at_actor_step in zip(seen["critic"], seen["actor"]):
        assert at_critic_step is not None and th.equal(at_critic_step, at_actor_step)
    assert all(p.requires_grad for p in model.critic.parameters())  # unfrozen again


def test_the_update_matches_sb3s_without_frozen_critic_and_in_place_relus():
    """Freezing the critic and in-place ReLUs are speed-ups only: bit-identical weights after training."""
    fast, reference = small_model(), small_model()
    assert all(m.inplace for m in fast.policy.modules() if isinstance(m, th.nn.ReLU))
    for module in reference.policy.modules():
        if isinstance(module, th.nn.ReLU):
            module.inplace = False
    reference.critic.requires_grad_ = lambda requires_grad=True: reference.critic  # SB3's: never frozen
    for model in (fast, reference):
        np.random.seed(1)  # the replay buffer samples from numpy's global generator
        th.manual_seed(1)
        model.train(gradient_steps=3, batch_size=64)
    for a, b in zip(fast.policy.state_dict().values(), reference.policy.state_dict().values()):
        assert th.equal(a, b)
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in reference.critic.parameters())


@pytest.mark.parametrize("future_start", ["current", "next"])
def test_the_fast_her_sample_is_sb3s_bit_for_bit(future_start):
    """`PaperHerReplayBuffer.sample` against SB3's `HerReplayBuffer.sample` from the same generator state:
    the same tensors (values, dtypes, shapes, key order) and the same draws consumed."""
    # 1,000 steps into a buffer of 600 / 8 = 75 steps per env: it wrapped around, unfinished episodes too
    model = paper_her_model(8, 600, 1000, future_start=future_start)
    buffer = model.replay_buffer
    for batch in (1, 5, 257):
        np.random.seed(batch)
        fast = buffer.sample(batch)
        after_fast = np.random.get_state()[1].copy()
        np.random.seed(batch)
        slow = HerReplayBuffer.sample(buffer, batch)
        assert np.array_equal(np.random.get_state()[1], after_fast)
        for name in ("actions", "dones", "rewards"):
            a, b = getattr(fast, name), getattr(slow, name)
            assert a.dtype == b.dtype and a.shape == b.shape and th.equal(a, b), name
        for name in ("observations", "next_observations"):
            a, b = getattr(fast, name), getattr(slow, name)
            assert list(a) == list(b)
            for key in a:
                assert a[key].dtype == b[key].dtype and th.equal(a[key], b[key]), (name, key)
        assert (slow.rewards == 0).any() or batch < 64  # relabelled successes occur


def test_the_current_future_window_draws_the_achieved_goals_before_steps_t_to_the_end():
    """`_sample_goals` ("current"): one randint per transition in [t, T−1], the achieved goal of that
    step's observation, gathered from the flattened buffer as the 2-D index would."""
    model = paper_her_model(4, 400, 600, seed=1)
    buffer = model.replay_buffer
    valid = np.flatnonzero(buffer.ep_length > 0)
    batch, envs = np.unravel_index(np.random.default_rng(0).choice(valid, 500), buffer.ep_length.shape)
    np.random.seed(3)
    got = buffer._sample_goals(batch, envs)
    np.random.seed(3)
    start, length = buffer.ep_start[batch, envs], buffer.ep_length[batch, envs]
    current = (batch - start) % buffer.buffer_size
    chosen = np.random.randint(current, length)
    assert (chosen >= current).all() and (chosen <= length - 1).all()
    expected = buffer.observations["achieved_goal"][(chosen + start) % buffer.buffer_size, envs]
    assert got.dtype == expected.dtype and np.array_equal(got, expected)


def test_training_leaves_no_sb3_log_folder_in_the_temp_directory(tmp_path, monkeypatch):
    # SB3's default logger makes an empty /tmp/SB3-<date> folder per run; lierl writes its own metrics.
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    small_model()
    assert sorted(p.name for p in tmp_path.iterdir()) == []
