//! Projection of raw (network) outputs onto the manifold of each representation: the nearest
//! rotation to a 3×3 matrix, Gram–Schmidt for r6, normalisation for quaternions, and the canonical
//! chart for tangent and Euler. Every input that is finite gives a defined point; none fails.
//!
//! Matrix projection, method: the special-orthogonal Procrustes problem min ‖R − A‖_F over SO(3)
//! has the SVD answer U·diag(1, 1, det(UVᵀ))·Vᵀ. Equivalently (Horn 1987, Bar-Itzhack 2000)
//! R = R(q) where q is the unit eigenvector of the largest eigenvalue of a symmetric 4×4 matrix
//! K(A), because tr(R(q)ᵀA) = qᵀK(A)q. We solve that 4×4 eigenproblem with cyclic Jacobi
//! rotations, which is unconditionally stable and gives the quaternion directly (no SVD sign
//! fix-ups). Where the answer is not unique (rank-deficient A, or det A < 0 with tied singular
//! values) both methods pick some minimiser; ours is deterministic and prefers the identity on
//! exact ties (A = 0 → identity).

use crate::quat::{self, Mat3, Quat, ZERO_NORM};
use crate::repr::{self, Encoding, Representation};
use crate::so3;

/// The rotation nearest (Frobenius) to the row-major 3×3 matrix `a`, as a unit quaternion.
pub fn nearest_rotation(a: &Mat3) -> Quat {
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return quat::IDENTITY;
    }
    // The answer is invariant to positive scaling; scaling to max |a| = 1 rules out overflow.
    let m = a.map(|v| v / scale);
    let (m00, m01, m02, m10, m11, m12, m20, m21, m22) =
        (m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]);
    // K in the (x, y, z, w) order; qᵀKq = Σᵢⱼ Rᵢⱼ(q)·Aᵢⱼ for unit q.
    let mut k = [
        [m00 - m11 - m22, m01 + m10, m02 + m20, m21 - m12],
        [m01 + m10, m11 - m00 - m22, m12 + m21, m02 - m20],
        [m02 + m20, m12 + m21, m22 - m00 - m11, m10 - m01],
        [m21 - m12, m02 - m20, m10 - m01, m00 + m11 + m22],
    ];
    let v = jacobi_eigen4(&mut k);
    // Largest eigenvalue; on exact ties the w axis (identity) wins, then x, y, z.
    let mut best = 3;
    for i in [0, 1, 2] {
        if k[i][i] > k[best][best] {
            best = i;
        }
    }
    quat::normalize(&[v[0][best], v[1][best], v[2][best], v[3][best]])
}

