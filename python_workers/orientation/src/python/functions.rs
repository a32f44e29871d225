//! The array functions of the module: conversions, Exp/Log and the group operations, projection,
//! the action maps and random rotations, each a thin wrapper over the batch core.

use crate::batch;
use crate::error::Error;
use crate::random;
use crate::repr::Encoding;
use numpy::ndarray::IxDyn;
use numpy::{
    PyArrayDyn, PyArrayMethods,
};
use pyo3::prelude::*;
use super::arrays::*;

/// size(repr) -> int: values of one state/observation item of `repr` (tangent 3, matrix 9, r6 6,
/// quat 4, quat_plus 4, euler 3).
#[pyfunction]
pub(super) fn size(repr: &str) -> PyResult<usize> {
    Ok(parse_repr(repr)?.size())
}

/// action_size(repr) -> int: raw action values of action representation `repr` (rm 3,
/// quat_plus 4, ...).
#[pyfunction]
pub(super) fn action_size(repr: &str) -> PyResult<usize> {
    Ok(parse_action_repr(repr)?.size())
}

/// Items of `repr` (..., size(repr)) -> unit quaternions (..., 4) in (x, y, z, w) order.
///
/// `observation=True` reads the authors' observation encoding (tangent * sqrt(3)/pi, euler /
/// (pi, pi/2, pi)). `matrix` must be a rotation matrix (use `project` for raw ones); `r6` is
/// Gram-Schmidt-orthonormalised; `quat` keeps its sign; `quat_plus` gives w >= 0, `tangent` gives
/// w >= 0 for rotation vectors of norm <= pi (beyond, Exp's sign: w = cos(norm / 2) < 0).
#[pyfunction]
#[pyo3(signature = (x, repr, observation=false))]
pub(super) fn to_quat<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    repr: &str,
    observation: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let r = parse_repr(repr)?;
    let x = extract("x", x)?;
    let lead = x.leading("x", r.size(), &quoted(repr))?;
    let v = x.values();
    let enc = Encoding::from_observation_flag(observation);
    run(py, lead, Some(4), x.is_f32(), |out| {
        batch::to_quat(r, enc, &v, out)
    })
}

/// Quaternions (..., 4), (x, y, z, w), normalised first -> items of `repr` (..., size(repr)).
///
/// `observation=True` writes the authors' observation encoding.
#[pyfunction]
#[pyo3(signature = (q, repr, observation=false))]
pub(super) fn from_quat<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    repr: &str,
    observation: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let r = parse_repr(repr)?;
    let q = extract("q", q)?;
    let lead = q.leading("q", 4, "'quat'")?;
    let v = q.values();
    let enc = Encoding::from_observation_flag(observation);
    run(py, lead, Some(r.size()), q.is_f32(), |out| {
        batch::from_quat(r, enc, &v, out)
    })
}

/// Items of `src` -> items of `dst` through the quaternion; `observation` applies to both sides.
#[pyfunction]
#[pyo3(signature = (x, src, dst, observation=false))]
pub(super) fn convert<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    src: &str,
    dst: &str,
    observation: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (s, d) = (parse_repr(src)?, parse_repr(dst)?);
    let x = extract("x", x)?;
    let lead = x.leading("x", s.size(), &quoted(src))?;
    let v = x.values();
    let enc = Encoding::from_observation_flag(observation);
    run(py, lead, Some(d.size()), x.is_f32(), |out| {
        batch::convert(s, d, enc, &v, out)
    })
}

/// Exp: rotation vectors (..., 3) -> unit quaternions (..., 4), w >= 0 for norm <= pi.
#[pyfunction]
pub(super) fn exp<'py>(py: Python<'py>, tau: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let t = extract("tau", tau)?;
    let lead = t.leading("tau", 3, "'tangent'")?;
    let v = t.values();
    run(py, lead, Some(4), t.is_f32(), |out| batch::exp(&v, out))
}

/// Log: quaternions (..., 4) -> rotation vectors (..., 3), the short way (norm in [0, pi]; at
/// exactly pi the sign follows the quat_plus tie rule).
#[pyfunction]
pub(super) fn log<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let q = extract("q", q)?;
    let lead = q.leading("q", 4, "'quat'")?;
    let v = q.values();
    run(py, lead, Some(3), q.is_f32(), |out| batch::log(&v, out))
}

