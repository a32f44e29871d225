//! The Python bindings (feature `python`): module `lierl_orientation._core`. Each function takes
//! float32 or float64 numpy arrays of shape (..., d), checks the shapes and dtypes, runs the
//! batch core on the flat data (without the GIL for large batches) and returns an array of the
//! same leading shape and dtype. All the orientation math is in the core; nothing here computes.
//! `DirectOrientationBatch` wraps task A's batched stepper (`direct.rs`): it writes each step into
//! numpy buffers the caller owns.

use crate::action::ActionRepresentation;
use crate::batch;
use crate::direct::{DirectBatch, DirectParams, Observations, StepOutput};
use crate::error::Error;
use crate::random;
use crate::repr::{Encoding, Representation, REPRESENTATION_NAMES};
use crate::ACTION_REPRESENTATION_NAMES;
use numpy::ndarray::IxDyn;
use numpy::{
    PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyReadwriteArrayDyn,
    PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use std::borrow::Cow;

/// Batches of at least this many items release the GIL while they compute. Below it the work
/// takes a few microseconds, less than giving the GIL away and (with other Python threads
/// running) waiting to get it back.
const DETACH_ITEMS: usize = 1024;

fn value_error(e: Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn parse_repr(name: &str) -> PyResult<Representation> {
    Representation::parse(name).map_err(value_error)
}

fn parse_action_repr(name: &str) -> PyResult<ActionRepresentation> {
    ActionRepresentation::parse(name).map_err(value_error)
}

/// A borrowed float32/float64 input array.
enum Data<'py> {
    F64(PyReadonlyArrayDyn<'py, f64>),
    F32(PyReadonlyArrayDyn<'py, f32>),
}

struct Input<'py> {
    data: Data<'py>,
    shape: Vec<usize>,
}

impl Input<'_> {
    fn is_f32(&self) -> bool {
        matches!(self.data, Data::F32(_))
    }

    /// The values in C order (the array's logical order, last axis fastest) as f64: borrowed when
    /// the array is C-contiguous float64, else copied in logical order. (numpy's `as_slice` also
    /// answers for Fortran-ordered arrays, in memory order: never used without the C check.)
    fn values(&self) -> Cow<'_, [f64]> {
        match &self.data {
            Data::F64(a) => match c_slice(a) {
                Some(s) => Cow::Borrowed(s),
                None => Cow::Owned(a.as_array().iter().copied().collect()),
            },
            Data::F32(a) => match c_slice(a) {
                Some(s) => Cow::Owned(s.iter().map(|&v| v as f64).collect()),
                None => Cow::Owned(a.as_array().iter().map(|&v| v as f64).collect()),
            },
        }
    }

    /// The leading (batch) shape, after checking that the last dimension is `d`.
    fn leading(&self, arg: &str, d: usize, what: &str) -> PyResult<&[usize]> {
        match self.shape.split_last() {
            Some((&last, lead)) if last == d => Ok(lead),
            Some((&last, _)) => Err(PyValueError::new_err(format!(
                "{arg}: expected last dimension {d} for {what}, got {last} (shape {})",
                shape_str(&self.shape)
            ))),
            None => Err(PyValueError::new_err(format!(
                "{arg}: expected an array of shape (..., {d}) for {what}, got a 0-d array"
            ))),
        }
    }
}

/// The array's data as a slice in C order, or None where its memory is not in C order (Fortran
/// order, strides, negative strides).
fn c_slice<'a, T: numpy::Element>(a: &'a PyReadonlyArrayDyn<'_, T>) -> Option<&'a [T]> {
    if a.is_c_contiguous() { a.as_slice().ok() } else { None }
}

