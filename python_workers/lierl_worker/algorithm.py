"""The paper's DDPG+HER (and TD3) as small subclasses of SB3's, with the knobs SB3 lacks.

- Exploration (SPEC §4): per sample, with probability 1 − p add N(0, σ), with probability p replace
  the action by a uniform one, then clip (`_sample_action`), in the env's action units
  (``noise_space = "env"``, the authors': quat_plus's w in [0, 1] gets the same σ as the other
  numbers) or in SB3's rescaled [-1, 1] space (``"scaled"``, where w's σ is halved). The policy acts
  from the first step (``warmup_actions = "policy"``, the authors'); ``learning_starts`` then only
  delays the first training call (HER samples finished episodes only), or, with ``"uniform"``,
  SB3's uniform actions fill the buffer until then.
- Minibatches (``minibatches``): the critic and the actor each draw their own per gradient step
  (``"independent"``, the authors'), or share one (``"shared"``, SB3's).
- HER (`PaperHerReplayBuffer`): the "future" goal of the transition at step t of an episode is the
  achieved goal of a uniformly drawn step t' ∈ [t, T−1] before its action (``her_future_start =
  "current"``, the authors'), or after it (``"next"``, SB3's: the achieved goals of steps t+1 … T).
- The update (`train`): TD targets clamped to [−1/(1−γ), 0] (the range of the sparse return),
  gradient-norm clipping of actor and critic, and the target networks soft-updated once per training
  call (the authors') or after every gradient step (SB3's), by `target_update`. The actor's loss runs
  through a frozen critic (the same numbers as SB3's, without the critic weight gradients it
  discards). It also measures the wall seconds spent in gradient updates (SPEC §5 "train time"). With ``update_precision =
  "bfloat16"`` (an opt-in; float32 is the default and what the paper used) the networks' trunks run
  their forward and backward as fused bfloat16 products on CPU (`fused`: float32 master weights,
  optimizer, losses and heads), or under autocast on CUDA. With ``matmul_library = "openblas"`` (an opt-in,
  float32 on CPU) the trunks' products are numpy's OpenBLAS instead of torch's (`openblas`).
- Expert guidance (task C, SPEC §3 C; `configure_expert`): at the start of each training episode an
  env is handed, with probability ``expert_fraction``, to the task's scripted expert for that whole
  episode; its actions go into the replay buffer like the agent's (whole expert episodes, so HER
  relabels successful demonstrations). The draw uses the exploration generator (checkpointed).
- The learn loop (`learn_in_intervals`): SB3's, with a hook between training intervals, where the
  run can be checkpointed and later continued exactly (`checkpoint`).
"""

from __future__ import annotations

import time

import numpy as np
import torch as th
from stable_baselines3 import DDPG, TD3, HerReplayBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.her.goal_selection_strategy import GoalSelectionStrategy
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from lierl_worker import fused, reproducible

HER_FUTURE_STARTS = ("current", "next")



# What each training call records (train.csv; means over its gradient steps): the critic's TD loss
# (summed over its Q-networks, as minimised) and its first Q-network's mean estimate on the batch; the
# actor's loss (−Q of its actions); the mean |component| of the actor's actions in SB3's [-1, 1] space
# and the fraction of components at |a| ≥ SATURATED (the tanh's flat ends, where its gradient vanishes);
# each network's gradient norm before clipping.
from lierl_worker.contract import DIAGNOSTICS  # noqa: E402  (their names and order: the contract's)

SATURATED = 0.99