/// Inverse rotations (..., 4): the conjugate of the normalised quaternion.
#[pyfunction]
pub(super) fn inverse<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let q = extract("q", q)?;
    let lead = q.leading("q", 4, "'quat'")?;
    let v = q.values();
    run(py, lead, Some(4), q.is_f32(), |out| batch::inverse(&v, out))
}

/// The shared front of the two-quaternion operations.
pub(super) fn two_quats<'py>(
    names: (&'static str, &'static str),
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
) -> PyResult<(Input<'py>, Input<'py>)> {
    let a = extract(names.0, a)?;
    let b = extract(names.1, b)?;
    let la = a.leading(names.0, 4, "'quat'")?;
    let lb = b.leading(names.1, 4, "'quat'")?;
    same_leading(la, lb, names)?;
    Ok((a, b))
}

/// An operation on two quaternion batches of equal shape: checks, then `f` over the flat data.
pub(super) fn quat_pair_op<'py>(
    py: Python<'py>,
    names: (&'static str, &'static str),
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    d_out: Option<usize>,
    f: fn(&[f64], &[f64], &mut [f64]) -> Result<(), Error>,
) -> PyResult<Bound<'py, PyAny>> {
    let (a, b) = two_quats(names, a, b)?;
    let (va, vb) = (a.values(), b.values());
    let f32 = a.is_f32() && b.is_f32();
    run(py, &a.shape[..a.shape.len() - 1], d_out, f32, |out| f(&va, &vb, out))
}

/// Item-wise product a * b (apply b, then a); equal shapes (..., 4).
#[pyfunction]
pub(super) fn compose<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    quat_pair_op(py, ("a", "b"), a, b, Some(4), batch::compose)
}

/// q1 (-) q2 = Log(q1^-1 * q2), (..., 3), so that q1 (+) (q1 (-) q2) = q2.
#[pyfunction]
pub(super) fn ominus<'py>(
    py: Python<'py>,
    q1: &Bound<'py, PyAny>,
    q2: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    quat_pair_op(py, ("q1", "q2"), q1, q2, Some(3), batch::ominus)
}

/// Geodesic distance: the rotation angle of q1^-1 * q2 in [0, pi], shape (...).
#[pyfunction]
pub(super) fn distance<'py>(
    py: Python<'py>,
    q1: &Bound<'py, PyAny>,
    q2: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    quat_pair_op(py, ("q1", "q2"), q1, q2, None, batch::distance)
}

/// q (+) tau = q * Exp(tau) (tau in q's body frame); q (..., 4), tau (..., 3).
#[pyfunction]
pub(super) fn oplus<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    tau: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let q = extract("q", q)?;
    let t = extract("tau", tau)?;
    let lq = q.leading("q", 4, "'quat'")?;
    let lt = t.leading("tau", 3, "'tangent'")?;
    same_leading(lq, lt, ("q", "tau"))?;
    let (vq, vt) = (q.values(), t.values());
    run(py, lq, Some(4), q.is_f32() && t.is_f32(), |out| {
        batch::oplus(&vq, &vt, out)
    })
}

/// Projects raw network outputs (..., size(repr)) onto the manifold of `repr` (same size).
///
/// matrix: nearest rotation in Frobenius norm (= U diag(1, 1, det(UV^T)) V^T, computed as the
/// top eigenvector of the Bar-Itzhack 4x4 matrix); r6: Gram-Schmidt of the two columns;
/// quat: normalised (zero -> identity); quat_plus: normalised and flipped to w >= 0;
/// tangent / euler: the canonical chart (norm <= pi; the Euler ranges). Idempotent.
#[pyfunction]
pub(super) fn project<'py>(
    py: Python<'py>,
    raw: &Bound<'py, PyAny>,
    repr: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let r = parse_repr(repr)?;
    let x = extract("raw", raw)?;
    let lead = x.leading("raw", r.size(), &quoted(repr))?;
    let v = x.values();
    run(py, lead, Some(r.size()), x.is_f32(), |out| {
        batch::project(r, &v, out)
    })
}