fn shape_str(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

fn extract<'py>(arg: &str, obj: &Bound<'py, PyAny>) -> PyResult<Input<'py>> {
    let borrow_err = |e: numpy::BorrowError| PyValueError::new_err(format!("{arg}: {e}"));
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        let shape = a.shape().to_vec();
        return Ok(Input {
            data: Data::F64(a.try_readonly().map_err(borrow_err)?),
            shape,
        });
    }
    if let Ok(a) = obj.cast::<PyArrayDyn<f32>>() {
        let shape = a.shape().to_vec();
        return Ok(Input {
            data: Data::F32(a.try_readonly().map_err(borrow_err)?),
            shape,
        });
    }
    if !obj.is_instance_of::<PyUntypedArray>() {
        // Python sequences and scalars: a float64 array (numpy's own conversion and errors).
        let np = obj.py().import("numpy")?;
        let kwargs = PyDict::new(obj.py());
        kwargs.set_item("dtype", "float64")?;
        let arr = np.getattr("asarray")?.call((obj,), Some(&kwargs))?;
        let a = arr
            .cast_into::<PyArrayDyn<f64>>()
            .map_err(|e| PyTypeError::new_err(format!("{arg}: {e}")))?;
        let shape = a.shape().to_vec();
        return Ok(Input {
            data: Data::F64(a.try_into_readonly().map_err(borrow_err)?),
            shape,
        });
    }
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let dtype = a.dtype().to_string();
        return Err(PyTypeError::new_err(format!(
            "{arg}: expected a float32 or float64 array, got dtype {dtype}"
        )));
    }
    let ty = obj
        .get_type()
        .name()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| "?".into());
    Err(PyTypeError::new_err(format!(
        "{arg}: expected a numpy array of float32 or float64, got {ty}"
    )))
}

fn same_leading(a: &[usize], b: &[usize], names: (&str, &str)) -> PyResult<()> {
    if a != b {
        return Err(PyValueError::new_err(format!(
            "{} and {} must have the same batch shape, got {} and {}",
            names.0,
            names.1,
            shape_str(a),
            shape_str(b)
        )));
    }
    Ok(())
}

/// Allocates the output (shape `lead` + [d_out], or `lead` when d_out is None), runs `f` on its
/// flat f64 buffer — without the GIL for large batches — and returns it as float32 when
/// `as_f32`.
fn run<'py, F>(
    py: Python<'py>,
    lead: &[usize],
    d_out: Option<usize>,
    as_f32: bool,
    f: F,
) -> PyResult<Bound<'py, PyAny>>
where
    F: FnOnce(&mut [f64]) -> Result<(), Error> + Send,
{
    let mut shape = lead.to_vec();
    if let Some(d) = d_out {
        shape.push(d);
    }
    let items: usize = lead.iter().product();
    let detach = items >= DETACH_ITEMS;
    let call = |out: &mut [f64]| if detach { py.detach(|| f(out)) } else { f(out) };
    if as_f32 {
        let mut buf = vec![0.0f64; items * d_out.unwrap_or(1)];
        call(&mut buf).map_err(value_error)?;
        // SAFETY: every element is written below before the array is returned.
        let arr = unsafe { PyArrayDyn::<f32>::new(py, IxDyn(&shape), false) };
        {
            let mut rw = arr.try_readwrite().expect("fresh array");
            let dst = rw.as_slice_mut().expect("fresh array is contiguous");
            for (d, s) in dst.iter_mut().zip(&buf) {
                *d = *s as f32;
            }
        }
        Ok(arr.into_any())
    } else {
        // SAFETY: the batch functions write every element of `out` when they succeed; on failure
        // the array is dropped unread.
        let arr = unsafe { PyArrayDyn::<f64>::new(py, IxDyn(&shape), false) };
        {
            let mut rw = arr.try_readwrite().expect("fresh array");
            let dst = rw.as_slice_mut().expect("fresh array is contiguous");
            call(dst).map_err(value_error)?;
        }
        Ok(arr.into_any())
    }
}

fn quoted(name: &str) -> String {
    format!("'{name}'")
}

/// size(repr) -> int: values of one state/observation item of `repr` (tangent 3, matrix 9, r6 6,
/// quat 4, quat_plus 4, euler 3).
#[pyfunction]
fn size(repr: &str) -> PyResult<usize> {
    Ok(parse_repr(repr)?.size())
}

