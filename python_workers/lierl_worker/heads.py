"""The actor's per-representation heads (SPEC §2): what comes after the trunk's tanh.

With ``actor_head = "manifold"`` (the paper's) the actor outputs a point of the action
representation's manifold, so the critic is trained on, and the actor's gradient flows through,
valid actions:

- ``quat``: tanh, 4, then normalise;
- ``quat_plus``: tanh on x, y, z and a sigmoid on w, then normalise (so w ≥ 0);
- ``matrix``: tanh, 9, then the nearest rotation U·diag(1, 1, det(UVᵀ))·Vᵀ (SVD);
- ``r6``: tanh, 6, then Gram–Schmidt of the two columns;
- ``tangent``, ``euler``, ``rm``: tanh only (every value is valid).

``actor_head = "tanh"`` keeps SB3's plain tanh for every representation (the env still projects).

What the networks see (``network_inputs``): the authors' actor reads observation ‖ desired_goal and
their critic observation ‖ desired_goal ‖ action (`ObservationGoalExtractor`, ``"observation_goal"``);
SB3's default ``CombinedExtractor`` (``"all_keys"``) adds achieved_goal, which on task A repeats the
state (a tangent state then enters the actor as 9 numbers instead of 6).

The heads work in SB3's scaled action space [-1, 1]^d. For quat_plus, whose w lives in [0, 1], SB3
maps scaled w' to w = (w' + 1)/2, so the tanh output's w' gives the sigmoid w = σ(2z); the head
normalises (x, y, z, w) and returns w scaled back, 2w − 1. ``quat_plus_head = "sigmoid"`` gives the
authors' orientation actor's w = σ(z) instead: the trunk's last tanh takes z/2 on w (2σ(z) − 1 =
tanh(z/2)), so the same head then yields σ(z). The same layouts and the same degenerate
rules as the wheel's `project` (quaternions (x, y, z, w), matrix row-major, r6 = [column 1,
column 2]; a zero quaternion is the identity), which the tests check against it.
"""

from __future__ import annotations

import numpy as np
import lierl_orientation as lo
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from stable_baselines3.td3.policies import Actor, MultiInputPolicy

ACTOR_HEADS = ("manifold", "tanh")
QUAT_PLUS_HEADS = ("sigmoid_2z", "sigmoid")


class HalfTanhAt(th.nn.Module):
    """The trunk's last tanh with column `index` at half its input: tanh(z/2) = 2σ(z) − 1 there."""

    def __init__(self, index: int):
        super().__init__()
        self.index = index

    def forward(self, z: th.Tensor) -> th.Tensor:
        half = th.ones(z.shape[-1], dtype=z.dtype, device=z.device)
        half[self.index] = 0.5
        return th.tanh(z * half)
NETWORK_INPUTS = ("observation_goal", "all_keys")
_EPS = 1e-12


class ObservationGoalExtractor(BaseFeaturesExtractor):
    """The authors' network input: ``observation`` ‖ ``desired_goal``, flattened (achieved_goal, which
    the observation already holds, is left out)."""

    KEYS = ("observation", "desired_goal")

    def __init__(self, observation_space: spaces.Dict):
        missing = [k for k in self.KEYS if k not in observation_space.spaces]
        if missing:
            raise ValueError(f"the observation has no {missing[0]!r} key (keys: {', '.join(observation_space.spaces)})")
        size = sum(int(np.prod(observation_space[k].shape)) for k in self.KEYS)
        super().__init__(observation_space, features_dim=size)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return th.cat([th.flatten(observations[k], start_dim=1) for k in self.KEYS], dim=1)


def features_extractor(network_inputs: str) -> type[BaseFeaturesExtractor]:
    if network_inputs not in NETWORK_INPUTS:
        raise ValueError(f"unknown network_inputs {network_inputs!r} (known: {', '.join(NETWORK_INPUTS)})")
    return ObservationGoalExtractor if network_inputs == "observation_goal" else CombinedExtractor


def _normalise(x: th.Tensor) -> th.Tensor:
    norm = x.norm(dim=-1, keepdim=True)
    return x / norm.clamp_min(_EPS)


def _quat(y: th.Tensor) -> th.Tensor:
    norm = y.norm(dim=-1, keepdim=True)
    identity = th.zeros_like(y)
    identity[..., 3] = 1.0
    return th.where(norm > _EPS, y / norm.clamp_min(_EPS), identity)


def _quat_plus(y: th.Tensor) -> th.Tensor:
    q = th.cat([y[..., :3], (y[..., 3:] + 1.0) * 0.5], dim=-1)  # w in [0, 1]
    q = _quat(q)
    return th.cat([q[..., :3], 2.0 * q[..., 3:] - 1.0], dim=-1)


