"""The authors' action modes (rel, rel_scale, abs) and quaternion sign conventions (continuous,
sign_preserving) of the wheel, against an independent numpy/scipy reference written from the authors'
description (SPEC §2; so3_primer's env and `tests/unit/test_max_angle.py`): every mode of every
action, both signs; where a quat state flips; the reward and HER unaffected; and, per mode, a
reference controller that still solves task A."""

import itertools
import math

import lierl_orientation as lo
import numpy as np
import pytest
from scipy.spatial.transform import Rotation as R

from lierl_worker.envs.direct import DirectOrientationVecEnv

PI = math.pi
EULER_SCALE = np.array([PI, PI / 2, PI])
MAX_ANGLE = 0.1 * PI
MODES = ("rel", "rel_scale", "abs")
SIGNS = ("continuous", "sign_preserving")


def qmul(a, b):
    """Hamilton product of (x, y, z, w) quaternions, signs as they come."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], axis=-1)


def conj(q):
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def unit(q):
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def pow_signed(q, t):
    """The authors' `jax_rot_pow`: q**t along the short geodesic, q's sign kept."""
    t = np.broadcast_to(np.asarray(t, dtype=float), q.shape[:-1])
    p = R.from_rotvec(R.from_quat(q).as_rotvec() * t[..., None]).as_quat()  # w >= 0
    return np.where(q[..., 3:] < 0, -p, p)


def svd_projection(a):
    u, _, vt = np.linalg.svd(a.reshape(-1, 3, 3))
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def gram_schmidt(a):
    b1 = unit(a[:, 0:3])
    b2 = unit(a[:, 3:6] - np.sum(a[:, 3:6] * b1, axis=1, keepdims=True) * b1)
    return np.stack([b1, b2, np.cross(b1, b2)], axis=2)


def rm_step(q, v):
    """(v, 0) at the identity, parallel-transported on S³ to q, then the sphere exponential at q."""
    v4 = np.concatenate([v, np.zeros((len(v), 1))], axis=1)
    p = np.zeros_like(q)
    p[:, 3] = 1.0
    w = v4 - np.sum(q * v4, axis=1, keepdims=True) / (1.0 + q[:, 3:4]) * (p + q)
    n = np.linalg.norm(w, axis=1, keepdims=True)
    return unit(q * np.cos(n) + w / np.maximum(n, 1e-300) * np.sin(n))


def euler_factor(step_len):
    return {0.05: 0.0244, 0.1: 0.0488, 0.2: 0.0976}.get(round(step_len, 12), 0.488 * step_len)


def mapped(action_repr, a):
    """The relative (or, in abs, target) rotation of a quat/quat_plus/matrix/r6 action, with the sign
    scipy gives it (the authors' JR.from_quat / from_matrix)."""
    if action_repr in ("quat", "quat_plus"):
        return unit(a)
    if action_repr == "matrix":
        return R.from_matrix(svd_projection(a)).as_quat()
    return R.from_matrix(gram_schmidt(a)).as_quat()


def reference_step(s, a, action_repr, mode, sign, max_angle=MAX_ANGLE, tangent_scale=lo.DEFAULT_TANGENT_SCALE):
    step_len = max_angle / PI
    s = unit(s)
    if action_repr == "tangent":
        scale = {"rel": tangent_scale, "rel_scale": max_angle, "abs": PI}[mode]
        d = R.from_rotvec(a * scale).as_quat()
        des = d if mode == "abs" else qmul(s, d)
    elif action_repr == "euler":
        inc = a * EULER_SCALE * (euler_factor(step_len) if mode == "rel_scale" else 1.0)
        des = R.from_euler("xyz", inc if mode == "abs" else R.from_quat(s).as_euler("xyz") + inc).as_quat()
    elif action_repr == "rm":
        if mode == "abs":
            des = rm_step(np.tile([0.0, 0, 0, 1], (len(s), 1)), a * PI / 2)
        else:
            des = rm_step(s, a * (max_angle / 2 if mode == "rel_scale" else 1.0))
    else:
        d = mapped(action_repr, a)
        if mode == "rel_scale":
            d = pow_signed(d, step_len)
        des = d if mode == "abs" else qmul(s, d)
    delta = qmul(conj(s), unit(des))
    theta = R.from_quat(delta).magnitude()
    f = np.minimum(1.0, max_angle / np.maximum(theta, 1e-300))
    if sign == "sign_preserving":
        return unit(qmul(s, pow_signed(delta, f))), delta
    nxt = R.from_rotvec(R.from_quat(delta).as_rotvec() * f[:, None]).as_quat()
    nxt = qmul(s, nxt)
    return nxt * np.where(np.sum(nxt * s, axis=1) < 0, -1.0, 1.0)[:, None], delta


def random_actions(action_repr, n, rng):
    a = rng.uniform(-1, 1, (n, lo.action_size(action_repr)))
    if action_repr == "quat_plus":
        a[:, 3] = np.abs(a[:, 3])
    return a


@pytest.mark.parametrize("action_repr,mode,sign", list(itertools.product(lo.ACTION_REPRESENTATIONS, MODES, SIGNS)))
def test_the_wheel_steps_as_the_authors_modes(action_repr, mode, sign):
    rng = np.random.default_rng(hash((action_repr, mode, sign)) % 2**32)
    s = lo.random_quat(500, 1)
    a = random_actions(action_repr, 500, rng)
    got = lo.apply_action(s, a, action_repr, MAX_ANGLE, action_mode=mode, quat_sign=sign)
    want, delta = reference_step(s, a, action_repr, mode, sign)
    # The same rotation always; under sign_preserving the same quaternion too, but where δ's w is so
    # near 0 that rounding may decide its sign.
    assert np.all(lo.distance(got, want) < 1e-9)
    decided = np.abs(delta[:, 3]) > 1e-9 if sign == "sign_preserving" else np.ones(len(s), bool)
    np.testing.assert_allclose(got[decided], want[decided], rtol=0, atol=1e-9)
    assert np.all(lo.distance(s, got) <= MAX_ANGLE + 1e-9)


@pytest.mark.parametrize("action_repr", lo.ACTION_REPRESENTATIONS)
def test_rel_with_the_continuous_sign_is_the_study_bit_for_bit(action_repr):
    rng = np.random.default_rng(3)
    s = lo.random_quat(300, 2)
    a = random_actions(action_repr, 300, rng)
    study = lo.apply_action(s, a, action_repr, MAX_ANGLE)
    same = lo.apply_action(s, a, action_repr, MAX_ANGLE, action_mode="rel", quat_sign="continuous")
    assert study.tobytes() == same.tobytes()


@pytest.mark.parametrize("mode", MODES)
def test_a_quat_state_flips_under_the_authors_sign_only(mode):
    """The authors' dynamics flip a quat state whenever the relative rotation has w < 0; lierl's never."""
    flips = {}
    for sign in SIGNS:
        env = DirectOrientationVecEnv(64, state_repr="quat", action_repr="quat", action_mode=mode, quat_sign=sign)
        env.seed(4)
        obs = env.reset()
        rng = np.random.default_rng(5)
        count = 0
        for _ in range(40):
            before = obs["observation"].copy()
            a = random_actions("quat", 64, rng).astype(np.float32)
            obs, reward, done, infos = env.step(a)
            kept = ~done
            count += int(np.sum(np.sum(before[kept] * obs["observation"][kept], axis=1) < 0))
            # The reward is the angle's, whatever the sign: HER's relabelled rewards agree with it,
            # and a flipped achieved goal is the same goal.
            achieved = np.stack([info["terminal_observation"]["achieved_goal"] if d else obs["achieved_goal"][i]
                                 for i, (d, info) in enumerate(zip(done, infos))])
            desired = np.stack([info["terminal_observation"]["desired_goal"] if d else obs["desired_goal"][i]
                                for i, (d, info) in enumerate(zip(done, infos))])
            np.testing.assert_array_equal(env.core.compute_reward(achieved, desired), reward)
            np.testing.assert_array_equal(env.core.compute_reward(-achieved, desired), reward)
        flips[sign] = count
    assert flips["continuous"] == 0
    if mode == "abs":
        # abs: the action is the target, δ = s⁻¹·a: its sign depends on the state's, flips still happen.
        assert flips["sign_preserving"] > 0
    else:
        # rel, rel_scale: δ is the action's own rotation; half the random actions have w < 0.
        assert flips["sign_preserving"] > 0.3 * 64 * 39


# --- per mode, a reference controller still solves task A ----------------------------------------------

def log_sphere(x, g):
    """The sphere logarithm at x of g (g's sign chosen in x's hemisphere): a tangent vector at x."""
    g = g * np.where(np.sum(x * g, axis=1) < 0, -1.0, 1.0)[:, None]
    c = np.clip(np.sum(x * g, axis=1, keepdims=True), -1.0, 1.0)
    u = g - c * x
    n = np.linalg.norm(u, axis=1, keepdims=True)
    return u / np.maximum(n, 1e-300) * np.arccos(c)


def transport_to_identity(x, w):
    """Parallel transport on S³ of w (tangent at x) back to the identity, as (v, 0): v."""
    p = np.zeros_like(x)
    p[:, 3] = 1.0
    v = w - np.sum(p * w, axis=1, keepdims=True) / (1.0 + x[:, 3:4]) * (x + p)
    return v[:, :3]


def shrink(v):
    """v scaled into [-1, 1]^d as a whole (its direction kept)."""
    return v / np.maximum(1.0, np.max(np.abs(v), axis=1, keepdims=True))


def controller(action_repr, mode, s, g):
    """An action that moves state s (n, 4) towards goal g in `mode`."""
    step_len = MAX_ANGLE / PI
    target = g if mode == "abs" else qmul(conj(s), g)  # the target rotation, or the relative one
    if action_repr == "tangent":
        tau = R.from_quat(target).as_rotvec()
        return shrink(tau / {"rel": lo.DEFAULT_TANGENT_SCALE, "rel_scale": MAX_ANGLE, "abs": PI}[mode])
    if action_repr in ("quat", "quat_plus"):
        return lo.project(target, action_repr)
    if action_repr == "matrix":
        return R.from_quat(target).as_matrix().reshape(-1, 9)
    if action_repr == "r6":
        m = R.from_quat(target).as_matrix()
        return np.concatenate([m[:, :, 0], m[:, :, 1]], axis=1)
    if action_repr == "euler":
        if mode == "abs":
            return R.from_quat(g).as_euler("xyz") / EULER_SCALE
        diff = R.from_quat(g).as_euler("xyz") - R.from_quat(s).as_euler("xyz")
        diff = (diff + PI) % (2 * PI) - PI
        return np.clip(diff / (EULER_SCALE * (euler_factor(step_len) if mode == "rel_scale" else 1.0)), -1, 1)
    # rm
    if mode == "abs":
        v = log_sphere(np.tile([0.0, 0, 0, 1], (len(g), 1)), g)[:, :3]
        return shrink(v / (PI / 2))
    v = transport_to_identity(s, log_sphere(s, g))
    return shrink(v / (MAX_ANGLE / 2 if mode == "rel_scale" else 1.0))


@pytest.mark.parametrize("action_repr,mode", list(itertools.product(lo.ACTION_REPRESENTATIONS, MODES)))
def test_a_reference_controller_solves_the_task_in_every_mode(action_repr, mode):
    env = DirectOrientationVecEnv(32, state_repr="quat", action_repr=action_repr, action_mode=mode)
    env.seed(6)
    env.reset()
    reward = None
    for _ in range(50):
        s, g = env.core.state, env.core.goal
        _, reward, _, _ = env.step(controller(action_repr, mode, unit(s), unit(g)).astype(np.float32))
    assert np.all(reward == 0), f"{np.sum(reward != 0)} of 32 episodes end outside the threshold"


def test_modes_and_signs_are_checked_by_name():
    with pytest.raises(ValueError, match="unknown action mode 'relative'; valid names are 'rel', 'rel_scale', 'abs'"):
        lo.apply_action(np.array([0.0, 0, 0, 1]), np.zeros(3), "tangent", MAX_ANGLE, action_mode="relative")
    with pytest.raises(ValueError, match="unknown quaternion sign convention 'authors'"):
        lo.DirectOrientationBatch(2, quat_sign="authors")
    with pytest.raises(ValueError, match="finite in the rel_scale mode"):
        lo.apply_action(np.array([0.0, 0, 0, 1]), np.zeros(3), "tangent", math.inf, action_mode="rel_scale")
    assert lo.ACTION_MODES == MODES and lo.QUAT_SIGNS == SIGNS