/// One step of the orientation dynamics: new state quaternions (..., 4).
///
/// Desired state s * dR with dR = Exp(a * tangent_scale) (tangent), normalise(a) (quat,
/// quat_plus), nearest rotation to the row-major 3x3 (matrix), Gram-Schmidt of the two columns
/// (r6); euler adds angles, s_des = from_euler(euler(s) + a * (pi, pi/2, pi)); rm transports
/// (a, 0) from the identity to s on S^3 and takes the sphere exponential. The state then moves
/// along the geodesic towards s_des by at most `max_angle` radians (>= 0, inf = no limit); the
/// result stays in s's hemisphere of S^3.
///
/// That is the authors' "rel" mode with lierl's continuous sign, the study's. `action_mode`
/// "rel_scale" scales every action towards the limit (tangent a * max_angle; quat, quat_plus,
/// matrix, r6 dR ** (max_angle / pi); euler's increment times the authors' factor; rm a * max_angle
/// / 2), "abs" takes the mapped action as the target itself. `quat_sign` "sign_preserving" is the
/// authors' composition s * delta ** f (the state's sign flips when delta has w < 0).
#[pyfunction]
#[pyo3(
    signature = (q, action, action_repr, max_angle, tangent_scale=crate::DEFAULT_TANGENT_SCALE, action_mode="rel", quat_sign="continuous"),
    text_signature = "(q, action, action_repr, max_angle, tangent_scale=math.pi / math.sqrt(3), action_mode='rel', quat_sign='continuous')"
)]
#[allow(clippy::too_many_arguments)]
pub(super) fn apply_action<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    action: &Bound<'py, PyAny>,
    action_repr: &str,
    max_angle: f64,
    tangent_scale: f64,
    action_mode: &str,
    quat_sign: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let r = parse_action_repr(action_repr)?;
    let dynamics = crate::action::Dynamics {
        max_angle,
        tangent_scale,
        mode: crate::action::ActionMode::parse(action_mode).map_err(value_error)?,
        quat_sign: crate::action::QuatSign::parse(quat_sign).map_err(value_error)?,
    };
    let q = extract("q", q)?;
    let a = extract("action", action)?;
    let lq = q.leading("q", 4, "'quat'")?;
    let la = a.leading(
        "action",
        r.size(),
        &format!("action representation '{action_repr}'"),
    )?;
    same_leading(lq, la, ("q", "action"))?;
    let (vq, va) = (q.values(), a.values());
    run(py, lq, Some(4), q.is_f32() && a.is_f32(), |out| {
        batch::step(&vq, r, &va, &dynamics, out)
    })
}

/// `n` uniformly random unit quaternions (n, 4), float64, from `seed` (0 <= seed < 2**64):
/// normalised 4-D Gaussians (xoshiro256++, Box-Muller). Same seed, same numbers.
#[pyfunction]
pub(super) fn random_quat<'py>(py: Python<'py>, n: usize, seed: u64) -> PyResult<Bound<'py, PyAny>> {
    let v = if n >= DETACH_ITEMS {
        py.detach(|| random::try_random_quat(n, seed))
    } else {
        random::try_random_quat(n, seed)
    }
    .map_err(value_error)?;
    // The vector becomes the array's buffer: no second allocation of its size.
    Ok(numpy::PyArray1::from_vec(py, v).reshape([n, 4])?.into_any())
}


/// job_identity(job_json, unhashed, optional) -> str: the id lierl gives a job file of these settings
/// (`identity::job_identity`): `unhashed` top-level fields and `optional` ("table.key", default) pairs
/// as lierl's schema states them (job_schema.json).
#[pyfunction]
pub(super) fn job_identity(job_json: &str, unhashed: Vec<String>, optional: Vec<(String, String)>) -> PyResult<String> {
    let job: serde_json::Value = serde_json::from_str(job_json)
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(format!("job_identity: the job is not JSON: {e}")))?;
    let unhashed: Vec<&str> = unhashed.iter().map(String::as_str).collect();
    let optional: Vec<(&str, &str)> = optional.iter().map(|(p, d)| (p.as_str(), d.as_str())).collect();
    Ok(crate::identity::job_identity(job, &unhashed, &optional))
}
