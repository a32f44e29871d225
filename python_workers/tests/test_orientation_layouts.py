"""The wheel under every input numpy can hand over (issue: robustness): memory layouts (C, Fortran,
strided, negative strides, 0-size, N-D leading shapes), float32 and float64, and lengths from 1e-300
to 1e300, against scipy's Rotation. The rule for lengths is one, everywhere: a quaternion (or matrix,
or r6 column) is normalised before use, whatever its length; only the exact zero is the identity;
never a silent NaN."""

import lierl_orientation as lo
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

RNG = np.random.default_rng(7)


def layouts(a: np.ndarray):
    """The same logical array in every layout numpy produces."""
    yield "C", np.ascontiguousarray(a)
    yield "Fortran", np.asfortranarray(a)
    wide = np.zeros((a.shape[0] * 2, a.shape[1] * 3), dtype=a.dtype)
    wide[::2, ::3] = a
    yield "strided", wide[::2, ::3]
    yield "negative strides", np.ascontiguousarray(a[::-1, ::-1])[::-1, ::-1]
    yield "transposed view", np.ascontiguousarray(a.T).T


def quats(n=6):
    return lo.random_quat(n, 0)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_every_layout_gives_the_c_order_answer(dtype):
    q, p = quats().astype(dtype), quats(6)[::-1].copy().astype(dtype)
    tau = RNG.normal(size=(6, 3)).astype(dtype)
    ops = {
        "distance": lambda a: lo.distance(a, p),
        "compose": lambda a: lo.compose(a, p),
        "inverse": lo.inverse,
        "log": lo.log,
        "to_matrix": lambda a: lo.from_quat(a, "matrix"),
        "to_euler": lambda a: lo.from_quat(a, "euler"),
        "ominus": lambda a: lo.ominus(a, p),
        "apply_action": lambda a: lo.apply_action(a, tau[:, :3], "tangent", max_angle=0.3),
    }
    for name, op in ops.items():
        expected = op(np.ascontiguousarray(q))
        for layout, a in layouts(q):
            np.testing.assert_array_equal(op(a), expected, err_msg=f"{name}, {layout}")
    # The example: a Fortran-ordered copy is the same rotations, at distance 0.
    np.testing.assert_allclose(lo.distance(np.asfortranarray(q), q), 0.0, atol=1e-3 if dtype == np.float32 else 1e-12)
    for layout, a in layouts(tau):
        np.testing.assert_array_equal(lo.exp(a), lo.exp(np.ascontiguousarray(tau)), err_msg=layout)


def test_matrices_and_r6_in_every_layout():
    m = Rotation.random(5, random_state=3).as_matrix().reshape(5, 9)
    expected = lo.to_quat(m, "matrix")
    for layout, a in layouts(m):
        np.testing.assert_array_equal(lo.to_quat(a, "matrix"), expected, err_msg=layout)
        np.testing.assert_array_equal(lo.project(a, "matrix"), lo.project(m, "matrix"), err_msg=layout)


def test_n_d_leading_shapes_and_empty_batches():
    q = quats(24).reshape(2, 3, 4, 4)
    d = lo.distance(q, q)
    assert d.shape == (2, 3, 4) and np.all(d < 1e-7)
    fortran = np.asfortranarray(q)
    np.testing.assert_array_equal(lo.from_quat(fortran, "r6"), lo.from_quat(q, "r6"))
    empty = np.zeros((0, 4))
    assert lo.distance(empty, empty).shape == (0,)
    assert lo.from_quat(np.zeros((3, 0, 4)), "matrix").shape == (3, 0, 9)


def test_the_direct_batch_reads_fortran_states_and_actions_in_logical_order():
    n = 5
    batch = lo.DirectOrientationBatch(n, "quat", "tangent", 0.3, 0.1, 50, 1.8)
    states = quats(n)
    batch.state = np.asfortranarray(states)
    np.testing.assert_array_equal(batch.state, states)
    actions = RNG.uniform(-1, 1, size=(n, 3))
    outs = []
    for a in (np.ascontiguousarray(actions), np.asfortranarray(actions)):
        batch.state = states
        batch.t = [0] * n
        obs = np.empty((3, n, 4), np.float32)
        batch.step(a, obs, np.empty(n, np.float32), np.empty(n, bool), np.empty(n), np.empty((3, n, 4), np.float32), True)
        outs.append(batch.state)
    np.testing.assert_array_equal(outs[0], outs[1])


LENGTHS = [1e-300, 1e-200, 1e-20, 1e-13, 1e-8, 1.0, 1e8, 1e20, 1e155, 1e200, 1e300]


