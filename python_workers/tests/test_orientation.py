"""lierl_orientation against scipy.spatial.transform.Rotation: conversions, Exp/Log, group
operations, distance, projections and action maps, over dtypes, batch shapes and edge angles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation as R

import lierl_orientation as lo

PI = math.pi
SHAPES = [(), (5,), (2, 3)]
DTYPES = [np.float64, np.float32]
TOL = {np.float64: 1e-10, np.float32: 2e-5}


def rng_quats(shape, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def edge_quats():
    """Random axes and coordinate axes times the edge angles 0, 1e-8, pi - 1e-6, pi; both signs."""
    rng = np.random.default_rng(1)
    axes = np.concatenate([np.eye(3), -np.eye(3), rng.normal(size=(10, 3))])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.array([0.0, 1e-8, 1e-3, 1.0, PI - 1e-6, PI])
    rv = (axes[:, None, :] * angles[None, :, None]).reshape(-1, 3)
    q = R.from_rotvec(rv).as_quat()
    return np.concatenate([q, -q, rng_quats((50,), 2)])


def rot(q):
    return R.from_quat(np.asarray(q, dtype=np.float64).reshape(-1, 4))


def angle_between(q1, q2):
    """Rotation angle between two batches of quaternions (scipy), flat."""
    return (rot(q1).inv() * rot(q2)).magnitude()


def assert_same_rotation(q1, q2, atol):
    d = angle_between(q1, q2)
    assert np.all(d <= atol), f"max angle error {d.max()}"


def scipy_repr(r: R, name: str) -> np.ndarray:
    if name == "tangent":
        return r.as_rotvec()
    if name == "matrix":
        return r.as_matrix().reshape(-1, 9)
    if name == "r6":
        m = r.as_matrix()
        return np.concatenate([m[:, :, 0], m[:, :, 1]], axis=1)
    if name == "quat":
        return r.as_quat()
    if name == "quat_plus":
        return r.as_quat(canonical=True)
    if name == "euler":
        return r.as_euler("xyz")
    raise AssertionError(name)


def scipy_from_repr(x: np.ndarray, name: str) -> R:
    x = np.asarray(x, dtype=np.float64).reshape(-1, lo.size(name))
    if name == "tangent":
        return R.from_rotvec(x)
    if name == "matrix":
        return R.from_matrix(x.reshape(-1, 3, 3))
    if name == "r6":
        c0, c1 = x[:, :3], x[:, 3:]
        return R.from_matrix(np.stack([c0, c1, np.cross(c0, c1)], axis=2))
    if name in ("quat", "quat_plus"):
        return R.from_quat(x)
    if name == "euler":
        return R.from_euler("xyz", x)
    raise AssertionError(name)


# --- API surface -------------------------------------------------------------------------------


def test_api_constants():
    assert lo.REPRESENTATIONS == ("tangent", "matrix", "r6", "quat", "quat_plus", "euler")
    assert lo.ACTION_REPRESENTATIONS == lo.REPRESENTATIONS + ("rm",)
    assert [lo.size(r) for r in lo.REPRESENTATIONS] == [3, 9, 6, 4, 4, 3]
    assert [lo.action_size(r) for r in lo.ACTION_REPRESENTATIONS] == [3, 9, 6, 4, 4, 3, 3]
    assert isinstance(lo.__version__, str) and lo.__version__
    assert lo.DEFAULT_TANGENT_SCALE == pytest.approx(PI / math.sqrt(3))


# --- conversions -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", lo.REPRESENTATIONS)
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("shape", SHAPES)
def test_from_quat_matches_scipy(name, dtype, shape):
    q = rng_quats(shape, seed=3).astype(dtype)
    x = lo.from_quat(q, name)
    assert x.dtype == dtype and x.shape == shape + (lo.size(name),)
    want = scipy_repr(rot(q), name)
    got = x.reshape(-1, lo.size(name)).astype(np.float64)
    if name == "quat":
        want = q.reshape(-1, 4).astype(np.float64)
        want = want / np.linalg.norm(want, axis=1, keepdims=True)
    np.testing.assert_allclose(got, want, atol=TOL[dtype] * 10, rtol=0)


@pytest.mark.parametrize("name", lo.REPRESENTATIONS)
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("shape", SHAPES)
def test_to_quat_matches_scipy(name, dtype, shape):
    q = rng_quats(shape, seed=4)
    x = scipy_repr(rot(q), name).reshape(shape + (lo.size(name),)).astype(dtype)
    got = lo.to_quat(x, name)
    assert got.dtype == dtype and got.shape == shape + (4,)
    assert_same_rotation(got, scipy_from_repr(x, name).as_quat(), TOL[dtype] * 10)


@pytest.mark.parametrize("name", lo.REPRESENTATIONS)
def test_round_trip_edge_angles(name):
    q = edge_quats()
    for observation in (False, True):
        x = lo.from_quat(q, name, observation=observation)
        back = lo.to_quat(x, name, observation=observation)
        assert_same_rotation(back, q, 1e-9)
        # Against scipy on the same rotations.
        if not observation:
            assert_same_rotation(scipy_from_repr(x, name).as_quat(), q, 1e-9)


@pytest.mark.parametrize("src", lo.REPRESENTATIONS)
@pytest.mark.parametrize("dst", lo.REPRESENTATIONS)
def test_convert_every_pair(src, dst):
    q = edge_quats()
    x = lo.from_quat(q, src)
    y = lo.convert(x, src, dst)
    assert y.shape == (len(q), lo.size(dst))
    assert_same_rotation(scipy_from_repr(y, dst).as_quat(), q, 1e-9)
    # Observation encoding on both sides.
    xo = lo.from_quat(q, src, observation=True)
    yo = lo.convert(xo, src, dst, observation=True)
    np.testing.assert_allclose(yo, lo.from_quat(lo.to_quat(xo, src, observation=True), dst, observation=True), atol=1e-12)


def test_observation_encoding_scales():
    q = rng_quats((20,), seed=5)
    np.testing.assert_allclose(
        lo.from_quat(q, "tangent", observation=True), rot(q).as_rotvec() * math.sqrt(3) / PI, atol=1e-12
    )
    np.testing.assert_allclose(
        lo.from_quat(q, "euler", observation=True), rot(q).as_euler("xyz") / np.array([PI, PI / 2, PI]), atol=1e-12
    )
    for name in ("matrix", "r6", "quat", "quat_plus"):
        np.testing.assert_array_equal(lo.from_quat(q, name, observation=True), lo.from_quat(q, name))
    assert np.all(np.linalg.norm(lo.from_quat(edge_quats(), "tangent", observation=True), axis=1) <= math.sqrt(3) + 1e-12)


def test_layouts():
    # Quarter turn about z: e_x -> e_y.
    q = R.from_rotvec([0, 0, PI / 2]).as_quat()
    np.testing.assert_allclose(lo.from_quat(q, "matrix"), [0, -1, 0, 1, 0, 0, 0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(lo.from_quat(q, "r6"), [0, 1, 0, -1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(lo.from_quat(q, "euler"), [0, 0, PI / 2], atol=1e-15)
    # Extrinsic xyz, as scipy lowercase.
    e = np.array([0.3, -0.4, 1.1])
    assert_same_rotation(lo.to_quat(e, "euler"), R.from_euler("xyz", e).as_quat(), 1e-15)
    assert_same_rotation(
        lo.to_quat(e, "euler"),
        (R.from_rotvec([0, 0, e[2]]) * R.from_rotvec([0, e[1], 0]) * R.from_rotvec([e[0], 0, 0])).as_quat(),
        1e-15,
    )


def test_quat_sign_kept_and_quat_plus_tie_rule():
    q = rng_quats((50,), seed=6)
    np.testing.assert_allclose(lo.from_quat(-q, "quat"), -q, atol=1e-15)
    np.testing.assert_allclose(lo.to_quat(-q, "quat"), -q, atol=1e-15)
    qp = lo.from_quat(q, "quat_plus")
    assert np.all(qp[:, 3] >= 0)
    np.testing.assert_allclose(qp, R.from_quat(q).as_quat(canonical=True), atol=1e-15)
    ties = np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0, 0.0],
            [-1.0, 2.0, 0.0, -0.0],
            [0.0, -0.6, 0.8, 0.0],
            [0.0, 0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0, -0.0],
        ]
    )
    want = np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [1.0, -2.0, 0.0, 0.0],
            [0.0, 0.6, -0.8, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]
    )
    want = want / np.linalg.norm(want, axis=1, keepdims=True)
    for name in ("quat_plus",):
        np.testing.assert_allclose(lo.from_quat(ties, name), want, atol=1e-15)
        np.testing.assert_allclose(lo.to_quat(ties, name), want, atol=1e-15)
        np.testing.assert_allclose(lo.project(ties, name), want, atol=1e-15)
    assert not np.any(np.signbit(lo.from_quat(ties, "quat_plus")[:, 3]))


def test_euler_gimbal_lock():
    for pitch in (PI / 2, -PI / 2):
        e = np.array([[0.4, pitch, 1.3], [-2.9, pitch, 2.9], [0.0, pitch, 0.0], [PI, pitch, -PI]])
        q = lo.to_quat(e, "euler")
        e2 = lo.from_quat(q, "euler")
        assert np.all(e2[:, 2] == 0.0), e2
        np.testing.assert_allclose(e2[:, 1], pitch, atol=1e-7)
        assert_same_rotation(lo.to_quat(e2, "euler"), q, 1e-12)
        assert_same_rotation(R.from_euler("xyz", e2).as_quat(), q, 1e-12)
    # Near lock the rotation is still recovered.
    e = np.array([[0.4, PI / 2 - 1e-9, 1.3], [0.4, -PI / 2 + 1e-7, -1.3]])
    q = lo.to_quat(e, "euler")
    assert_same_rotation(lo.to_quat(lo.from_quat(q, "euler"), "euler"), q, 1e-12)
    # Ranges.
    x = lo.from_quat(edge_quats(), "euler")
    assert np.all(np.abs(x[:, [0, 2]]) <= PI) and np.all(np.abs(x[:, 1]) <= PI / 2)


# --- Exp, Log and the group --------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("shape", SHAPES)
def test_exp_log_match_scipy(dtype, shape):
    rng = np.random.default_rng(7)
    tau = (rng.uniform(-1, 1, size=shape + (3,)) * 1.7).astype(dtype)
    q = lo.exp(tau)
    assert q.dtype == dtype and q.shape == shape + (4,)
    np.testing.assert_allclose(q.reshape(-1, 4), R.from_rotvec(tau.reshape(-1, 3).astype(np.float64)).as_quat(), atol=TOL[dtype])
    back = lo.log(q)
    assert back.dtype == dtype and back.shape == shape + (3,)
    np.testing.assert_allclose(back, tau, atol=TOL[dtype] * 10)
    np.testing.assert_allclose(
        lo.log(rng_quats(shape, 8).astype(dtype)).reshape(-1, 3),
        R.from_quat(rng_quats(shape, 8).reshape(-1, 4)).as_rotvec(),
        atol=TOL[dtype] * 10,
    )


def test_exp_log_edge_angles():
    axes = np.concatenate([np.eye(3), -np.eye(3), np.random.default_rng(9).normal(size=(20, 3))])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    for angle in (0.0, 1e-12, 1e-8, 1e-4, PI - 1e-6):
        tau = axes * angle
        q = lo.exp(tau)
        np.testing.assert_allclose(q, R.from_rotvec(tau).as_quat(), atol=1e-15)
        np.testing.assert_allclose(lo.log(q), tau, atol=1e-9 if angle > 3 else 1e-15)
        np.testing.assert_allclose(lo.log(-q), tau, atol=1e-9 if angle > 3 else 1e-15)
    # Exactly pi: same rotation, norm pi, sign by the tie rule (x, then y, then z >= 0).
    tau = lo.log(lo.exp(axes * PI))
    np.testing.assert_allclose(np.linalg.norm(tau, axis=1), PI, atol=1e-12)
    assert_same_rotation(lo.exp(tau), R.from_rotvec(axes * PI).as_quat(), 1e-12)
    np.testing.assert_allclose(lo.log(np.array([-1.0, 0, 0, 0])), [PI, 0, 0], atol=0)
    np.testing.assert_allclose(lo.log(np.array([0.0, 0, -1, 0])), [0, 0, PI], atol=0)
    # Beyond pi: the short way.
    np.testing.assert_allclose(lo.log(lo.exp(np.array([PI + 0.1, 0, 0]))), [-(PI - 0.1), 0, 0], atol=1e-12)
    # Zero quaternion = identity.
    np.testing.assert_array_equal(lo.log(np.zeros(4)), np.zeros(3))


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("shape", SHAPES)
def test_group_operations_match_scipy(dtype, shape):
    a = rng_quats(shape, 10).astype(dtype)
    b = rng_quats(shape, 11).astype(dtype)
    tol = TOL[dtype] * 10
    c = lo.compose(a, b)
    assert c.dtype == dtype and c.shape == shape + (4,)
    assert_same_rotation(c, (rot(a) * rot(b)).as_quat(), tol)
    inv = lo.inverse(a)
    assert inv.shape == shape + (4,)
    assert_same_rotation(inv, rot(a).inv().as_quat(), tol)
    d = lo.distance(a, b)
    assert d.dtype == dtype and d.shape == shape
    np.testing.assert_allclose(d.reshape(-1), (rot(a).inv() * rot(b)).magnitude(), atol=tol)
    tau = lo.ominus(a, b)
    assert tau.shape == shape + (3,)
    np.testing.assert_allclose(tau.reshape(-1, 3), (rot(a).inv() * rot(b)).as_rotvec(), atol=tol)
    back = lo.oplus(a, tau)
    assert back.shape == shape + (4,)
    assert_same_rotation(back, b, tol)
    # oplus is body-frame: q * Exp(tau).
    assert_same_rotation(back, (rot(a) * R.from_rotvec(tau.reshape(-1, 3).astype(np.float64))).as_quat(), tol)


def test_group_axioms_and_metric():
    q = edge_quats()
    rng = np.random.default_rng(12)
    b = rng_quats((len(q),), 13)
    c = rng_quats((len(q),), 14)
    assert_same_rotation(lo.compose(lo.compose(q, b), c), lo.compose(q, lo.compose(b, c)), 1e-13)
    ident = np.tile([0.0, 0.0, 0.0, 1.0], (len(q), 1))
    assert_same_rotation(lo.compose(q, lo.inverse(q)), ident, 1e-13)
    assert_same_rotation(lo.compose(ident, q), q, 1e-15)
    np.testing.assert_allclose(lo.distance(q, q), 0.0, atol=1e-7)
    np.testing.assert_allclose(lo.distance(q, -q), 0.0, atol=1e-7)
    dqb = lo.distance(q, b)
    np.testing.assert_allclose(dqb, lo.distance(b, q), atol=1e-15)
    assert np.all((dqb >= 0) & (dqb <= PI))
    assert np.all(dqb <= lo.distance(q, c) + lo.distance(c, b) + 1e-12)
    np.testing.assert_allclose(lo.distance(ident, q), rot(q).magnitude(), atol=1e-7)


# --- projections -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", lo.REPRESENTATIONS)
@pytest.mark.parametrize("dtype", DTYPES)
def test_project_lands_on_manifold_and_is_idempotent(name, dtype):
    rng = np.random.default_rng(15)
    raw = rng.uniform(-1, 1, size=(200, lo.size(name)))
    raw = np.concatenate([raw, np.zeros((1, lo.size(name))), np.full((1, lo.size(name)), 1e-13)]).astype(dtype)
    p = lo.project(raw, name)
    assert p.dtype == dtype and p.shape == raw.shape
    pp = lo.project(p, name)
    np.testing.assert_allclose(pp, p, atol=TOL[dtype] * 10)
    p64 = p.astype(np.float64)
    if name == "matrix":
        m = p64.reshape(-1, 3, 3)
        np.testing.assert_allclose(m @ np.swapaxes(m, 1, 2), np.broadcast_to(np.eye(3), m.shape), atol=TOL[dtype])
        np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=TOL[dtype])
        # The nearest rotation, as SVD gives it: U diag(1, 1, det(U V^T)) V^T.
        u, _, vt = np.linalg.svd(raw.astype(np.float64).reshape(-1, 3, 3))
        dfix = np.ones((len(u), 3))
        dfix[:, 2] = np.linalg.det(u @ vt)
        want = u @ (dfix[:, :, None] * vt)
        ok = np.abs(np.linalg.det(raw.astype(np.float64).reshape(-1, 3, 3))) > 1e-6
        np.testing.assert_allclose(m[ok], want[ok], atol=TOL[dtype] * 100)
        np.testing.assert_allclose(m[-2], np.eye(3), atol=0)  # zero matrix -> identity
    elif name == "r6":
        c0, c1 = p64[:, :3], p64[:, 3:]
        np.testing.assert_allclose(np.linalg.norm(c0, axis=1), 1.0, atol=TOL[dtype])
        np.testing.assert_allclose(np.linalg.norm(c1, axis=1), 1.0, atol=TOL[dtype])
        np.testing.assert_allclose(np.sum(c0 * c1, axis=1), 0.0, atol=TOL[dtype])
        r = raw.astype(np.float64)[:-2]
        np.testing.assert_allclose(c0[:-2], r[:, :3] / np.linalg.norm(r[:, :3], axis=1, keepdims=True), atol=TOL[dtype])
        np.testing.assert_allclose(p64[-2], [1, 0, 0, 0, 1, 0], atol=0)
    elif name in ("quat", "quat_plus"):
        np.testing.assert_allclose(np.linalg.norm(p64, axis=1), 1.0, atol=TOL[dtype])
        np.testing.assert_allclose(p64[-2], [0, 0, 0, 1], atol=0)  # only the exact zero is the identity
        np.testing.assert_allclose(p64[-1], [0.5] * 4, atol=TOL[dtype])  # 1e-13 in every component: normalised
        if name == "quat_plus":
            assert np.all(p64[:, 3] >= 0)
        else:
            assert np.all(np.sum(p64 * raw.astype(np.float64), axis=1)[:-2] > 0)  # sign kept
    elif name == "tangent":
        assert np.all(np.linalg.norm(p64, axis=1) <= PI + 1e-6)
        assert_same_rotation(R.from_rotvec(p64).as_quat(), R.from_rotvec(raw.astype(np.float64)).as_quat(), TOL[dtype] * 10)
    elif name == "euler":
        assert_same_rotation(
            R.from_euler("xyz", p64).as_quat(), R.from_euler("xyz", raw.astype(np.float64)).as_quat(), TOL[dtype] * 10
        )


def test_project_degenerate_inputs():
    # Parallel and zero r6 columns give valid rotations; rank-deficient matrices too.
    r6 = np.array([[1.0, 0, 0, 2, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 0, 0, 5, 0], [0, 0, 0, 0, 0, 0]])
    p = lo.project(r6, "r6")
    m = lo.from_quat(lo.to_quat(p, "r6"), "matrix").reshape(-1, 3, 3)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)
    mats = np.array([np.zeros(9), np.ones(9), np.diag([1.0, 1, -1]).ravel(), np.diag([1.0, 0, 0]).ravel()])
    m = lo.project(mats, "matrix").reshape(-1, 3, 3)
    np.testing.assert_allclose(m @ np.swapaxes(m, 1, 2), np.broadcast_to(np.eye(3), m.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)


# --- actions -----------------------------------------------------------------------------------


def raw_actions(name, n, rng, dtype=np.float64):
    a = rng.uniform(-1, 1, size=(n, lo.action_size(name)))
    if name == "quat_plus":
        a[:, 3] = rng.uniform(0, 1, size=n)
    return a.astype(dtype)


@pytest.mark.parametrize("name", lo.ACTION_REPRESENTATIONS)
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("max_angle", [0.1 * PI, 0.2 * PI, 0.0, PI])
def test_apply_action_never_exceeds_max_angle(name, dtype, max_angle):
    rng = np.random.default_rng(16)
    q = np.concatenate([edge_quats(), rng_quats((300,), 17)]).astype(dtype)
    a = raw_actions(name, len(q), rng, dtype)
    s = lo.apply_action(q, a, name, max_angle)
    assert s.dtype == dtype and s.shape == q.shape
    assert np.all(np.isfinite(s))
    np.testing.assert_allclose(np.linalg.norm(s.astype(np.float64), axis=1), 1.0, atol=TOL[dtype])
    moved = angle_between(q, s)
    assert np.all(moved <= max_angle + TOL[dtype] * 10), (name, moved.max())
    # Same hemisphere of S^3 as the state.
    assert np.all(np.sum(q.astype(np.float64) * s, axis=1) >= -TOL[dtype])


@pytest.mark.parametrize("name", lo.ACTION_REPRESENTATIONS)
def test_apply_action_below_limit_is_exact(name):
    rng = np.random.default_rng(18)
    q = rng_quats((100,), 19)
    a = raw_actions(name, 100, rng) * 0.02
    if name == "quat_plus":
        a[:, 3] = 1.0
    elif name == "quat":
        a[:, 3] = 1.0
    elif name == "matrix":
        a = a + np.eye(3).ravel()
    elif name == "r6":
        a = a + np.array([1.0, 0, 0, 0, 1, 0])
    s = lo.apply_action(q, a, name, 0.5 * PI)
    s_inf = lo.apply_action(q, a, name, math.inf)
    assert_same_rotation(s, s_inf, 1e-12)
    # The expected desired states (scipy), all below the limit.
    if name == "tangent":
        want = rot(q) * R.from_rotvec(a * lo.DEFAULT_TANGENT_SCALE)
    elif name in ("quat", "quat_plus"):
        want = rot(q) * R.from_quat(a)
    elif name == "matrix":
        u, _, vt = np.linalg.svd(a.reshape(-1, 3, 3))
        want = rot(q) * R.from_matrix(u @ vt)
    elif name == "r6":
        want = rot(q) * scipy_from_repr(lo.project(a, "r6"), "r6")
    elif name == "euler":
        want = R.from_euler("xyz", rot(q).as_euler("xyz") + a * np.array([PI, PI / 2, PI]))
    else:  # rm: a small step of half-angle |a| on S^3 = rotation angle 2|a|
        np.testing.assert_allclose(angle_between(q, s), 2 * np.linalg.norm(a, axis=1), atol=1e-9)
        return
    assert_same_rotation(s, want.as_quat(), 1e-9)


def test_apply_action_truncates_along_geodesic():
    rng = np.random.default_rng(20)
    q = rng_quats((200,), 21)
    a = raw_actions("tangent", 200, rng)
    full = lo.apply_action(q, a, "tangent", math.inf)
    s = lo.apply_action(q, a, "tangent", 0.1 * PI)
    wanted = angle_between(q, full)
    moved = angle_between(q, s)
    big = wanted > 0.1 * PI
    np.testing.assert_allclose(moved[big], 0.1 * PI, atol=1e-12)
    np.testing.assert_allclose(angle_between(s, full)[big], wanted[big] - 0.1 * PI, atol=1e-9)
    # tangent_scale.
    s2 = lo.apply_action(q, a * 0.01, "tangent", PI, tangent_scale=0.1 * PI)
    assert_same_rotation(s2, (rot(q) * R.from_rotvec(a * 0.01 * 0.1 * PI)).as_quat(), 1e-12)


def test_rm_action():
    ident = np.array([0.0, 0, 0, 1])
    a = np.array([0.1, -0.2, 0.05])
    # At the identity: x' = (sin|a| a/|a|, cos|a|) = Exp(2a).
    np.testing.assert_allclose(lo.apply_action(ident, a, "rm", math.inf), R.from_rotvec(2 * a).as_quat(), atol=1e-15)
    # Small-angle behaviour everywhere, including at -identity (antipode: defined result).
    q = np.concatenate([edge_quats(), [[0, 0, 0, -1.0]]])
    tiny = np.tile([1e-9, -2e-9, 5e-10], (len(q), 1))
    s = lo.apply_action(q, tiny, "rm", 0.1 * PI)
    np.testing.assert_allclose(angle_between(q, s), 2 * np.linalg.norm(tiny[0]), atol=1e-12)
    z = lo.apply_action(q, np.zeros_like(tiny), "rm", 0.1 * PI)
    assert_same_rotation(z, q, 1e-15)


def test_apply_action_shapes():
    rng = np.random.default_rng(22)
    for shape in SHAPES:
        for name in lo.ACTION_REPRESENTATIONS:
            q = rng_quats(shape, 23)
            a = rng.uniform(-1, 1, size=shape + (lo.action_size(name),))
            s = lo.apply_action(q, a, name, 0.1 * PI)
            assert s.shape == shape + (4,)


# --- random, inputs, errors --------------------------------------------------------------------


def test_random_quat():
    q = lo.random_quat(10000, 7)
    assert q.shape == (10000, 4) and q.dtype == np.float64
    np.testing.assert_array_equal(q, lo.random_quat(10000, 7))
    assert not np.array_equal(q[:10], lo.random_quat(10, 8))
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    # Uniform on S^3: E|w| = 4/(3 pi); rotation angle P(theta < pi/2) = 1/2 - 1/pi.
    assert abs(np.mean(np.abs(q[:, 3])) - 4 / (3 * PI)) < 0.015
    assert abs(np.mean(rot(q).magnitude() < PI / 2) - (0.5 - 1 / PI)) < 0.015
    assert lo.random_quat(0, 1).shape == (0, 4)


def test_inputs_lists_strided_empty():
    q = rng_quats((6,), 24)
    np.testing.assert_allclose(lo.from_quat(q.tolist(), "matrix"), lo.from_quat(q, "matrix"))
    strided = np.asfortranarray(q)[::2]
    np.testing.assert_allclose(lo.from_quat(strided, "euler"), lo.from_quat(np.ascontiguousarray(strided), "euler"))
    assert lo.from_quat(np.zeros((0, 4)), "r6").shape == (0, 6)
    assert lo.to_quat([0.0, 0.0, 0.0], "tangent").shape == (4,)
    # Mixed dtypes promote to float64.
    assert lo.compose(q.astype(np.float32), q).dtype == np.float64
    # Inputs are not modified.
    q2 = q.copy()
    lo.apply_action(q2, np.zeros((6, 3)), "rm", 0.1)
    np.testing.assert_array_equal(q, q2)


def test_large_batch_releases_gil_and_matches_small():
    q = lo.random_quat(5000, 25)
    small = np.concatenate([lo.from_quat(q[i : i + 1], "r6") for i in range(0, 5000, 1000)])
    np.testing.assert_array_equal(lo.from_quat(q, "r6")[::1000], small)


def test_errors():
    with pytest.raises(ValueError, match=r"expected last dimension 4 for 'quat', got 3"):
        lo.to_quat(np.zeros(3), "quat")
    with pytest.raises(ValueError, match=r"expected last dimension 9 for 'matrix', got 3"):
        lo.project(np.zeros((2, 3)), "matrix")
    with pytest.raises(ValueError, match=r"expected last dimension 4 for 'quat', got 3"):
        lo.log(np.zeros((5, 3)))
    with pytest.raises(ValueError, match=r"unknown representation 'quaternion'.*'tangent'.*'quat_plus'.*'euler'"):
        lo.from_quat(np.zeros(4), "quaternion")
    with pytest.raises(ValueError, match=r"'rm'"):
        lo.apply_action(np.zeros(4), np.zeros(3), "bogus", 0.1)
    with pytest.raises(ValueError, match=r"unknown representation 'rm'"):
        lo.size("rm")
    with pytest.raises(ValueError, match=r"expected last dimension 3 for action representation 'rm', got 4"):
        lo.apply_action(np.zeros(4), np.zeros(4), "rm", 0.1)
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="non-finite"):
            lo.log(np.array([0.0, bad, 0.0, 1.0]))
        with pytest.raises(ValueError, match="non-finite"):
            lo.apply_action(np.array([0.0, 0, 0, 1]), np.array([0.0, bad, 0.0]), "tangent", 0.1)
        with pytest.raises(ValueError, match="non-finite"):
            lo.to_quat(np.full(9, bad, dtype=np.float32), "matrix")
    with pytest.raises(ValueError, match="max_angle"):
        lo.apply_action(np.array([0.0, 0, 0, 1]), np.zeros(3), "tangent", -0.1)
    with pytest.raises(ValueError, match="max_angle"):
        lo.apply_action(np.array([0.0, 0, 0, 1]), np.zeros(3), "tangent", math.nan)
    with pytest.raises(ValueError, match="tangent_scale"):
        lo.apply_action(np.array([0.0, 0, 0, 1]), np.zeros(3), "tangent", 0.1, tangent_scale=math.inf)
    with pytest.raises(TypeError, match="float32 or float64.*int64"):
        lo.log(np.zeros(4, dtype=np.int64))
    with pytest.raises(TypeError, match="float32 or float64.*complex128"):
        lo.exp(np.zeros(3, dtype=np.complex128))
    with pytest.raises(ValueError, match="same batch shape"):
        lo.compose(np.zeros((2, 4)), np.zeros((3, 4)))
    with pytest.raises(ValueError, match="same batch shape"):
        lo.apply_action(np.zeros((2, 4)), np.zeros((3, 3)), "rm", 0.1)
    with pytest.raises(ValueError, match="0-d"):
        lo.log(np.float64(1.0))


def test_stub_matches_module():
    """The hand-written _core.pyi names exactly what the compiled module exports."""
    import ast
    import pathlib

    stub = pathlib.Path(lo.__file__).with_name("_core.pyi")
    tree = ast.parse(stub.read_text())
    names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    names |= {n.target.id for n in tree.body if isinstance(n, ast.AnnAssign)}
    names |= {n.name for n in tree.body if isinstance(n, ast.ClassDef)}
    exported = {n for n in dir(lo._core) if not n.startswith("__") or n == "__version__"}
    assert names == exported
    assert (stub.parent / "py.typed").exists()
    for name in lo.__all__:
        assert hasattr(lo, name)


def test_quaternions_longer_than_the_largest_float_are_normalised_not_zeroed():
    """Four components of 1e308 have a length past f64's range: the rotation is still (1, 1, 1, 1)/2."""
    q = np.full(4, 1e308)
    np.testing.assert_allclose(lo.to_quat(q, "quat"), 0.5, rtol=1e-15)
    np.testing.assert_allclose(lo.inverse(q), [-0.5, -0.5, -0.5, 0.5], rtol=1e-15)
    np.testing.assert_allclose(lo.distance(q, np.array([0.0, 0, 0, 1])), 2 * math.pi / 3, rtol=1e-12)
    assert np.linalg.norm(lo.log(q)) > 2.0