/// action_size(repr) -> int: raw action values of action representation `repr` (rm 3,
/// quat_plus 4, ...).
#[pyfunction]
fn action_size(repr: &str) -> PyResult<usize> {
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
fn to_quat<'py>(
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
fn from_quat<'py>(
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
fn convert<'py>(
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
fn exp<'py>(py: Python<'py>, tau: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let t = extract("tau", tau)?;
    let lead = t.leading("tau", 3, "'tangent'")?;
    let v = t.values();
    run(py, lead, Some(4), t.is_f32(), |out| batch::exp(&v, out))
}

/// Log: quaternions (..., 4) -> rotation vectors (..., 3), the short way (norm in [0, pi]; at
/// exactly pi the sign follows the quat_plus tie rule).
#[pyfunction]
fn log<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let q = extract("q", q)?;
    let lead = q.leading("q", 4, "'quat'")?;
    let v = q.values();
    run(py, lead, Some(3), q.is_f32(), |out| batch::log(&v, out))
}

/// Inverse rotations (..., 4): the conjugate of the normalised quaternion.
#[pyfunction]
fn inverse<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let q = extract("q", q)?;
    let lead = q.leading("q", 4, "'quat'")?;
    let v = q.values();
    run(py, lead, Some(4), q.is_f32(), |out| batch::inverse(&v, out))
}

/// The shared front of the two-quaternion operations.
fn two_quats<'py>(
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
fn quat_pair_op<'py>(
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
fn compose<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    quat_pair_op(py, ("a", "b"), a, b, Some(4), batch::compose)
}

/// q1 (-) q2 = Log(q1^-1 * q2), (..., 3), so that q1 (+) (q1 (-) q2) = q2.
#[pyfunction]
fn ominus<'py>(
    py: Python<'py>,
    q1: &Bound<'py, PyAny>,
    q2: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    quat_pair_op(py, ("q1", "q2"), q1, q2, Some(3), batch::ominus)
}

/// Geodesic distance: the rotation angle of q1^-1 * q2 in [0, pi], shape (...).
#[pyfunction]
fn distance<'py>(
    py: Python<'py>,
    q1: &Bound<'py, PyAny>,
    q2: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    quat_pair_op(py, ("q1", "q2"), q1, q2, None, batch::distance)
}

/// q (+) tau = q * Exp(tau) (tau in q's body frame); q (..., 4), tau (..., 3).
#[pyfunction]
fn oplus<'py>(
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
fn project<'py>(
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
#[pyfunction]
#[pyo3(
    signature = (q, action, action_repr, max_angle, tangent_scale=crate::DEFAULT_TANGENT_SCALE),
    text_signature = "(q, action, action_repr, max_angle, tangent_scale=math.pi / math.sqrt(3))"
)]
fn apply_action<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    action: &Bound<'py, PyAny>,
    action_repr: &str,
    max_angle: f64,
    tangent_scale: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let r = parse_action_repr(action_repr)?;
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
        batch::apply_action(&vq, r, &va, max_angle, tangent_scale, out)
    })
}

/// `n` uniformly random unit quaternions (n, 4), float64, from `seed` (0 <= seed < 2**64):
/// normalised 4-D Gaussians (xoshiro256++, Box-Muller). Same seed, same numbers.
#[pyfunction]
fn random_quat<'py>(py: Python<'py>, n: usize, seed: u64) -> Bound<'py, PyAny> {
    let v = if n >= DETACH_ITEMS {
        py.detach(|| random::random_quat(n, seed))
    } else {
        random::random_quat(n, seed)
    };
    // SAFETY: fully overwritten by the copy below.
    let arr = unsafe { PyArrayDyn::<f64>::new(py, IxDyn(&[n, 4]), false) };
    {
        let mut rw = arr.try_readwrite().expect("fresh array");
        rw.as_slice_mut().expect("contiguous").copy_from_slice(&v);
    }
    arr.into_any()
}

