//! The Lie group SO(3) on unit quaternions: Exp and Log between the tangent space (rotation
//! vectors) and the group, compose, inverse, ⊕/⊖, the geodesic distance, and the max-angle
//! (geodesic) truncation used by every action map.
//!
//! Conventions: Exp(τ) is the rotation by ‖τ‖ radians about τ/‖τ‖, returned with w = cos(‖τ‖/2),
//! so w ≥ 0 for ‖τ‖ ≤ π.
//! Log always takes the short way: it returns τ with ‖τ‖ ∈ [0, π], the double cover handled by
//! first taking the S³⁺ representative (`quat::canonical`, so at exactly π the tie rule picks the
//! sign). Inputs are normalised first (zero → identity); nothing here fails on finite input.

use crate::quat::{self, Mat3, Quat, ZERO_NORM};
use std::f64::consts::PI;

/// A rotation vector (axis × angle), the tangent space at the identity.
pub type Vec3 = [f64; 3];

/// Below this angle (or sine of the half angle), Exp and Log use their Taylor series.
const SMALL: f64 = 1e-4;

/// Euclidean norm of a 3-vector without overflow or underflow for finite input.
#[inline]
pub fn norm3(v: &Vec3) -> f64 {
    let s = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    if s.is_finite() && s > 1e-200 {
        return s.sqrt();
    }
    let m = v.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    let r = [v[0] / m, v[1] / m, v[2] / m];
    m * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()
}

/// Exp: rotation vector → unit quaternion with w ≥ 0 (for ‖τ‖ ≤ π).
pub fn exp(tau: &Vec3) -> Quat {
    let theta = norm3(tau);
    let (k, w) = if theta < SMALL {
        // sin(θ/2)/θ and cos(θ/2) to O(θ⁶); the neglected terms are below 1e-25.
        let t2 = theta * theta;
        (
            0.5 - t2 / 48.0 + t2 * t2 / 3840.0,
            1.0 - t2 / 8.0 + t2 * t2 / 384.0,
        )
    } else {
        let (s, c) = (0.5 * theta).sin_cos();
        (s / theta, c)
    };
    // Unit by construction (sin² + cos² = 1 to rounding): no normalisation needed.
    [k * tau[0], k * tau[1], k * tau[2], w]
}

/// Log: unit quaternion → rotation vector with ‖τ‖ ∈ [0, π] (the short way).
pub fn log(q: &Quat) -> Vec3 {
    // Log is invariant to the scale of q (both branches below depend on v/w or atan2(n, w)·v/n
    // only), so only the sign needs fixing; a length far from 1 (subnormal, 1e300) is normalised
    // first, as θ/n would overflow.
    let q = quat::canonical(&quat::nonzero(q));
    let v = [q[0], q[1], q[2]];
    let w = q[3]; // ≥ 0
    let n = norm3(&v);
    if n == 0.0 {
        return [0.0; 3]; // identity, and the zero quaternion (= identity by convention)
    }
    let k = if n < SMALL * w {
        // θ/n = 2·atan(t)/(t·w) with t = n/w < 1e-4; atan(t)/t = 1 − t²/3 + t⁴/5 − ….
        let t = n / w;
        let t2 = t * t;
        2.0 * (1.0 - t2 / 3.0 + t2 * t2 / 5.0) / w
    } else {
        // atan2 is accurate over the whole range, including θ = π (w = 0) where acos is not.
        2.0 * n.atan2(w) / n
    };
    [k * v[0], k * v[1], k * v[2]]
}

/// The rotation angle of q in [0, π] (scale-invariant; zero counts as the identity).
#[inline]
pub fn angle(q: &Quat) -> f64 {
    let n = norm3(&[q[0], q[1], q[2]]);
    2.0 * n.atan2(q[3].abs())
}

/// a·b: first b, then a (in the fixed frame); inputs normalised first.
pub fn compose(a: &Quat, b: &Quat) -> Quat {
    quat::normalize(&quat::mul(&quat::nonzero(a), &quat::nonzero(b)))
}

/// The inverse rotation (conjugate of the normalised input).
pub fn inverse(q: &Quat) -> Quat {
    quat::conj(&quat::normalize(q))
}

/// q ⊕ τ = q·Exp(τ): τ is expressed in q's (body) frame.
pub fn oplus(q: &Quat, tau: &Vec3) -> Quat {
    quat::normalize(&quat::mul(&quat::nonzero(q), &exp(tau)))
}