def _matrix(y: th.Tensor) -> th.Tensor:
    m = y.reshape(*y.shape[:-1], 3, 3)
    u, _, vh = th.linalg.svd(m)
    d = th.linalg.det(u @ vh).sign()
    d = th.where(d == 0, th.ones_like(d), d)
    ones = th.ones_like(d)
    u = u * th.stack([ones, ones, d], dim=-1).unsqueeze(-2)  # U·diag(1, 1, det)
    return (u @ vh).reshape(y.shape)


def _r6(y: th.Tensor) -> th.Tensor:
    a1, a2 = y[..., :3], y[..., 3:]
    b1 = _normalise(a1)
    b2 = _normalise(a2 - (a2 * b1).sum(dim=-1, keepdim=True) * b1)
    return th.cat([b1, b2], dim=-1)


_HEADS = {"quat": _quat, "quat_plus": _quat_plus, "matrix": _matrix, "r6": _r6}


def head(action_repr: str, actor_head: str = "manifold", offset: int = 0):
    """The function applied to the trunk's tanh output, or None for a plain tanh. The rotation is the
    slice ``offset : offset + size`` of the action (task C's action is translation ‖ rotation ‖ gripper,
    offset 3); the rest passes through unchanged."""
    if actor_head not in ACTOR_HEADS:
        raise ValueError(f"unknown actor head {actor_head!r} (known: {', '.join(ACTOR_HEADS)})")
    fn = _HEADS.get(action_repr) if actor_head == "manifold" else None
    if fn is None or offset == 0:
        return fn
    end = offset + lo.action_size(action_repr)

    def sliced(y: th.Tensor) -> th.Tensor:
        return th.cat([y[..., :offset], fn(y[..., offset:end]), y[..., end:]], dim=-1)

    return sliced


class HeadActor(Actor):
    """SB3's TD3/DDPG actor with a head after its tanh."""

    def __init__(self, *args, head_fn=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.head_fn = head_fn

    def forward(self, obs: th.Tensor) -> th.Tensor:
        out = super().forward(obs)
        if self.head_fn is None:
            return out
        with th.autocast(device_type=out.device.type, enabled=False):  # SVD and norms in float32
            return self.head_fn(out.float())


class HeadPolicy(MultiInputPolicy):
    """SB3's MultiInputPolicy (dict observations) whose actors carry the representation's head."""

    def __init__(
        self, *args, action_repr: str, actor_head: str = "manifold", rotation_offset: int = 0,
        network_inputs: str = "observation_goal", quat_plus_head: str = "sigmoid_2z", **kwargs,
    ):
        if quat_plus_head not in QUAT_PLUS_HEADS:
            raise ValueError(f"unknown quat_plus head {quat_plus_head!r} (known: {', '.join(QUAT_PLUS_HEADS)})")
        self.quat_plus_head = quat_plus_head
        # make_actor runs inside super().__init__: what it needs is set before it.
        self.half_tanh_index = rotation_offset + 3 if action_repr == "quat_plus" and quat_plus_head == "sigmoid" else None
        self.head_fn = head(action_repr, actor_head, rotation_offset)
        kwargs.setdefault("features_extractor_class", features_extractor(network_inputs))
        super().__init__(*args, **kwargs)
        self.network_inputs = network_inputs
        # In-place ReLUs: the same values and gradients (a Linear does not keep its output for its
        # backward), one 4 MB allocation and write fewer per layer and batch of 4,096.
        for module in self.modules():
            if isinstance(module, th.nn.ReLU):
                module.inplace = True
        self.action_repr, self.actor_head, self.rotation_offset = action_repr, actor_head, rotation_offset
        size = self.action_space.shape[0]
        if not rotation_offset + lo.action_size(action_repr) <= size:
            raise ValueError(f"the action has {size} numbers: no {action_repr} rotation at offset {rotation_offset}")

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "action_repr": self.action_repr, "actor_head": self.actor_head,
                "rotation_offset": self.rotation_offset, "network_inputs": self.network_inputs,
                "quat_plus_head": self.quat_plus_head}

    def make_actor(self, features_extractor=None) -> HeadActor:
        kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        actor = HeadActor(**kwargs, head_fn=self.head_fn)
        if self.half_tanh_index is not None:
            assert isinstance(actor.mu[-1], th.nn.Tanh), "SB3's actor ends in its tanh"
            actor.mu[-1] = HalfTanhAt(self.half_tanh_index)
        return actor.to(self.device)