/// A writable, C-contiguous float32/bool/float64 output buffer of exactly `shape`.
fn out_buffer<'py, T: numpy::Element>(
    arg: &str,
    obj: &Bound<'py, PyAny>,
    dtype: &str,
    shape: &[usize],
) -> PyResult<PyReadwriteArrayDyn<'py, T>> {
    let a = obj.cast::<PyArrayDyn<T>>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{arg}: expected a numpy array of dtype {dtype} and shape {}",
            shape_str(shape)
        ))
    })?;
    if a.shape() != shape {
        return Err(PyValueError::new_err(format!(
            "{arg}: expected shape {}, got {}",
            shape_str(shape),
            shape_str(a.shape())
        )));
    }
    if !a.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{arg}: must be C-contiguous"
        )));
    }
    // Fails on a read-only array and on one passed twice (aliased buffers).
    a.try_readwrite()
        .map_err(|e| PyValueError::new_err(format!("{arg}: {e}")))
}

/// Splits a contiguous (3, n, d) buffer into its observation, achieved_goal and desired_goal parts.
fn three(buf: &mut [f32]) -> Observations<'_> {
    let part = buf.len() / 3;
    let (observation, rest) = buf.split_at_mut(part);
    let (achieved_goal, desired_goal) = rest.split_at_mut(part);
    Observations {
        observation,
        achieved_goal,
        desired_goal,
    }
}

fn quats_in(arg: &str, obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
    let x = extract(arg, obj)?;
    if x.shape != [n, 4] {
        return Err(PyValueError::new_err(format!(
            "{arg}: expected shape ({n}, 4), got {}",
            shape_str(&x.shape)
        )));
    }
    Ok(x.values().into_owned())
}

fn quats_out<'py>(py: Python<'py>, q: &[[f64; 4]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = q.iter().flatten().copied().collect();
    PyArray1::from_vec(py, flat)
        .reshape([q.len(), 4])
        .expect("n·4 values")
}

/// DirectOrientationBatch(n, state_repr="tangent", action_repr="tangent", max_angle=0.1*pi,
/// success_threshold=0.1, episode_steps=50, tangent_scale=pi/sqrt(3), seed=None)
///
/// Task A (SPEC 3 A) for n environments, stepped in one call. States and goals are unit
/// quaternions (x, y, z, w); they start at the identity until `reset`. Observations are float32
/// (3, n, d) buffers holding observation, achieved_goal and desired_goal (d = size(state_repr)),
/// in the authors' observation encoding clipped to the observation bound (sqrt(3) for tangent,
/// else 1). `seed=None` seeds the generator (xoshiro256++) from the OS.
#[pyclass(name = "DirectOrientationBatch", module = "lierl_orientation._core")]
struct PyDirectBatch {
    inner: DirectBatch,
}

