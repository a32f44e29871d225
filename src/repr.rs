//! The orientation representations and tasks the study knows, by their config names (SPEC §1, §3).
//!
//! The names are the same in TOML, Rust, Python and the docs; the Python wheel is the authority on
//! the math, this module only on the names, so grid files can be checked before any job starts.

/// State representations, in the paper's order.
pub const STATE_REPRS: [&str; 6] = ["tangent", "matrix", "r6", "quat", "quat_plus", "euler"];
/// Action representations: the state ones plus the Riemannian-manifold action.
pub const ACTION_REPRS: [&str; 7] = ["tangent", "matrix", "r6", "quat", "quat_plus", "euler", "rm"];
/// Tasks: A (direct orientation control), B (end-effector orientation), C (pick-and-place).
pub const TASKS: [&str; 3] = ["direct", "arm", "pickplace"];

/// The paper's symbol for a representation, for figure labels.
pub fn symbol(repr: &str) -> &str {
    match repr {
        "tangent" => "m (tangent)",
        "matrix" => "SO(3)",
        "r6" => "SO(3) 1:2",
        "quat" => "S3",
        "quat_plus" => "S3+",
        "euler" => "Euler",
        "rm" => "RM",
        other => other,
    }
}
