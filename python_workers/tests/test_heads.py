"""The actor heads (lierl_worker.heads): points on the manifold, the wheel's projection, gradients."""

import numpy as np
import pytest
import torch as th

import lierl_orientation as lo
from lierl_worker.heads import ACTOR_HEADS, head

MANIFOLD_HEADS = ("quat", "quat_plus", "matrix", "r6")


def scaled_to_env(action_repr, y):
    """SB3's unscale_action for our action spaces: only quat_plus's w differs ([-1, 1] → [0, 1])."""
    y = np.array(y, dtype=np.float64)
    if action_repr == "quat_plus":
        y[..., 3] = (y[..., 3] + 1.0) / 2.0
    return y


def tanh_outputs(action_repr, n=2000, seed=0):
    rng = np.random.default_rng(seed)
    return th.tanh(th.as_tensor(rng.normal(0.0, 1.5, (n, lo.action_size(action_repr)))))


@pytest.mark.parametrize("action_repr", MANIFOLD_HEADS)
def test_heads_output_points_on_the_manifold(action_repr):
    y = tanh_outputs(action_repr)
    out = scaled_to_env(action_repr, head(action_repr)(y).numpy())
    assert np.all(np.abs(head(action_repr)(y).numpy()) <= 1.0 + 1e-9)  # still inside the action box
    if action_repr in ("quat", "quat_plus"):
        np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-9)
        if action_repr == "quat_plus":
            assert np.all(out[:, 3] >= 0.0)
    else:
        cols = out.reshape(-1, 3, 3) if action_repr == "matrix" else out.reshape(-1, 2, 3).transpose(0, 2, 1)
        gram = np.einsum("nij,nik->njk", cols, cols)
        np.testing.assert_allclose(gram, np.broadcast_to(np.eye(cols.shape[-1]), gram.shape), atol=1e-9)
        if action_repr == "matrix":
            np.testing.assert_allclose(np.linalg.det(cols), 1.0, atol=1e-9)


@pytest.mark.parametrize("action_repr", MANIFOLD_HEADS)
def test_heads_equal_the_wheels_projection(action_repr):
    y = tanh_outputs(action_repr, seed=1)
    ours = scaled_to_env(action_repr, head(action_repr)(y).numpy())
    wheel = lo.project(scaled_to_env(action_repr, y.numpy()), action_repr)
    np.testing.assert_allclose(ours, wheel, atol=1e-7)
    # idempotent: a projected action is its own projection
    np.testing.assert_allclose(lo.project(ours, action_repr), ours, atol=1e-9)


@pytest.mark.parametrize("action_repr", MANIFOLD_HEADS)
def test_gradients_flow_through_the_heads(action_repr):
    z = th.randn(256, lo.action_size(action_repr), dtype=th.float32, generator=th.Generator().manual_seed(3),
                 requires_grad=True)
    target = th.randn(256, lo.action_size(action_repr), generator=th.Generator().manual_seed(4))
    loss = ((head(action_repr)(th.tanh(z)) - target) ** 2).sum()
    loss.backward()
    assert th.isfinite(z.grad).all() and z.grad.abs().sum() > 0


def test_zero_quaternion_is_the_identity_like_the_wheel():
    out = head("quat")(th.zeros(1, 4, dtype=th.float64)).numpy()
    np.testing.assert_array_equal(out, lo.project(np.zeros((1, 4)), "quat"))


@pytest.mark.parametrize("action_repr", ("tangent", "euler", "rm"))
def test_box_representations_keep_the_plain_tanh(action_repr):
    assert head(action_repr) is None
    assert all(head(r, "tanh") is None for r in lo.ACTION_REPRESENTATIONS)


def test_unknown_head_is_named():
    with pytest.raises(ValueError, match="unknown actor head 'sigmoid' \\(known: manifold, tanh\\)"):
        head("quat", "sigmoid")
    assert ACTOR_HEADS == ("manifold", "tanh")


@pytest.mark.parametrize("actor_head", ACTOR_HEADS)
def test_the_trained_policy_acts_with_its_head(actor_head):
    """A model built like the worker's: its actor's greedy actions lie on the manifold with the head."""
    from stable_baselines3 import HerReplayBuffer

    from lierl_worker.algorithm import PaperDDPG
    from lierl_worker.envs.direct import DirectOrientationVecEnv
    from lierl_worker.heads import HeadPolicy

    env = DirectOrientationVecEnv(4, state_repr="quat", action_repr="matrix")
    env.seed(0)
    model = PaperDDPG(HeadPolicy, env, batch_size=32, buffer_size=1000, replay_buffer_class=HerReplayBuffer,
                      policy_kwargs={"net_arch": [16], "action_repr": "matrix", "actor_head": actor_head}, seed=0)
    obs = env.reset()
    action, _ = model.predict(obs, deterministic=True)
    m = action.reshape(-1, 3, 3).astype(np.float64)
    on_manifold = np.allclose(np.einsum("nji,njk->nik", m, m), np.eye(3), atol=1e-5)
    assert on_manifold == (actor_head == "manifold")