#[pymethods]
impl PyDirectBatch {
    #[new]
    #[pyo3(signature = (
        n, state_repr="tangent", action_repr="tangent", max_angle=0.1 * std::f64::consts::PI,
        success_threshold=0.1, episode_steps=50, tangent_scale=crate::DEFAULT_TANGENT_SCALE, seed=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        n: usize,
        state_repr: &str,
        action_repr: &str,
        max_angle: f64,
        success_threshold: f64,
        episode_steps: u64,
        tangent_scale: f64,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        let params = DirectParams {
            state_repr: parse_repr(state_repr)?,
            action_repr: parse_action_repr(action_repr)?,
            max_angle,
            success_threshold,
            episode_steps,
            tangent_scale,
        };
        let seed = seed.unwrap_or_else(entropy_seed);
        Ok(PyDirectBatch {
            inner: DirectBatch::new(n, params, seed).map_err(value_error)?,
        })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    #[getter]
    fn state_repr(&self) -> &'static str {
        self.inner.params().state_repr.name()
    }

    #[getter]
    fn action_repr(&self) -> &'static str {
        self.inner.params().action_repr.name()
    }

    #[getter]
    fn max_angle(&self) -> f64 {
        self.inner.params().max_angle
    }

    #[getter]
    fn success_threshold(&self) -> f64 {
        self.inner.params().success_threshold
    }

    #[getter]
    fn episode_steps(&self) -> u64 {
        self.inner.params().episode_steps
    }

    #[getter]
    fn tangent_scale(&self) -> f64 {
        self.inner.params().tangent_scale
    }

    #[getter]
    fn observation_bound(&self) -> f64 {
        self.inner.params().observation_bound()
    }

    /// Restarts the generator from `seed` (None: from the OS); states and goals stay.
    #[pyo3(signature = (seed=None))]
    fn seed(&mut self, seed: Option<u64>) {
        self.inner.seed(seed.unwrap_or_else(entropy_seed));
    }

    /// New uniform state and goal in every copy, counters to 0; writes the first observations.
    fn reset(&mut self, observations: &Bound<'_, PyAny>) -> PyResult<()> {
        let shape = [3, self.inner.len(), self.inner.observation_size()];
        let mut obs = out_buffer::<f32>("observations", observations, "float32", &shape)?;
        let obs = obs.as_slice_mut().expect("checked contiguous");
        self.inner.reset(three(obs)).map_err(value_error)
    }

    /// Writes the current observations.
    fn observe(&self, observations: &Bound<'_, PyAny>) -> PyResult<()> {
        let shape = [3, self.inner.len(), self.inner.observation_size()];
        let mut obs = out_buffer::<f32>("observations", observations, "float32", &shape)?;
        let obs = obs.as_slice_mut().expect("checked contiguous");
        self.inner.observe(three(obs)).map_err(value_error)
    }

    /// One step of every copy; returns how many copies were reset.
    ///
    /// actions: (n, action_size(action_repr)) float32/float64. Writes observations (3, n, d)
    /// float32 (after the step and any reset), rewards (n,) float32 (0 or -1), dones (n,) bool
    /// (truncated), angles (n,) float64 (to the goal), all before any reset, and, with
    /// `autoreset`, in terminal_observations (3, n, d) float32 the final observation of each copy
    /// that is done and was reset (its other rows are left as they were). Without `autoreset`
    /// done copies are not reset and their counters go on.
    #[pyo3(signature = (actions, observations, rewards, dones, angles, terminal_observations, autoreset=true))]
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        observations: &Bound<'py, PyAny>,
        rewards: &Bound<'py, PyAny>,
        dones: &Bound<'py, PyAny>,
        angles: &Bound<'py, PyAny>,
        terminal_observations: &Bound<'py, PyAny>,
        autoreset: bool,
    ) -> PyResult<usize> {
        let n = self.inner.len();
        let obs_shape = [3, n, self.inner.observation_size()];
        let a = extract("actions", actions)?;
        let da = self.inner.params().action_repr.size();
        if a.shape != [n, da] {
            return Err(PyValueError::new_err(format!(
                "actions: expected shape ({n}, {da}) for action representation '{}', got {}",
                self.inner.params().action_repr,
                shape_str(&a.shape)
            )));
        }
        let mut obs = out_buffer::<f32>("observations", observations, "float32", &obs_shape)?;
        let mut reward = out_buffer::<f32>("rewards", rewards, "float32", &[n])?;
        let mut done = out_buffer::<bool>("dones", dones, "bool", &[n])?;
        let mut angle = out_buffer::<f64>("angles", angles, "float64", &[n])?;
        let mut term = out_buffer::<f32>(
            "terminal_observations",
            terminal_observations,
            "float32",
            &obs_shape,
        )?;
        let out = StepOutput {
            observations: three(obs.as_slice_mut().expect("checked contiguous")),
            reward: reward.as_slice_mut().expect("checked contiguous"),
            done: done.as_slice_mut().expect("checked contiguous"),
            angle: angle.as_slice_mut().expect("checked contiguous"),
            terminal: three(term.as_slice_mut().expect("checked contiguous")),
        };
        let inner = &mut self.inner;
        let detach = n >= DETACH_ITEMS;
        let result = match &a.data {
            Data::F32(x) => match c_slice(x) {
                Some(v) if detach => py.detach(|| inner.step(v, autoreset, out)),
                Some(v) => inner.step(v, autoreset, out),
                None => inner.step(
                    &x.as_array().iter().copied().collect::<Vec<f32>>(),
                    autoreset,
                    out,
                ),
            },
            Data::F64(_) => {
                let v = a.values();
                if detach {
                    py.detach(|| inner.step(&v, autoreset, out))
                } else {
                    inner.step(&v, autoreset, out)
                }
            }
        };
        result.map_err(value_error)
    }

    /// The current orientations, (n, 4) float64 (a copy); assigning replaces them bit for bit.
    #[getter]
    fn get_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        quats_out(py, self.inner.states())
    }

    #[setter]
    fn set_state(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let q = quats_in("state", value, self.inner.len())?;
        self.inner.set_states(&q).map_err(value_error)
    }

    /// The goals, (n, 4) float64 (a copy); assigning replaces them bit for bit.
    #[getter]
    fn get_goal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        quats_out(py, self.inner.goals())
    }

    #[setter]
    fn set_goal(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let q = quats_in("goal", value, self.inner.len())?;
        self.inner.set_goals(&q).map_err(value_error)
    }

    /// Steps taken in the current episode, (n,) int64 (a copy); assignable.
    #[getter]
    fn get_t<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_iter(py, self.inner.steps().iter().map(|&t| t as i64))
    }

    #[setter]
    fn set_t(&mut self, value: Vec<i64>) -> PyResult<()> {
        let t: Vec<u64> = value
            .iter()
            .map(|&v| u64::try_from(v))
            .collect::<Result<_, _>>()
            .map_err(|_| PyValueError::new_err("t: step counters must be >= 0"))?;
        self.inner.set_steps(&t).map_err(value_error)
    }

    /// The generator's state, ((s0, s1, s2, s3), spare normal or None); assigning it continues the
    /// stream exactly.
    #[getter]
    fn get_rng_state(&self) -> ((u64, u64, u64, u64), Option<f64>) {
        let (s, spare) = self.inner.rng_state();
        ((s[0], s[1], s[2], s[3]), spare)
    }

    #[setter]
    fn set_rng_state(&mut self, value: ((u64, u64, u64, u64), Option<f64>)) -> PyResult<()> {
        let ((a, b, c, d), spare) = value;
        self.inner
            .set_rng_state([a, b, c, d], spare)
            .map_err(value_error)
    }
}

