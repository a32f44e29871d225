//! The six state representations (SPEC §1), their config names and sizes, the authors'
//! observation encoding, Euler angles, and the conversions of one item to and from the unit
//! quaternion. Every conversion between two representations goes through the quaternion.
//!
//! Layouts (all f64, flat):
//! - `tangent` (3): rotation vector τ = axis·angle, ‖τ‖ ≤ π when produced here.
//! - `matrix` (9): the rotation matrix, row-major.
//! - `r6` (6): the first two columns of the matrix, column 0 then column 1:
//!   [R00, R10, R20, R01, R11, R21].
//! - `quat` (4): (x, y, z, w), sign as it comes (the double cover is kept).
//! - `quat_plus` (4): (x, y, z, w) flipped to w ≥ 0, ties at w = 0 broken by x, then y, then z ≥ 0.
//! - `euler` (3): extrinsic x-y-z angles (roll α, pitch β, yaw γ): R = Rz(γ)·Ry(β)·Rx(α), as
//!   scipy's `Rotation.from_euler('xyz', …)`; produced in α ∈ [−π, π], β ∈ [−π/2, π/2], γ ∈ [−π, π].
//!   At gimbal lock (β = ±π/2) the yaw γ is set to 0 and the roll carries the whole rotation.
//!
//! Observation encoding (the authors' scaling): `tangent` × √3/π (so ‖·‖ ≤ √3), `euler` divided by
//! (π, π/2, π); the other representations are unchanged.

use crate::error::Error;
use crate::quat::{self, Quat};
use crate::so3;
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;
use std::str::FromStr;

/// A state (and observation) representation of an orientation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Representation {
    Tangent,
    Matrix,
    R6,
    Quat,
    QuatPlus,
    Euler,
}

/// The config names, in the paper's table order.
pub const REPRESENTATION_NAMES: &[&str] =
    &["tangent", "matrix", "r6", "quat", "quat_plus", "euler"];

impl Representation {
    /// Whether the representation's numbers are angles in radians (tangent, euler): unbounded
    /// values, read only up to `error::MAX_ANGLE_VALUE`.
    pub fn is_angles(self) -> bool {
        matches!(self, Representation::Tangent | Representation::Euler)
    }

    pub const ALL: [Representation; 6] = [
        Representation::Tangent,
        Representation::Matrix,
        Representation::R6,
        Representation::Quat,
        Representation::QuatPlus,
        Representation::Euler,
    ];

    /// The order of the paper's figures and time table (quat_plus before quat); `ALL` is the
    /// config order, in which a grid's "all" expands.
    pub const PAPER_ORDER: [Representation; 6] = [
        Representation::Tangent,
        Representation::Matrix,
        Representation::R6,
        Representation::QuatPlus,
        Representation::Quat,
        Representation::Euler,
    ];

    /// The paper's symbol in plain text, for figure labels.
    pub fn symbol(self) -> &'static str {
        match self {
            Representation::Tangent => "m (tangent)",
            Representation::Matrix => "SO(3)",
            Representation::R6 => "SO(3) 1:2",
            Representation::Quat => "S3",
            Representation::QuatPlus => "S3+",
            Representation::Euler => "Euler",
        }
    }

    /// The paper's symbol in LaTeX (its time table's header).
    pub fn latex(self) -> &'static str {
        match self {
            Representation::Tangent => r"$\mathfrak{m}$",
            Representation::Matrix => r"$SO_3$",
            Representation::R6 => r"$SO_3^{1:2}$",
            Representation::Quat => r"$\mathcal{S}^{3}$",
            Representation::QuatPlus => r"$\mathcal{S}^{3+}$",
            Representation::Euler => r"$\measuredangle$",
        }
    }

    /// The config name.
    pub const fn name(self) -> &'static str {
        match self {
            Representation::Tangent => "tangent",
            Representation::Matrix => "matrix",
            Representation::R6 => "r6",
            Representation::Quat => "quat",
            Representation::QuatPlus => "quat_plus",
            Representation::Euler => "euler",
        }
    }

    /// Number of values of one item (state and observation size).
    pub fn size(self) -> usize {
        match self {
            Representation::Tangent | Representation::Euler => 3,
            Representation::Quat | Representation::QuatPlus => 4,
            Representation::R6 => 6,
            Representation::Matrix => 9,
        }
    }

    /// Parses a config name.
    pub fn parse(name: &str) -> Result<Self, Error> {
        Ok(match name {
            "tangent" => Representation::Tangent,
            "matrix" => Representation::Matrix,
            "r6" => Representation::R6,
            "quat" => Representation::Quat,
            "quat_plus" => Representation::QuatPlus,
            "euler" => Representation::Euler,
            _ => {
                return Err(Error::UnknownRepresentation {
                    name: name.to_string(),
                    valid: REPRESENTATION_NAMES,
                })
            }
        })
    }
}

