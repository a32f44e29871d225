//! Reading and checking the numpy arrays the bindings take (float32/float64, any layout numpy hands
//! over, read in logical order) and the buffers they write; and the errors they raise.

use crate::action::ActionRepresentation;
use crate::error::Error;
use crate::repr::Representation;
use numpy::ndarray::IxDyn;
use numpy::{
    PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyReadwriteArrayDyn,
    PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::borrow::Cow;

/// Batches of at least this many items release the GIL while they compute. Below it the work
/// takes a few microseconds, less than giving the GIL away and (with other Python threads
/// running) waiting to get it back.
pub(super) const DETACH_ITEMS: usize = 1024;

pub(super) fn value_error(e: Error) -> PyErr {
    match e {
        Error::TooLarge { .. } => pyo3::exceptions::PyMemoryError::new_err(e.to_string()),
        e => PyValueError::new_err(e.to_string()),
    }
}

pub(super) fn parse_repr(name: &str) -> PyResult<Representation> {
    Representation::parse(name).map_err(value_error)
}

pub(super) fn parse_action_repr(name: &str) -> PyResult<ActionRepresentation> {
    ActionRepresentation::parse(name).map_err(value_error)
}

/// A borrowed float32/float64 input array.
pub(super) enum Data<'py> {
    F64(PyReadonlyArrayDyn<'py, f64>),
    F32(PyReadonlyArrayDyn<'py, f32>),
}

pub(super) struct Input<'py> {
    pub(super) data: Data<'py>,
    pub(super) shape: Vec<usize>,
}

impl Input<'_> {
    pub(super) fn is_f32(&self) -> bool {
        matches!(self.data, Data::F32(_))
    }

    /// The values in C order (the array's logical order, last axis fastest) as f64: borrowed when
    /// the array is C-contiguous float64, else copied in logical order. (numpy's `as_slice` also
    /// answers for Fortran-ordered arrays, in memory order: never used without the C check.)
    pub(super) fn values(&self) -> Cow<'_, [f64]> {
        match &self.data {
            // Borrowed only where the call keeps the GIL: a batch computed without it (DETACH_ITEMS)
            // works on a copy, which another Python thread cannot change between the finite check
            // and the use (a NaN written then would pass the check).
            Data::F64(a) => match c_slice(a) {
                Some(s) if s.len() < DETACH_ITEMS => Cow::Borrowed(s),
                Some(s) => Cow::Owned(s.to_vec()),
                None => Cow::Owned(a.as_array().iter().copied().collect()),
            },
            Data::F32(a) => match c_slice(a) {
                Some(s) => Cow::Owned(s.iter().map(|&v| v as f64).collect()),
                None => Cow::Owned(a.as_array().iter().map(|&v| v as f64).collect()),
            },
        }
    }

    /// The leading (batch) shape, after checking that the last dimension is `d`.
    pub(super) fn leading(&self, arg: &str, d: usize, what: &str) -> PyResult<&[usize]> {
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
pub(super) fn c_slice<'a, T: numpy::Element>(a: &'a PyReadonlyArrayDyn<'_, T>) -> Option<&'a [T]> {
    if a.is_c_contiguous() { a.as_slice().ok() } else { None }
}

pub(super) fn shape_str(shape: &[usize]) -> String {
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

pub(super) fn extract<'py>(arg: &str, obj: &Bound<'py, PyAny>) -> PyResult<Input<'py>> {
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

pub(super) fn same_leading(a: &[usize], b: &[usize], names: (&str, &str)) -> PyResult<()> {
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
pub(super) fn run<'py, F>(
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

pub(super) fn quoted(name: &str) -> String {
    format!("'{name}'")
}

/// A writable, C-contiguous float32/bool/float64 output buffer of exactly `shape`.
pub(super) fn out_buffer<'py, T: numpy::Element>(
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