class PaperHerReplayBuffer(HerReplayBuffer):
    """SB3's HER buffer with the authors' "future" window as an option (``future_start``).

    SB3 relabels the transition at step t with the achieved goal after a uniformly drawn step
    t' ∈ [t, T−1] (``next_observations``: the states s_{t+1} … s_T); the authors with the achieved
    goal before it (``observations``: s_t … s_{T−1}), so a goal can be the state the step started
    from. Both draw one integer per relabelled transition from numpy's global generator.
    """

    def __init__(self, *args, future_start: str = "current", **kwargs):
        if future_start not in HER_FUTURE_STARTS:
            raise ValueError(f"unknown her_future_start {future_start!r} (known: {', '.join(HER_FUTURE_STARTS)})")
        self.future_start = future_start
        self._valid = None
        super().__init__(*args, **kwargs)

    def add(self, *args, **kwargs) -> None:
        self._valid = None
        super().add(*args, **kwargs)

    def __setstate__(self, state) -> None:  # a loaded buffer: recompute what may be sampled
        super().__setstate__(state)
        self._valid = None

    def truncate_last_trajectory(self) -> None:
        self._valid = None
        super().truncate_last_trajectory()

    def sample(self, batch_size: int, env=None):
        """SB3's `HerReplayBuffer.sample`, the same draws and the same tensors bit for bit, in about
        half the time: every key is gathered once for the whole minibatch (real rows first, then the
        relabelled ones, SB3's order) from the flattened (step × env) buffer instead of twice and
        concatenated, no per-transition info dicts are built (the envs' rewards ignore them), and the
        fresh arrays become tensors without another copy. VecNormalize and info copies take SB3's path."""
        if env is not None or self.copy_info_dict or self.device.type != "cpu":
            return super().sample(batch_size, env)
        if self._valid is None:  # the transitions of finished episodes: the same until the next add
            self._valid = np.flatnonzero(self.ep_length > 0)
        if not len(self._valid):
            return super().sample(batch_size, env)  # SB3's error
        sampled = np.random.choice(self._valid, size=batch_size, replace=True)
        batch_indices, env_indices = np.unravel_index(sampled, self.ep_length.shape)
        nb_virtual = int(self.her_ratio * batch_size)
        flat = np.concatenate([sampled[nb_virtual:], sampled[:nb_virtual]])  # real, then virtual
        rows = len(flat) - nb_virtual

        def gather(buffer: np.ndarray) -> np.ndarray:
            if buffer.ndim == 2:
                return buffer.reshape(-1)[flat]
            return np.take(buffer.reshape(-1, *buffer.shape[2:]), flat, axis=0)  # 4× a fancy index for rows

        obs = {key: gather(v) for key, v in self.observations.items()}
        next_obs = {key: gather(v) for key, v in self.next_observations.items()}
        new_goals = self._sample_goals(batch_indices[:nb_virtual], env_indices[:nb_virtual])
        obs["desired_goal"][rows:] = new_goals
        next_obs["desired_goal"][rows:] = new_goals
        relabelled = self.env.env_method(
            "compute_reward", next_obs["achieved_goal"][rows:], new_goals, [{}] * nb_virtual, indices=[0]
        )[0].astype(np.float32)
        rewards = gather(self.rewards)
        rewards[rows:] = relabelled
        dones = gather(self.dones) * (1 - gather(self.timeouts))
        from stable_baselines3.common.type_aliases import DictReplayBufferSamples

        return DictReplayBufferSamples(
            observations={key: th.from_numpy(v) for key, v in obs.items()},
            actions=th.from_numpy(gather(self.actions)),
            next_observations={key: th.from_numpy(v) for key, v in next_obs.items()},
            dones=th.from_numpy(dones).reshape(-1, 1),
            rewards=th.from_numpy(rewards.reshape(-1, 1)),
        )

    def _sample_goals(self, batch_indices: np.ndarray, env_indices: np.ndarray) -> np.ndarray:
        if self.future_start == "next" or self.goal_selection_strategy != GoalSelectionStrategy.FUTURE:
            return super()._sample_goals(batch_indices, env_indices)
        batch_ep_start = self.ep_start[batch_indices, env_indices]
        batch_ep_length = self.ep_length[batch_indices, env_indices]
        current = (batch_indices - batch_ep_start) % self.buffer_size
        chosen = np.random.randint(current, batch_ep_length)
        transition_indices = (chosen + batch_ep_start) % self.buffer_size
        goals = self.observations["achieved_goal"]
        flat = transition_indices * goals.shape[1] + env_indices
        return np.take(goals.reshape(-1, *goals.shape[2:]), flat, axis=0)  # = goals[transition_indices, env_indices]