impl FromStr for Representation {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        Representation::parse(s)
    }
}

impl fmt::Display for Representation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

/// How the values of a representation are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Encoding {
    /// The representation itself (radians, unit quaternions, …).
    #[default]
    Plain,
    /// The authors' observation scaling: tangent × √3/π, euler / (π, π/2, π), others unchanged.
    Observation,
}

impl Encoding {
    pub fn from_observation_flag(observation: bool) -> Self {
        if observation {
            Encoding::Observation
        } else {
            Encoding::Plain
        }
    }
}

/// tangent observation = τ · TANGENT_OBS_SCALE.
pub const TANGENT_OBS_SCALE: f64 = 1.732_050_807_568_877_2 / PI; // √3/π
/// euler observation = angles / EULER_OBS_SCALE (component-wise).
pub const EULER_OBS_SCALE: [f64; 3] = [PI, FRAC_PI_2, PI];

/// Euler angles (extrinsic xyz, radians) → unit quaternion: q = qz(γ)·qy(β)·qx(α).
pub fn from_euler(e: &[f64; 3]) -> Quat {
    let (sa, ca) = (0.5 * e[0]).sin_cos();
    let (sb, cb) = (0.5 * e[1]).sin_cos();
    let (sg, cg) = (0.5 * e[2]).sin_cos();
    // A product of three unit quaternions: unit to rounding, no normalisation needed.
    [
        sa * cb * cg - ca * sb * sg,
        ca * sb * cg + sa * cb * sg,
        ca * cb * sg - sa * sb * cg,
        ca * cb * cg + sa * sb * sg,
    ]
}

/// Below this share of the two radii, a half-angle circle has (numerically) zero radius:
/// gimbal lock.
const GIMBAL_LOCK: f64 = 1e-12;

/// Unit quaternion → extrinsic xyz Euler angles, α, γ ∈ [−π, π], β ∈ [−π/2, π/2].
///
/// Directly from the quaternion, no matrix: with P = (α+γ)/2, M = (α−γ)/2 and u = β/2 + π/4,
/// the product qz·qy·qx gives
///   (w − y, x + z) = √2·cos u·(cos P, sin P),   (w + y, x − z) = √2·sin u·(cos M, sin M),
/// so u = atan2(‖(w+y, x−z)‖, ‖(w−y, x+z)‖) ∈ [0, π/2] and P, M are two atan2's. Each angle comes
/// from a circle of radius ≥ ½·(its share), so the rotation is recovered to rounding even close to
/// gimbal lock; exactly at it (one radius below 1e-12 of their sum) only one of P, M exists and
/// γ := 0.
pub fn to_euler(q: &Quat) -> [f64; 3] {
    // Every angle below is an atan2 of two lengths or coordinates that scale with q, so q needs
    // no normalisation; only the gimbal-lock test is made relative. (Zero → identity → 0, 0, 0.)
    let n2 = quat::dot(q, q);
    let [x, y, z, w] = if n2 > 1e-200 && n2 < 1e300 {
        *q
    } else {
        quat::normalize(q)
    };
    // (c1, s1) has radius √2·cos u and angle P; (c2, s2) radius √2·sin u and angle M.
    let (c1, s1) = (w - y, x + z);
    let (c2, s2) = (w + y, x - z);
    // No overflow at these magnitudes, so plain square roots (hypot is slower).
    let r1 = (c1 * c1 + s1 * s1).sqrt();
    let r2 = (c2 * c2 + s2 * s2).sqrt();
    let u = r2.atan2(r1);
    let beta = 2.0 * u - FRAC_PI_2;
    let lock = GIMBAL_LOCK * (r1 + r2);
    let (p, m) = if r1 < lock {
        // β = +π/2: only M = (α − γ)/2 is defined; γ = 0 ⇒ P = M.
        let m = s2.atan2(c2);
        (m, m)
    } else if r2 < lock {
        // β = −π/2: only P = (α + γ)/2 is defined; γ = 0 ⇒ M = P.
        let p = s1.atan2(c1);
        (p, p)
    } else {
        (s1.atan2(c1), s2.atan2(c2))
    };
    [
        wrap_pi(p + m),
        beta.clamp(-FRAC_PI_2, FRAC_PI_2),
        wrap_pi(p - m),
    ]
}