/// Diagonalises the symmetric 4×4 `k` in place by cyclic Jacobi rotations and returns the
/// orthogonal matrix V whose columns are the eigenvectors (k_final = Vᵀ·k·V, diagonal).
// Index loops read like the matrix algebra they implement.
#[allow(clippy::needless_range_loop)]
fn jacobi_eigen4(k: &mut [[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut v = [[0.0; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let total: f64 = k.iter().flatten().map(|x| x * x).sum();
    for _sweep in 0..50 {
        let mut off = 0.0;
        for p in 0..4 {
            for q in (p + 1)..4 {
                off += k[p][q] * k[p][q];
            }
        }
        if off <= 1e-32 * total {
            break;
        }
        for p in 0..4 {
            for q in (p + 1)..4 {
                let apq = k[p][q];
                if apq == 0.0 {
                    continue;
                }
                // Rotation J in the (p, q) plane with Jpp = Jqq = c, Jpq = s, Jqp = −s that zeroes
                // k[p][q] in Jᵀ·k·J: t = tan φ is the smaller root of t² + 2θt − 1 = 0.
                let theta = (k[q][q] - k[p][p]) / (2.0 * apq);
                let t = if theta.abs() > 1e150 {
                    0.5 / theta
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                // k ← k·J (columns p, q), then k ← Jᵀ·k (rows p, q); V ← V·J.
                for row in k.iter_mut() {
                    let (kp, kq) = (row[p], row[q]);
                    row[p] = c * kp - s * kq;
                    row[q] = s * kp + c * kq;
                }
                for col in 0..4 {
                    let (kp, kq) = (k[p][col], k[q][col]);
                    k[p][col] = c * kp - s * kq;
                    k[q][col] = s * kp + c * kq;
                }
                k[p][q] = 0.0;
                k[q][p] = 0.0;
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    v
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
/// Degenerate input: ‖a1‖ < 1e-12 gives b1 = e_x; a2 with a component orthogonal to b1 shorter
/// than 1e-12 (zero or parallel to a1) gives b2 = the unit part of e_y orthogonal to b1 (or of e_z
/// when b1 is within 45° of ±e_y). So all-zero input gives the identity.
pub fn gram_schmidt(x: &[f64]) -> Mat3 {
    let a1 = [x[0], x[1], x[2]];
    let a2 = [x[3], x[4], x[5]];
    let n1 = so3::norm3(&a1);
    let b1 = if n1 < ZERO_NORM {
        [1.0, 0.0, 0.0]
    } else {
        [a1[0] / n1, a1[1] / n1, a1[2] / n1]
    };
    let d = dot3(&a2, &b1);
    let mut u = [a2[0] - d * b1[0], a2[1] - d * b1[1], a2[2] - d * b1[2]];
    let mut n2 = so3::norm3(&u);
    if n2 < ZERO_NORM {
        let e = if b1[1] * b1[1] > 0.5 {
            [0.0, 0.0, 1.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let d = dot3(&e, &b1);
        u = [e[0] - d * b1[0], e[1] - d * b1[1], e[2] - d * b1[2]];
        n2 = so3::norm3(&u); // ≥ √½
    }
    let b2 = [u[0] / n2, u[1] / n2, u[2] / n2];
    let b3 = cross(&b1, &b2);
    [
        b1[0], b2[0], b3[0], b1[1], b2[1], b3[1], b1[2], b2[2], b3[2],
    ]
}

/// The rotation that the raw values of `repr` stand for, as a unit quaternion (sign not
/// canonical): tangent → Exp, matrix → nearest rotation, r6 → Gram–Schmidt, quat / quat_plus →
/// normalise (zero → identity; quat_plus also flipped to w ≥ 0), euler → from_euler.
pub fn raw_to_quat(repr: Representation, x: &[f64]) -> Quat {
    match repr {
        Representation::Tangent => so3::exp(&[x[0], x[1], x[2]]),
        Representation::Matrix => nearest_rotation(x.try_into().expect("length checked")),
        Representation::R6 => quat::from_matrix(&gram_schmidt(x)),
        Representation::Quat => quat::normalize(&[x[0], x[1], x[2], x[3]]),
        Representation::QuatPlus => quat::canonical(&quat::normalize(&[x[0], x[1], x[2], x[3]])),
        Representation::Euler => repr::from_euler(&[x[0], x[1], x[2]]),
    }
}

/// Projects one raw item of `repr` onto that representation's manifold, written to `out` in the
/// same representation. Idempotent. For `tangent` and `euler`, whose raw values are all valid,
/// this maps to the canonical chart (‖τ‖ ≤ π; the angle ranges of `repr::to_euler`); for `quat`
/// the sign is kept.
pub fn project(repr: Representation, x: &[f64], out: &mut [f64]) {
    match repr {
        Representation::Matrix => out.copy_from_slice(&quat::to_matrix(&nearest_rotation(
            x.try_into().expect("length checked"),
        ))),
        Representation::R6 => {
            let m = gram_schmidt(x);
            out.copy_from_slice(&[m[0], m[3], m[6], m[1], m[4], m[7]]);
        }
        _ => repr::from_quat(repr, Encoding::Plain, &raw_to_quat(repr, x), out),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_inputs_give_identity() {
        assert_eq!(nearest_rotation(&[0.0; 9]), quat::IDENTITY);
        let m = gram_schmidt(&[0.0; 6]);
        assert_eq!(m, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn nearest_rotation_of_rotation_is_itself() {
        let q = quat::normalize(&[0.3, -0.5, 0.1, -0.8]);
        let r = nearest_rotation(&quat::to_matrix(&q));
        assert!((quat::dot(&q, &r).abs() - 1.0).abs() < 1e-14);
    }
}
