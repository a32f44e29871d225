//! The crate's one error type: every fallible operation of the core returns `Result<_, Error>`,
//! and the Python bindings turn each variant into a `ValueError` carrying its `Display` text.

use std::fmt;

/// What went wrong, worded so that the message alone tells the caller what to fix.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A representation name that is not one of `valid`.
    UnknownRepresentation {
        name: String,
        valid: &'static [&'static str],
    },
    /// A flat buffer whose length is not a whole number of items of size `item`.
    BadLength {
        what: &'static str,
        item: usize,
        len: usize,
    },
    /// Two batches that must have the same number of items do not.
    BatchMismatch { first: usize, second: usize },
    /// An input value that is NaN or infinite; `index` is the position in the flat buffer.
    NonFinite { what: &'static str, index: usize },
    /// An angle (radians) so large that its float has no precision left (|x| > `MAX_ANGLE_VALUE`).
    AngleTooLarge { what: &'static str, index: usize, value: f64 },
    /// A name of a setting (an action mode, a quaternion sign convention) that is not one of `valid`.
    UnknownName {
        what: &'static str,
        name: String,
        valid: &'static [&'static str],
    },
    /// A batch too large to allocate (`n` items of `what`).
    TooLarge { what: &'static str, n: usize },
    /// A scalar parameter outside its domain.
    BadParameter {
        name: &'static str,
        value: f64,
        requirement: &'static str,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::UnknownRepresentation { name, valid } => {
                write!(f, "unknown representation '{name}'; valid names are ")?;
                for (i, v) in valid.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "'{v}'")?;
                }
                Ok(())
            }
            Error::BadLength { what, item, len } => write!(
                f,
                "{what}: buffer of {len} values is not a whole number of items of size {item}"
            ),
            Error::BatchMismatch { first, second } => write!(
                f,
                "batch sizes differ: {first} items against {second} items (equal shapes are required)"
            ),
            Error::NonFinite { what, index } => {
                write!(f, "{what} contains a non-finite value (NaN or infinity) at flat index {index}")
            }
            Error::AngleTooLarge { what, index, value } => write!(
                f,
                "{what} holds the angle {value:e} rad at flat index {index}: beyond ±{MAX_ANGLE_VALUE:e} rad a float \
                 cannot tell one turn from the next (reduce it modulo 2π first)"
            ),
            Error::UnknownName { what, name, valid } => {
                write!(f, "unknown {what} '{name}'; valid names are ")?;
                for (i, v) in valid.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "'{v}'")?;
                }
                Ok(())
            }
            Error::TooLarge { what, n } => write!(f, "{what}: {n} items do not fit in memory"),
            Error::BadParameter { name, value, requirement } => {
                write!(f, "{name} = {value} is invalid: it must be {requirement}")
            }
        }
    }
}

impl std::error::Error for Error {}

/// Fails with `Error::NonFinite` at the first NaN or infinity of `values`.
pub(crate) fn check_finite(what: &'static str, values: &[f64]) -> Result<(), Error> {
    // One pass with a cheap test first: the common case is all finite.
    if values.iter().all(|v| v.is_finite()) {
        return Ok(());
    }
    let index = values.iter().position(|v| !v.is_finite()).unwrap_or(0);
    Err(Error::NonFinite { what, index })
}

/// The largest angle value (radians) the crate reads: beyond it the spacing of f64 exceeds a turn's
/// thousandth, so the angle means nothing.
pub const MAX_ANGLE_VALUE: f64 = 1e12;

/// Fails with `Error::AngleTooLarge` at the first value of `values` beyond ±`MAX_ANGLE_VALUE`.
pub(crate) fn check_angles(what: &'static str, values: &[f64]) -> Result<(), Error> {
    match values.iter().position(|v| v.abs() > MAX_ANGLE_VALUE) {
        None => Ok(()),
        Some(index) => Err(Error::AngleTooLarge { what, index, value: values[index] }),
    }
}
