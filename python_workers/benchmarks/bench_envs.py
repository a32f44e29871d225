"""Benchmark: env steps per second of the study's tasks, single thread, one process, side by side.

Task A (direct orientation control), 32 parallel environments, for each state/action pair of the
time table's diagonal (and tangent/rm):
  (a) the wheel's `DirectOrientationBatch.step` alone (preallocated buffers): action map, max-angle
      truncation, reward, truncation, autoreset, observation encoding, final observations;
  (b) the full SB3 `DirectOrientationVecEnv` step (`step_async` + `step_wait`), infos included;
  (c) a plain numpy/scipy implementation of task A with the same semantics (`NumpyDirectVecEnv`
      below: scipy's Rotation for the math, numpy for the rest, a Python loop only for the infos),
      once without infos (the same work as (a)) and once with them (the same work as (b)).
Each timing is the median of several repeats of a loop of steps sized to run ~0.2 s, so autoreset
(every 50 steps, all copies at once, as in training) is amortised as it is in a run. Writes
results/envs.md and prints it.

`NumpyDirectVecEnv` is also the reference the tests check the wheel's stepper against
(tests/test_direct_env.py), so "the same semantics" is tested, not claimed.
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

if __name__ == "__main__":  # single thread; only when run, not when the tests import the reference
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy

import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy.spatial.transform import Rotation as R  # noqa: E402

N_ENVS = 32
OUT = Path(__file__).parent / "results" / "envs.md"
PAIRS = [("tangent", "tangent"), ("matrix", "matrix"), ("r6", "r6"), ("quat", "quat"),
         ("quat_plus", "quat_plus"), ("euler", "euler"), ("tangent", "rm")]
TARGET_US = 20.0  # issue: a step of 32 envs in the wheel under 20 µs ...
TARGET_SPEEDUP = 20.0  # ... and at least 20× faster than the numpy version
SIZES = {"tangent": 3, "matrix": 9, "r6": 6, "quat": 4, "quat_plus": 4, "euler": 3}
EULER_SCALE = np.array([math.pi, math.pi / 2, math.pi])
SQRT3 = math.sqrt(3.0)


# --- task A in numpy/scipy ------------------------------------------------------------------------

def canonical(q: np.ndarray) -> np.ndarray:
    """quat_plus: w >= 0, ties at w = 0 broken by x, then y, then z >= 0."""
    sign = np.ones(len(q))
    undecided = np.ones(len(q), dtype=bool)
    for k in (3, 0, 1, 2):
        nonzero = undecided & (q[:, k] != 0)
        sign[nonzero & (q[:, k] < 0)] = -1.0
        undecided &= ~nonzero
    return q * sign[:, None]


def encode(q: np.ndarray, state_repr: str) -> np.ndarray:
    """The authors' observation encoding as float32, clipped to the observation bound."""
    rot = R.from_quat(q)
    if state_repr == "tangent":
        x = rot.as_rotvec() * (SQRT3 / math.pi)
    elif state_repr == "matrix":
        x = rot.as_matrix().reshape(-1, 9)
    elif state_repr == "r6":
        m = rot.as_matrix()
        x = np.concatenate([m[:, :, 0], m[:, :, 1]], axis=1)
    elif state_repr == "quat":
        x = q / np.linalg.norm(q, axis=1, keepdims=True)
    elif state_repr == "quat_plus":
        x = canonical(q / np.linalg.norm(q, axis=1, keepdims=True))
    else:
        x = rot.as_euler("xyz") / EULER_SCALE
    bound = SQRT3 if state_repr == "tangent" else 1.0
    obs = x.astype(np.float32)
    return np.clip(obs, -bound, bound, out=obs)