@pytest.mark.parametrize("length", LENGTHS)
def test_any_length_is_normalised_and_agrees_with_scipy(length):
    q = quats(8)
    scaled = q * length
    truth = Rotation.from_quat(q)
    with np.errstate(all="ignore"):
        for name, got, expected in [
            ("to_quat quat", lo.to_quat(scaled, "quat"), q),
            ("matrix", lo.from_quat(scaled, "matrix"), truth.as_matrix().reshape(8, 9)),
            ("euler", lo.from_quat(scaled, "euler"), truth.as_euler("xyz")),
            ("log", lo.log(scaled), truth.as_rotvec()),
            ("inverse", lo.inverse(scaled), truth.inv().as_quat()),
        ]:
            assert np.isfinite(got).all(), (name, length)
            if name == "inverse":
                got, expected = lo.distance(got, expected), 0 * got[:, 0]
            np.testing.assert_allclose(got, expected, atol=1e-9, err_msg=f"{name} at length {length}")
        other = quats(8)[::-1].copy()
        for name, got, expected in [
            ("compose", lo.compose(scaled, other * length), (truth * Rotation.from_quat(other)).as_quat()),
            ("distance", lo.distance(scaled, other * length), (truth.inv() * Rotation.from_quat(other)).magnitude()),
            ("ominus", lo.ominus(scaled, other * length), (truth.inv() * Rotation.from_quat(other)).as_rotvec()),
            ("oplus", lo.oplus(scaled, np.full((8, 3), 0.1)), (truth * Rotation.from_rotvec(np.full((8, 3), 0.1))).as_quat()),
        ]:
            assert np.isfinite(got).all(), (name, length)
            if got.shape[-1] == 4:  # quaternions: the same rotation (either sign)
                got, expected = lo.distance(got, expected), 0 * got[:, 0]
            np.testing.assert_allclose(got, expected, atol=1e-9, err_msg=f"{name} at length {length}")


@pytest.mark.parametrize("length", [1e-300, 1e-13, 1e300])
def test_projections_of_any_length_are_the_unit_answer(length):
    raw_m = RNG.normal(size=(6, 9))
    raw_r6 = RNG.normal(size=(6, 6))
    raw_q = RNG.normal(size=(6, 4))
    for repr_, raw in [("matrix", raw_m), ("r6", raw_r6), ("quat", raw_q), ("quat_plus", raw_q)]:
        got = lo.project(raw * length, repr_)
        assert np.isfinite(got).all(), (repr_, length)
        np.testing.assert_allclose(got, lo.project(raw, repr_), atol=1e-9, err_msg=f"{repr_} at {length}")
    # Actions too: a quaternion action of any length is the same relative rotation.
    s = quats(6)
    np.testing.assert_allclose(
        lo.apply_action(s, raw_q * length, "quat", max_angle=np.pi), lo.apply_action(s, raw_q, "quat", max_angle=np.pi),
        atol=1e-9,
    )


def test_only_the_exact_zero_is_the_identity():
    zero = np.zeros((1, 4))
    np.testing.assert_array_equal(lo.to_quat(zero, "quat"), [[0, 0, 0, 1]])
    np.testing.assert_array_equal(lo.from_quat(zero, "matrix"), [np.eye(3).ravel()])
    tiny = np.array([[1e-13, 0, 0, 0]])
    np.testing.assert_allclose(lo.to_quat(tiny, "quat"), [[1, 0, 0, 0]])  # a direction, not the identity
    np.testing.assert_allclose(lo.from_quat(tiny, "matrix"), [np.diag([1.0, -1, -1]).ravel()], atol=1e-15)
    np.testing.assert_allclose(lo.distance(tiny, np.array([[1.0, 0, 0, 0]])), [0.0], atol=1e-15)


def test_tangent_to_quat_gives_w_nonnegative_up_to_pi_and_exps_sign_beyond():
    axis = np.array([0.6, 0.8, 0.0])
    for angle in [0.1, 3.0, np.pi]:
        assert lo.to_quat(axis * angle, "tangent")[3] >= 0
    beyond = lo.to_quat(axis * 4.0, "tangent")
    np.testing.assert_allclose(beyond[3], np.cos(2.0))  # < 0, as documented
    assert lo.distance(beyond, Rotation.from_rotvec(axis * 4.0).as_quat()) < 1e-12


def test_angles_beyond_any_precision_are_a_clear_error_not_a_nan():
    with pytest.raises(ValueError, match=r"input holds the angle -7.9e307 rad at flat index 2: beyond ±1e12 rad"):
        lo.to_quat(np.array([1.0, 0.5, -7.9e307]), "euler", observation=True)
    with pytest.raises(ValueError, match="tangent input holds the angle"):
        lo.exp(np.array([[0.0, 1e13, 0.0]]))
    with pytest.raises(ValueError, match="action input holds the angle"):
        lo.apply_action(quats(1), np.array([[1e300, 0.0, 0.0]]), "rm", max_angle=0.3)
    # Large but meaningful angles are read (reduced by the trigonometric functions).
    np.testing.assert_allclose(lo.distance(lo.exp(np.array([[2 * np.pi * 1000, 0, 0]])), np.array([[0, 0, 0, 1.0]])), 0, atol=1e-9)