@pytest.mark.parametrize("action_repr", MANIFOLD_HEADS)
def test_task_c_heads_project_only_the_rotation(action_repr):
    """Task C's action is translation (3) ‖ rotation ‖ gripper (1): only the rotation is projected."""
    from stable_baselines3 import HerReplayBuffer

    from lierl_worker.algorithm import PaperDDPG
    from lierl_worker.envs.pickplace import PickPlaceVecEnv
    from lierl_worker.heads import HeadPolicy

    k = lo.action_size(action_repr)
    y = tanh_outputs(action_repr, n=64, seed=5)
    full = th.cat([th.full((64, 3), 0.3, dtype=y.dtype), y, th.full((64, 1), -0.7, dtype=y.dtype)], dim=1)
    out = head(action_repr, offset=3)(full)
    np.testing.assert_array_equal(out[:, :3].numpy(), 0.3)
    np.testing.assert_array_equal(out[:, -1].numpy(), -0.7)
    np.testing.assert_allclose(out[:, 3:3 + k].numpy(), head(action_repr)(y).numpy())
    env = PickPlaceVecEnv(2, state_repr="tangent", action_repr=action_repr)
    env.seed(0)
    model = PaperDDPG(HeadPolicy, env, batch_size=32, buffer_size=1000, replay_buffer_class=HerReplayBuffer, seed=0,
                      policy_kwargs={"net_arch": [16], "action_repr": action_repr, "rotation_offset": 3})
    action, _ = model.predict(env.reset(), deterministic=True)
    rotation = action[:, 3:3 + k].astype(np.float64)
    np.testing.assert_allclose(lo.project(rotation, action_repr), rotation, atol=1e-5)


@pytest.mark.parametrize("offset", [0, 3])
def test_the_authors_quat_plus_head_puts_a_sigmoid_of_z_on_w(offset):
    """quat_plus_head = "sigmoid": w = σ(z) before normalising (the authors' orientation actor), where
    the default gives σ(2z); x, y, z keep their tanh. Both checked on the actor's own trunk output z."""
    from stable_baselines3 import HerReplayBuffer

    from lierl_worker.algorithm import PaperDDPG
    from lierl_worker.envs.direct import DirectOrientationVecEnv
    from lierl_worker.envs.pickplace import PickPlaceVecEnv
    from lierl_worker.heads import HalfTanhAt, HeadPolicy

    env = (PickPlaceVecEnv(2, state_repr="tangent", action_repr="quat_plus") if offset
           else DirectOrientationVecEnv(4, state_repr="quat", action_repr="quat_plus"))
    env.seed(0)
    obs = env.reset()
    for choice in ("sigmoid_2z", "sigmoid"):
        model = PaperDDPG(HeadPolicy, env, batch_size=32, buffer_size=1000, replay_buffer_class=HerReplayBuffer, seed=0,
                          policy_kwargs={"net_arch": [16], "action_repr": "quat_plus", "rotation_offset": offset,
                                         "quat_plus_head": choice})
        actor = model.policy.actor
        assert isinstance(actor.mu[-1], HalfTanhAt) == (choice == "sigmoid")
        obs_t, _ = model.policy.obs_to_tensor(obs)
        with th.no_grad():
            features = actor.extract_features(obs_t, actor.features_extractor)
            z = actor.mu[:-1](features)  # the trunk before its last squashing
            y = actor.mu[-1](z)  # SB3's scaled action space; w' = 2w − 1
        w = (y[:, offset + 3] + 1) / 2
        expected = th.sigmoid(z[:, offset + 3] * (1.0 if choice == "sigmoid" else 2.0))
        np.testing.assert_allclose(w.numpy(), expected.numpy(), atol=1e-6)
        np.testing.assert_allclose(y[:, offset:offset + 3].numpy(), th.tanh(z[:, offset:offset + 3]).numpy(), atol=1e-6)
    with pytest.raises(ValueError, match="unknown quat_plus head 'sigmoid_z'"):
        HeadPolicy(env.observation_space, env.action_space, lambda _: 1e-3, action_repr="quat_plus",
                   quat_plus_head="sigmoid_z")