/// A seed from the OS's randomness (std's per-process random hash keys, fresh per call).
fn entropy_seed() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0),
    );
    h.finish()
}

#[pymodule]
#[pyo3(name = "_core")]
fn core_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("REPRESENTATIONS", PyTuple::new(py, REPRESENTATION_NAMES)?)?;
    m.add(
        "ACTION_REPRESENTATIONS",
        PyTuple::new(py, ACTION_REPRESENTATION_NAMES)?,
    )?;
    m.add("DEFAULT_TANGENT_SCALE", crate::DEFAULT_TANGENT_SCALE)?;
    // What the wheel was built from (build.rs): git commit, whether python_workers/orientation
    // differed from it, and that directory's git tree hash (equal trees, equal code).
    let build = pyo3::types::PyDict::new(py);
    build.set_item("git_commit", env!("LIERL_ORIENTATION_COMMIT"))?;
    build.set_item("git_dirty", env!("LIERL_ORIENTATION_DIRTY") == "true")?;
    build.set_item("source_tree", env!("LIERL_ORIENTATION_TREE"))?;
    m.add("BUILD", build)?;
    m.add_function(wrap_pyfunction!(size, m)?)?;
    m.add_function(wrap_pyfunction!(action_size, m)?)?;
    m.add_function(wrap_pyfunction!(to_quat, m)?)?;
    m.add_function(wrap_pyfunction!(from_quat, m)?)?;
    m.add_function(wrap_pyfunction!(convert, m)?)?;
    m.add_function(wrap_pyfunction!(exp, m)?)?;
    m.add_function(wrap_pyfunction!(log, m)?)?;
    m.add_function(wrap_pyfunction!(inverse, m)?)?;
    m.add_function(wrap_pyfunction!(compose, m)?)?;
    m.add_function(wrap_pyfunction!(oplus, m)?)?;
    m.add_function(wrap_pyfunction!(ominus, m)?)?;
    m.add_function(wrap_pyfunction!(distance, m)?)?;
    m.add_function(wrap_pyfunction!(project, m)?)?;
    m.add_function(wrap_pyfunction!(apply_action, m)?)?;
    m.add_function(wrap_pyfunction!(random_quat, m)?)?;
    m.add_class::<PyDirectBatch>()?;
    Ok(())
}