/// Wraps an angle in [−2π, 2π] into [−π, π].
#[inline]
fn wrap_pi(a: f64) -> f64 {
    if a > PI {
        a - 2.0 * PI
    } else if a < -PI {
        a + 2.0 * PI
    } else {
        a
    }
}

/// One item of `repr` (`x.len() == repr.size()`) → unit quaternion. Sign: `quat` keeps the input's
/// sign (normalised), `quat_plus` gives w ≥ 0, `tangent` w ≥ 0 for ‖x‖ ≤ π (Exp's sign beyond), others
/// whatever the method gives.
///
/// `matrix` assumes a rotation matrix (Shepperd's method; use `project` first for raw matrices);
/// `r6` is Gram–Schmidt-orthonormalised first, which is the identity on valid input.
pub fn to_quat(repr: Representation, enc: Encoding, x: &[f64]) -> Quat {
    debug_assert_eq!(x.len(), repr.size());
    let obs = enc == Encoding::Observation;
    match repr {
        Representation::Tangent => {
            let s = if obs { 1.0 / TANGENT_OBS_SCALE } else { 1.0 };
            so3::exp(&[x[0] * s, x[1] * s, x[2] * s])
        }
        Representation::Matrix => {
            let m: &[f64; 9] = x.try_into().expect("length checked");
            quat::from_matrix(m)
        }
        Representation::R6 => quat::from_matrix(&so3::gram_schmidt(x)),
        Representation::Quat => quat::normalize(&[x[0], x[1], x[2], x[3]]),
        Representation::QuatPlus => quat::canonical(&quat::normalize(&[x[0], x[1], x[2], x[3]])),
        Representation::Euler => {
            let e = if obs {
                [
                    x[0] * EULER_OBS_SCALE[0],
                    x[1] * EULER_OBS_SCALE[1],
                    x[2] * EULER_OBS_SCALE[2],
                ]
            } else {
                [x[0], x[1], x[2]]
            };
            from_euler(&e)
        }
    }
}

/// Unit quaternion (normalised first; zero → identity) → one item of `repr` written to `out`
/// (`out.len() == repr.size()`).
pub fn from_quat(repr: Representation, enc: Encoding, q: &Quat, out: &mut [f64]) {
    debug_assert_eq!(out.len(), repr.size());
    let obs = enc == Encoding::Observation;
    match repr {
        Representation::Tangent => {
            let t = so3::log(q);
            let s = if obs { TANGENT_OBS_SCALE } else { 1.0 };
            out.copy_from_slice(&[t[0] * s, t[1] * s, t[2] * s]);
        }
        Representation::Matrix => out.copy_from_slice(&quat::to_matrix(q)),
        Representation::R6 => {
            let m = quat::to_matrix(q);
            out.copy_from_slice(&[m[0], m[3], m[6], m[1], m[4], m[7]]);
        }
        Representation::Quat => out.copy_from_slice(&quat::normalize(q)),
        Representation::QuatPlus => out.copy_from_slice(&quat::canonical(&quat::normalize(q))),
        Representation::Euler => {
            let e = to_euler(q);
            if obs {
                for i in 0..3 {
                    out[i] = e[i] / EULER_OBS_SCALE[i];
                }
            } else {
                out.copy_from_slice(&e);
            }
        }
    }
}