def svd_projection(a: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(a.reshape(-1, 3, 3))
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def gram_schmidt(a: np.ndarray) -> np.ndarray:
    b1 = a[:, 0:3] / np.linalg.norm(a[:, 0:3], axis=1, keepdims=True)
    b2 = a[:, 3:6] - np.sum(a[:, 3:6] * b1, axis=1, keepdims=True) * b1
    b2 /= np.linalg.norm(b2, axis=1, keepdims=True)
    return np.stack([b1, b2, np.cross(b1, b2)], axis=2)  # the columns


def rm_step(q: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(a, 0) at the identity, parallel-transported on S³ to q, then the sphere exponential at q."""
    v = np.concatenate([a, np.zeros((len(a), 1))], axis=1)
    p = np.zeros_like(q)
    p[:, 3] = 1.0
    coef = np.sum(q * v, axis=1, keepdims=True) / (1.0 + q[:, 3:4])
    w = v - coef * (p + q)
    n = np.linalg.norm(w, axis=1, keepdims=True)
    out = q * np.cos(n) + w / np.maximum(n, 1e-300) * np.sin(n)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def desired(state: np.ndarray, actions: np.ndarray, action_repr: str, tangent_scale: float) -> R:
    s = R.from_quat(state)
    if action_repr == "tangent":
        return s * R.from_rotvec(actions * tangent_scale)
    if action_repr in ("quat", "quat_plus"):
        return s * R.from_quat(actions)
    if action_repr == "matrix":
        return s * R.from_matrix(svd_projection(actions))
    if action_repr == "r6":
        return s * R.from_matrix(gram_schmidt(actions))
    if action_repr == "euler":
        return R.from_euler("xyz", s.as_euler("xyz") + actions * EULER_SCALE)
    return R.from_quat(rm_step(state / np.linalg.norm(state, axis=1, keepdims=True), actions))


def dynamics(state, goal, actions, action_repr, max_angle, tangent_scale, success_threshold):
    """SPEC §2–3 A for every copy: (next state in s's hemisphere of S³, angle to the goal, reward)."""
    s = R.from_quat(state)
    delta = (s.inv() * desired(state, actions, action_repr, tangent_scale)).as_rotvec()
    theta = np.linalg.norm(delta, axis=1, keepdims=True)
    scale = np.minimum(1.0, max_angle / np.maximum(theta, 1e-300))
    nxt = (s * R.from_rotvec(delta * scale)).as_quat()
    nxt *= np.where(np.sum(nxt * state, axis=1) < 0, -1.0, 1.0)[:, None]
    angle = (R.from_quat(nxt).inv() * R.from_quat(goal)).magnitude()
    reward = np.where(angle <= success_threshold, 0.0, -1.0).astype(np.float32)
    return nxt, angle, reward


class NumpyDirectVecEnv:
    """Task A for n copies in numpy/scipy, with the semantics of `DirectOrientationVecEnv`: the same
    dynamics, reward, truncation, observation encoding, autoreset with the final observation kept,
    and infos; its own generator (numpy's) for the uniform states and goals."""

    def __init__(self, n, state_repr="tangent", action_repr="tangent", max_angle=0.1 * math.pi,
                 success_threshold=0.1, episode_steps=50, tangent_scale=math.pi / SQRT3, seed=0):
        self.n, self.state_repr, self.action_repr = n, state_repr, action_repr
        self.max_angle, self.success_threshold = max_angle, success_threshold
        self.episode_steps, self.tangent_scale = episode_steps, tangent_scale
        self.rng = np.random.default_rng(seed)
        self.state = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        self.goal = self.state.copy()
        self.t = np.zeros(n, dtype=np.int64)

    def _uniform(self, k: int) -> np.ndarray:
        g = self.rng.standard_normal((k, 4))
        return g / np.linalg.norm(g, axis=1, keepdims=True)

    def _obs(self) -> dict[str, np.ndarray]:
        current = encode(self.state, self.state_repr)
        return {"observation": current, "achieved_goal": current.copy(),
                "desired_goal": encode(self.goal, self.state_repr)}

    def reset(self) -> dict[str, np.ndarray]:
        self.state, self.goal = self._uniform(self.n), self._uniform(self.n)
        self.t[:] = 0
        return self._obs()

    def step_arrays(self, actions: np.ndarray):
        """(observations, reward, done, angle, final observations of the reset copies or None)."""
        self.state, angle, reward = dynamics(
            self.state, self.goal, np.asarray(actions, dtype=np.float64), self.action_repr,
            self.max_angle, self.tangent_scale, self.success_threshold)
        self.t += 1
        done = self.t >= self.episode_steps
        obs = self._obs()
        terminal = None
        if done.any():
            finished = np.flatnonzero(done)
            terminal = {key: value.copy() for key, value in obs.items()}
            self.state[finished] = self._uniform(len(finished))
            self.goal[finished] = self._uniform(len(finished))
            self.t[finished] = 0
            fresh = self._obs()
            for key in obs:
                obs[key][finished] = fresh[key][finished]
        return obs, reward, done, angle, terminal

    def step(self, actions: np.ndarray):
        obs, reward, done, angle, terminal = self.step_arrays(actions)
        infos: list[dict[str, Any]] = [
            {"is_success": s, "angle": a} for s, a in zip((reward == 0.0).tolist(), angle.tolist())
        ]
        if terminal is not None:
            for i in np.flatnonzero(done).tolist():
                infos[i]["terminal_observation"] = {key: value[i] for key, value in terminal.items()}
                infos[i]["TimeLimit.truncated"] = True
        return obs, reward, done, infos


# --- the benchmark --------------------------------------------------------------------------------

def timeit(fn, budget: float = 0.2, repeats: int = 5) -> float:
    """Seconds per call: the median of `repeats` loops sized to run about `budget` seconds."""
    fn()
    start = time.perf_counter()
    for _ in range(10):
        fn()
    one = max((time.perf_counter() - start) / 10, 1e-7)
    loops = max(50, int(budget / one))  # ≥ one episode, so autoreset is always in the mean
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(loops):
            fn()
        samples.append((time.perf_counter() - start) / loops)
    return statistics.median(samples)


def actions_for(action_repr: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """A fixed batch of raw actions in the action space (float32, as SB3 passes them)."""
    a = rng.uniform(-1, 1, (n, 3 if action_repr == "rm" else SIZES[action_repr])).astype(np.float32)
    if action_repr == "quat_plus":
        a[:, 3] = np.abs(a[:, 3])
    return a


def measure(state_repr: str, action_repr: str) -> dict[str, float]:
    import lierl_orientation as lo

    from lierl_worker.envs.direct import DirectOrientationVecEnv

    n = N_ENVS
    actions = actions_for(action_repr, n, np.random.default_rng(0))
    batch = lo.DirectOrientationBatch(n, state_repr, action_repr, seed=0)
    obs = np.empty((3, n, SIZES[state_repr]), dtype=np.float32)
    terminal, reward = np.empty_like(obs), np.empty(n, dtype=np.float32)
    done, angle = np.empty(n, dtype=np.bool_), np.empty(n)
    batch.reset(obs)

    env = DirectOrientationVecEnv(n, state_repr=state_repr, action_repr=action_repr)
    env.seed(0)
    env.reset()

    def vec_step():
        env.step_async(actions)
        env.step_wait()

    baseline = NumpyDirectVecEnv(n, state_repr, action_repr, seed=0)
    baseline.reset()
    return {
        "wheel": timeit(lambda: batch.step(actions, obs, reward, done, angle, terminal)),
        "numpy_core": timeit(lambda: baseline.step_arrays(actions)),
        "vecenv": timeit(vec_step),
        "numpy_vecenv": timeit(lambda: baseline.step(actions)),
    }


def us(seconds: float) -> str:
    return f"{seconds * 1e6:.1f} µs"


def rate(seconds: float) -> str:
    return f"{N_ENVS / seconds / 1e3:,.0f} k"


def mujoco_rows() -> list[str]:
    """Tasks B and C beside their gymnasium-robotics counterparts, measured in this run (bench_arm's loops)."""
    import warnings

    import gymnasium as gym
    import lierl_worker  # noqa: F401  (registers the lierl/ envs)
    from bench_arm import gym_loop
    from bench_arm import rate as steps_per_second
    from lierl_worker.envs.arm import ArmOrientationVecEnv
    from lierl_worker.envs.pickplace import PickPlaceVecEnv

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        fetch = {"arm": gym.make("FetchReach-v4"), "pickplace": gym.make("FetchPickAndPlace-v4")}
    ours = {"arm": ("lierl/ArmOrientation-v0", ArmOrientationVecEnv), "pickplace": ("lierl/PickPlaceOrientation-v0", PickPlaceVecEnv)}
    rng = np.random.default_rng(0)
    out = [
        "Tasks B and C (MuJoCo, 20 substeps of 2 ms per env step), quat_plus state, tangent action: env-steps/s "
        "of one env through `gymnasium.make` (random actions, reset at truncation), of the 32-copy VecEnv that "
        "training steps, and of gymnasium-robotics' counterpart (one env, `gymnasium.make`), in this run.",
        "",
        "| task | lierl, 1 env | lierl VecEnv, 32 copies | gymnasium-robotics | lierl 1 env vs it |",
        "|---|---:|---:|---|---:|",
    ]
    for task, name in (("arm", "FetchReach-v4"), ("pickplace", "FetchPickAndPlace-v4")):
        env_id, vec_class = ours[task]
        single = steps_per_second(*gym_loop(gym.make(env_id, state_repr="quat_plus", action_repr="tangent")))
        vec = vec_class(32, state_repr="quat_plus", action_repr="tangent")
        vec.seed(0)
        vec.reset()
        low, high = vec.action_space.low, vec.action_space.high
        batched = steps_per_second(lambda: vec.step(rng.uniform(low, high, (32, len(low)))), 32)
        theirs = steps_per_second(*gym_loop(fetch[task]))
        label = "B arm" if task == "arm" else "C pickplace"
        out.append(f"| {label} | {single:,.0f} | {batched:,.0f} | {name}: {theirs:,.0f} | {single / theirs:.2f}× |")
    return out + [""]


def main() -> int:
    from bench_common import write_table  # here, not above: the tests import this file as the numpy reference

    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # single thread, single core
    except OSError:
        pass
    import lierl_orientation as lo

    rows = []
    for state_repr, action_repr in PAIRS:
        m = measure(state_repr, action_repr)
        rows.append((state_repr, action_repr, m))
        print(f"{state_repr:>9s}/{action_repr:<9s} wheel {us(m['wheel']):>9s}  numpy {us(m['numpy_core']):>9s}  "
              f"vecenv {us(m['vecenv']):>9s}  numpy vecenv {us(m['numpy_vecenv']):>9s}", file=sys.stderr)
    lines = [
        "# Environment steps: the wheel against numpy/scipy",
        "",
        "Written by `python_workers/benchmarks/bench_envs.py` (`make bench`). Single thread (one core, "
        "`OMP_NUM_THREADS=1`), one process, every column measured in the same run (shared machine: other "
        f"work may have been running). numpy {np.__version__}, "
        f"scipy {scipy.__version__}, lierl_orientation {lo.__version__}.",
        "",
        f"Task A (direct orientation control), one step of **{N_ENVS} parallel environments**, including the "
        "action map, max-angle truncation, reward, truncation and autoreset (every 50 steps, all copies at once, "
        "amortised as in training) and the observation encoding. (a) `DirectOrientationBatch.step` alone, "
        "buffers preallocated; (c) numpy/scipy `NumpyDirectVecEnv.step_arrays`, the same work; (b) the SB3 "
        "`DirectOrientationVecEnv` step (`step_async` + `step_wait`, per-env infos built); (c+) "
        "`NumpyDirectVecEnv.step`, the same with infos. Env-steps/s = 32 / time per step.",
        "",
        f"Targets (issue): (a) under {TARGET_US:.0f} µs and at least {TARGET_SPEEDUP:.0f}× faster than the numpy "
        "version (c). ✗ marks a miss.",
        "",
        "| task | state / action | (a) wheel step | (c) numpy/scipy step | (a) vs (c) | (b) SB3 VecEnv step | "
        "(c+) numpy/scipy VecEnv step | (b) vs (c+) | env-steps/s (a) / (b) / (c+) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    misses = []
    for state_repr, action_repr, m in rows:
        pair = f"{state_repr} / {action_repr}"
        core_speedup = m["numpy_core"] / m["wheel"]
        mark_time = " ✗" if m["wheel"] >= TARGET_US * 1e-6 else ""
        mark_speed = " ✗" if core_speedup < TARGET_SPEEDUP else ""
        if mark_time:
            misses.append(f"{pair}: (a) {us(m['wheel'])} (target < {TARGET_US:.0f} µs)")
        if mark_speed:
            misses.append(f"{pair}: (a) vs (c) {core_speedup:.1f}× (target ≥ {TARGET_SPEEDUP:.0f}×)")
        lines.append(
            f"| A direct | {pair} | {us(m['wheel'])}{mark_time} | {us(m['numpy_core'])} | "
            f"**{core_speedup:.1f}×**{mark_speed} | {us(m['vecenv'])} | {us(m['numpy_vecenv'])} | "
            f"**{m['numpy_vecenv'] / m['vecenv']:.1f}×** | "
            f"{rate(m['wheel'])} / {rate(m['vecenv'])} / {rate(m['numpy_vecenv'])} |"
        )
    lines += ["", "Missed targets: " + ("; ".join(misses) if misses else "none."), ""]
    lines += mujoco_rows()
    text = "\n".join(lines) + "\n"
    write_table(OUT, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
