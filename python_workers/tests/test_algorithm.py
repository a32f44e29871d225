"""The knobs the paper's update adds to SB3 (lierl_worker.algorithm): TD clamp, grad clip, bf16."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import HerReplayBuffer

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


@pytest.mark.parametrize("precision, dtype", [("float32", th.float32), ("bfloat16", th.bfloat16)])
def test_update_precision_sets_the_dtype_of_the_updates_forward_passes(precision, dtype):
    model = small_model(update_precision=precision)
    seen = []
    first_linear = next(m for m in model.critic.modules() if isinstance(m, th.nn.Linear))
    handle = first_linear.register_forward_hook(lambda module, args, out: seen.append(out.dtype))
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.train(gradient_steps=2, batch_size=64)
    handle.remove()
    assert seen and set(seen) == {dtype}
    assert all(p.dtype == th.float32 for p in model.actor.parameters())  # the weights stay float32
    assert any(not th.equal(a, b) for a, b in zip(before, model.actor.parameters()))  # and were updated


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