class PaperUpdates:
    """Mixin for SB3's TD3 family (DDPG is TD3 with one critic, no target noise, no policy delay)."""

    noise_sigma: float = 0.2
    noise_uniform_prob: float = 0.3
    td_target_clamp: bool = True
    grad_clip_norm: float = 5.0
    target_update: str = "per_train_call"
    update_precision: str = "float32"
    _fused_trunks: list = []
    minibatches: str = "independent"
    noise_space: str = "env"
    warmup_actions: str = "policy"
    expert = None  # a policy object with act() -> env-space actions for every env
    expert_fraction: float = 0.0
    expert_envs: np.ndarray | None = None  # which envs the expert acts in this episode
    train_seconds: float = 0.0  # in gradient updates
    collect_seconds: float = 0.0  # in collect_rollouts: env steps, action selection, HER storage, callbacks

    def configure_paper(
        self, *, sigma: float, uniform_prob: float, seed: int, td_target_clamp: bool,
        grad_clip_norm: float, target_update: str, update_precision: str = "float32",
        matmul_library: str = "torch", minibatches: str = "independent", noise_space: str = "env", warmup_actions: str = "policy",
    ) -> None:
        self.noise_sigma = sigma
        self.noise_uniform_prob = uniform_prob
        self.exploration_rng = np.random.default_rng(seed)
        self.td_target_clamp = td_target_clamp
        self.grad_clip_norm = grad_clip_norm
        self.target_update = target_update
        self.update_precision = update_precision
        self._fused_trunks = []
        if update_precision == "bfloat16" and self.device.type == "cpu" and not fused.available(self.device):
            from lierl_worker.job import JobError
            from lierl_worker.provenance import cpu

            raise JobError(
                f"algorithm.update_precision = \"bfloat16\" needs a CPU whose oneDNN multiplies bfloat16 matrices "
                f"(AVX-512; AMX-BF16 or AVX512-BF16 to be fast), and this one ({cpu()['cpu_model']}, "
                f"{' '.join(cpu()['cpu_flags']) or 'no AVX'}) has none: set update_precision = \"float32\" (the "
                "paper's precision; other job ids) or run these jobs on such a CPU")
        if update_precision == "bfloat16" and fused.available(self.device):
            self._fused_trunks = fused.fuse([self.actor, self.actor_target, self.critic, self.critic_target])
        if matmul_library == "openblas":  # float32 on CPU: the job file's check (`job.parse`)
            from lierl_worker import openblas

            self._fused_trunks = openblas.fuse([self.actor, self.actor_target, self.critic, self.critic_target])
        self.minibatches = minibatches
        self.noise_space = noise_space
        self.warmup_actions = warmup_actions
        self.train_seconds = 0.0
        self.collect_seconds = 0.0
        self.train_rows = []  # one per training call: `DIAGNOSTICS`, means over its gradient steps

    def _setup_learn(self, *args, **kwargs):
        # lierl writes its own metrics; SB3's default logger would leave an empty /tmp/SB3-<date> folder
        # behind every training run that was not given one.
        if not self._custom_logger:
            self.set_logger(Logger(folder=None, output_formats=[]))
        return super()._setup_learn(*args, **kwargs)

    def configure_expert(self, expert, fraction: float) -> None:
        self.expert, self.expert_fraction = expert, fraction
        self.expert_envs = np.zeros(self.n_envs, dtype=bool)

    def _expert_mix(self, scaled: np.ndarray) -> np.ndarray:
        if self.expert is None or self.expert_fraction <= 0:
            return scaled
        fresh = np.asarray(self.env.core.t) == 0  # the first step of a new episode
        if fresh.any():
            self.expert_envs[fresh] = self.exploration_rng.random(int(fresh.sum())) < self.expert_fraction
        if not self.expert_envs.any():
            return scaled
        expert = np.clip(self.policy.scale_action(self.expert.act()), -1.0, 1.0)
        return np.where(self.expert_envs[:, None], expert, scaled).astype(np.float32)

    def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
        rng = self.exploration_rng
        shape = (n_envs, *self.action_space.shape)
        uniform = rng.uniform(-1.0, 1.0, shape).astype(np.float32)  # scaled: uniform on the box once unscaled
        if self.warmup_actions == "uniform" and self.num_timesteps < learning_starts:
            scaled = uniform
        else:
            policy_action, _ = self.predict(self._last_obs, deterministic=True)
            noise = rng.normal(0.0, self.noise_sigma, shape).astype(np.float32)
            replace = rng.random((n_envs, 1)) < self.noise_uniform_prob
            if self.noise_space == "env":
                low, high = self.action_space.low, self.action_space.high
                noisy = np.asarray(policy_action, dtype=np.float32) + noise
                action = np.clip(np.where(replace, self.policy.unscale_action(uniform), noisy), low, high)
                scaled = np.clip(self.policy.scale_action(action), -1.0, 1.0)
            else:
                greedy = self.policy.scale_action(policy_action)
                scaled = np.clip(np.where(replace, uniform, greedy + noise), -1.0, 1.0)
        scaled = self._expert_mix(scaled)
        # Scaled actions live in [-1, 1]; unscaling maps quat_plus's w onto [0, 1].
        return self.policy.unscale_action(scaled), scaled

    def _clip(self, parameters) -> float:
        """Clip the gradients' norm (where `grad_clip_norm` > 0); return their norm before clipping."""
        parameters = list(parameters)
        if self.grad_clip_norm > 0:
            return float(th.nn.utils.clip_grad_norm_(parameters, self.grad_clip_norm))
        grads = [p.grad.detach() for p in parameters if p.grad is not None]
        return float(th.linalg.vector_norm(th.stack([th.linalg.vector_norm(g) for g in grads]))) if grads else 0.0

    def _soft_update(self) -> None:
        polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
        polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
        polyak_update(self.critic_batch_norm_stats, self.critic_batch_norm_stats_target, 1.0)
        polyak_update(self.actor_batch_norm_stats, self.actor_batch_norm_stats_target, 1.0)

    def td_targets(self, rewards, dones, next_q):
        targets = rewards + (1 - dones) * self.gamma * next_q
        if self.td_target_clamp:
            targets = targets.clamp(-1.0 / (1.0 - self.gamma), 0.0)
        return targets

    def _autocast(self):
        if self._fused_trunks:
            return fused.fused_updates(self._fused_trunks)
        enabled = self.update_precision == "bfloat16"
        return th.autocast(device_type=self.device.type, dtype=th.bfloat16, enabled=enabled)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        start = time.perf_counter()
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        # The training call's diagnostics (train.csv, `TRAIN_COLUMNS`): sums over its gradient steps of
        # values the update computes anyway; read, never fed back, so no number of the run changes.
        sums = dict.fromkeys(DIAGNOSTICS, 0.0)
        critic_steps = actor_steps = 0
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            with th.no_grad(), self._autocast():
                next_actions = self.actor_target(data.next_observations)
                if self.target_policy_noise > 0:  # TD3's target smoothing
                    noise = th.randn_like(next_actions) * self.target_policy_noise
                    noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
                    next_actions = (next_actions + noise).clamp(-1, 1)
                next_q = th.cat(self.critic_target(data.next_observations, next_actions), dim=1)
                next_q, _ = th.min(next_q, dim=1, keepdim=True)
                targets = self.td_targets(data.rewards, data.dones, next_q.float())
            with self._autocast():
                current = self.critic(data.observations, data.actions)
            critic_loss = sum(F.mse_loss(q.float(), targets) for q in current)
            self.critic.optimizer.zero_grad()
            with reproducible.batch_sums_on_one_thread():
                critic_loss.backward()
            sums["critic_grad_norm"] += self._clip(self.critic.parameters())
            self.critic.optimizer.step()
            critic_steps += 1
            sums["critic_loss"] += float(critic_loss.detach())
            sums["q_mean"] += float(current[0].detach().float().mean())

            if self._n_updates % self.policy_delay == 0:
                if self.minibatches == "independent":  # the authors': the actor draws its own
                    data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
                # The critic is frozen for the actor's loss: its backward then computes only the
                # gradients that flow into the actor, not the critic's weight gradients, which SB3
                # computes and the next critic step zeroes unused (~9 % of an update's FLOPs).
                self.critic.requires_grad_(False)
                try:
                    with self._autocast():
                        actions = self.actor(data.observations)
                        q = self.critic.q1_forward(data.observations, actions)
                    actor_loss = -q.float().mean()
                    self.actor.optimizer.zero_grad()
                    with reproducible.batch_sums_on_one_thread():
                        actor_loss.backward()
                finally:
                    self.critic.requires_grad_(True)
                sums["actor_grad_norm"] += self._clip(self.actor.parameters())
                self.actor.optimizer.step()
                actor_steps += 1
                sums["actor_loss"] += float(actor_loss.detach())
                magnitude = actions.detach().float().abs()
                sums["action_abs_mean"] += float(magnitude.mean())
                sums["action_saturated"] += float((magnitude >= SATURATED).float().mean())
                if self.target_update == "per_gradient_step":
                    self._soft_update()
        if self.target_update == "per_train_call":
            self._soft_update()
        self.train_seconds += time.perf_counter() - start
        row = {"env_steps": self.num_timesteps, "updates": self._n_updates}
        for key, total in sums.items():
            steps = critic_steps if key in ("critic_loss", "q_mean", "critic_grad_norm") else actor_steps
            row[key] = total / steps if steps else ""
        self.train_rows.append(row)

    def learn_in_intervals(self, total_timesteps: int, callback, after_interval, resumed: bool = False) -> None:
        """`OffPolicyAlgorithm.learn` with `after_interval()` called after each training interval.

        There (a rollout of `train_freq` steps stored, then its training call) the run holds no
        half-done step, so a checkpoint taken in `after_interval` continues exactly. `resumed`: the
        model's counters and last observation were restored, so neither is reset (the env is not
        reset either: SB3 keeps ``_last_obs`` when ``reset_num_timesteps`` is false).
        """
        remaining = total_timesteps - self.num_timesteps if resumed else total_timesteps
        total, callback = self._setup_learn(remaining, callback, reset_num_timesteps=not resumed)
        callback.on_training_start(locals(), globals())
        while self.num_timesteps < total:
            start = time.perf_counter()
            rollout = self.collect_rollouts(
                self.env, callback=callback, train_freq=self.train_freq, replay_buffer=self.replay_buffer,
                action_noise=self.action_noise, learning_starts=self.learning_starts, log_interval=None,
            )
            self.collect_seconds += time.perf_counter() - start
            if not rollout.continue_training:
                break
            if self.num_timesteps > 0 and self.num_timesteps > self.learning_starts:
                gradient_steps = self.gradient_steps if self.gradient_steps >= 0 else rollout.episode_timesteps
                if gradient_steps > 0:
                    self.train(batch_size=self.batch_size, gradient_steps=gradient_steps)
            after_interval()
        callback.on_training_end()


class PaperDDPG(PaperUpdates, DDPG):
    pass


class PaperTD3(PaperUpdates, TD3):
    pass


ALGORITHM_CLASSES = {"ddpg": PaperDDPG, "td3": PaperTD3}
