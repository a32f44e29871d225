//! The Python bindings (feature `python`): module `lierl_orientation._core`. Each function takes
//! float32 or float64 numpy arrays of shape (..., d), checks the shapes and dtypes, runs the
//! batch core on the flat data (without the GIL for large batches) and returns an array of the
//! same leading shape and dtype. All the orientation math is in the core; nothing here computes.
//! `DirectOrientationBatch` wraps task A's batched stepper (`direct.rs`): it writes each step into
//! numpy buffers the caller owns.
//!
//! `arrays` reads and checks the arrays, `functions` holds the array functions, `direct` task A's
//! batch; this file registers them.

mod arrays;
mod direct;
mod functions;

use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::repr::REPRESENTATION_NAMES;
use crate::ACTION_REPRESENTATION_NAMES;
use direct::PyDirectBatch;
use functions::*;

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
    m.add("ACTION_MODES", PyTuple::new(py, crate::action::ACTION_MODE_NAMES)?)?;
    m.add("QUAT_SIGNS", PyTuple::new(py, crate::action::QUAT_SIGN_NAMES)?)?;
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
    m.add_function(wrap_pyfunction!(job_identity, m)?)?;
    m.add_class::<PyDirectBatch>()?;
    Ok(())
}