/// q1 ⊖ q2 = Log(q1⁻¹·q2), so that q1 ⊕ (q1 ⊖ q2) = q2 (as rotations).
pub fn ominus(q1: &Quat, q2: &Quat) -> Vec3 {
    log(&quat::mul(
        &quat::conj(&quat::nonzero(q1)),
        &quat::nonzero(q2),
    ))
}

/// Geodesic distance: the angle of q1⁻¹·q2 in [0, π]. A metric on SO(3) (sign of q irrelevant).
pub fn distance(q1: &Quat, q2: &Quat) -> f64 {
    angle(&quat::mul(
        &quat::conj(&quat::nonzero(q1)),
        &quat::nonzero(q2),
    ))
    .min(PI)
}

/// Geodesic truncation: moves from `s` towards `s_des` along the geodesic, by at most
/// `max_angle` radians: with δ = s⁻¹·s_des, returns s·Exp(min(1, max_angle/‖Log δ‖)·Log δ).
///
/// The result lies in the same hemisphere of S³ as `s` (⟨s, s'⟩ ≥ 0), so a trajectory of states
/// is continuous on S³. `max_angle` must be ≥ 0 (checked by the callers); +∞ means no limit.
pub fn truncate_towards(s: &Quat, s_des: &Quat, max_angle: f64) -> Quat {
    let s = quat::normalize(s);
    let mut tau = log(&quat::mul(&quat::conj(&s), &quat::normalize(s_des)));
    let theta = norm3(&tau);
    if theta > max_angle {
        let f = max_angle / theta;
        tau = [tau[0] * f, tau[1] * f, tau[2] * f];
    }
    quat::normalize(&quat::mul(&s, &exp(&tau)))
}

#[inline]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline]
fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Gram–Schmidt of the r6 layout [a1 (3), a2 (3)] (two columns) → row-major rotation matrix with
/// columns b1 = a1/‖a1‖, b2 = normalise(a2 − (a2·b1)·b1), b3 = b1 × b2.
///
/// Lengths follow the crate's rule (quat.rs): any non-zero column has a direction, whatever its
/// length. Degenerate input: a1 = 0 gives b1 = e_x; a2 with a component orthogonal to b1 shorter
/// than 1e-12 × ‖a2‖ (zero, or parallel to a1 to rounding) gives b2 = the unit part of e_y
/// orthogonal to b1 (or of e_z when b1 is within 45° of ±e_y). So all-zero input gives the identity.
pub fn gram_schmidt(x: &[f64]) -> Mat3 {
    let a1 = [x[0], x[1], x[2]];
    let n1 = norm3(&a1);
    let b1 = if n1 == 0.0 {
        [1.0, 0.0, 0.0]
    } else {
        [a1[0] / n1, a1[1] / n1, a1[2] / n1]
    };
    // a2 scaled to its largest component first: the projection below cannot overflow.
    let s2 = x[3].abs().max(x[4].abs()).max(x[5].abs());
    let a2 = if s2 > 0.0 && !(1e-100..=1e100).contains(&s2) { [x[3] / s2, x[4] / s2, x[5] / s2] } else { [x[3], x[4], x[5]] };
    let d = dot3(&a2, &b1);
    let mut u = [a2[0] - d * b1[0], a2[1] - d * b1[1], a2[2] - d * b1[2]];
    let mut n2 = norm3(&u);
    if n2 == 0.0 || n2 < ZERO_NORM * norm3(&a2) {
        let e = if b1[1] * b1[1] > 0.5 {
            [0.0, 0.0, 1.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let d = dot3(&e, &b1);
        u = [e[0] - d * b1[0], e[1] - d * b1[1], e[2] - d * b1[2]];
        n2 = norm3(&u); // ≥ √½
    }
    let b2 = [u[0] / n2, u[1] / n2, u[2] / n2];
    let b3 = cross(&b1, &b2);
    [
        b1[0], b2[0], b3[0], b1[1], b2[1], b3[1], b1[2], b2[2], b3[2],
    ]
}


#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_log_small_and_pi() {
        for &t in &[0.0, 1e-300, 1e-8, 1e-5, 1e-4, 1.0, PI - 1e-6, PI] {
            let tau = [t * 0.6, -t * 0.8, 0.0];
            let back = log(&exp(&tau));
            for i in 0..3 {
                assert!(
                    (back[i] - tau[i]).abs() <= 1e-14 * t.max(1.0),
                    "{t}: {back:?}"
                );
            }
        }
    }
}