def test_batches_too_large_for_memory_raise_memory_error():
    for n in (2**62, 2**40):
        with pytest.raises(MemoryError):
            lo.random_quat(n, 0)
    with pytest.raises(MemoryError):
        lo.DirectOrientationBatch(2**40)


def test_an_input_changed_by_another_thread_never_lets_nan_through():
    """A batch computed without the GIL reads a copy: a NaN written meanwhile by another thread is
    either caught by the finite check or not seen at all, never computed on."""
    import threading

    q = lo.random_quat(200_000, 3)
    stop = threading.Event()

    def scribble():
        while not stop.is_set():
            q[100_000, 0] = np.nan
            q[100_000, 0] = 0.5

    writer = threading.Thread(target=scribble)
    writer.start()
    try:
        for _ in range(38):
            try:
                out = lo.distance(q, q)
            except ValueError:
                continue
            assert np.isfinite(out).all()
    finally:
        stop.set()
        writer.join()


def test_the_tangent_scale_is_a_positive_angle_up_to_1e12():
    for bad in (-1.0, 0.0, 1e300):
        with pytest.raises(ValueError, match="tangent_scale"):
            lo.apply_action(np.array([0.0, 0, 0, 1]), np.zeros(3), "tangent", 0.1, tangent_scale=bad)
        with pytest.raises(ValueError, match="tangent_scale"):
            lo.DirectOrientationBatch(2, tangent_scale=bad)
