//! lierl-orientation: orientation representations on SO(3) for the lierl study — conversions
//! between the six state representations, Exp/Log and the group operations, projection of raw
//! network outputs onto each manifold, the seven action maps with max-angle truncation, and seeded
//! uniform random rotations; and task A (direct orientation control) as a batch of environments
//! stepped in one call (`direct`). Beside the orientations, the job identity (`identity`): the one
//! code lierl and the worker hash a job's settings with.
//!
//! The core is plain Rust on f64 and flat slices; it knows nothing of Python. The `python` feature
//! adds the bindings (module `lierl_orientation._core`, see `python/`: array checks, functions, task A's batch).
//!
//! Conventions used everywhere:
//! - The group element is a unit quaternion stored (x, y, z, w) — the authors' and scipy's order —
//!   acting as the active rotation v ↦ q·v·q*.
//! - Matrices are row-major; r6 is the first two columns [R00, R10, R20, R01, R11, R21].
//! - Euler angles are extrinsic x-y-z (scipy `from_euler('xyz')`): R = Rz(γ)·Ry(β)·Rx(α).
//! - Actions compose on the right, s' = s·ΔR (ΔR in the body frame), then geodesic truncation.
//! - Non-finite input is an error ([`Error::NonFinite`]); degenerate finite input (zero vectors,
//!   rank-deficient matrices) has a defined result, documented where it happens.

pub mod action;
pub mod batch;
pub mod direct;
pub mod error;
pub mod identity;
pub mod project;
pub mod quat;
pub mod random;
pub mod repr;
pub mod so3;

#[cfg(feature = "python")]
mod python;

pub use action::{
    ActionMode, ActionRepresentation, QuatSign, ACTION_MODE_NAMES, ACTION_REPRESENTATION_NAMES, DEFAULT_TANGENT_SCALE,
    QUAT_SIGN_NAMES,
};
pub use error::Error;
pub use quat::Quat;
pub use repr::{Encoding, Representation, REPRESENTATION_NAMES};
