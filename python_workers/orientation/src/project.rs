//! Projection of raw (network) outputs onto the manifold of each representation: the nearest
//! rotation to a 3×3 matrix, Gram–Schmidt for r6, normalisation for quaternions, and the canonical
//! chart for tangent and Euler. Every input that is finite gives a defined point; none fails.
//!
//! Matrix projection, method: the special-orthogonal Procrustes problem min ‖R − A‖_F over SO(3)
//! has the SVD answer U·diag(1, 1, det(UVᵀ))·Vᵀ. Equivalently (Horn 1987, Bar-Itzhack 2000)
//! R = R(q) where q is the unit eigenvector of the largest eigenvalue of a symmetric 4×4 matrix
//! K(A), because tr(R(q)ᵀA) = qᵀK(A)q. The fast path (Theobald's QCP idea): K is traceless, so
//! its largest eigenvalue is the largest root of λ⁴ + c₂λ² + c₁λ + c₀, found by Newton's method
//! from the upper bound ‖K‖_F (monotone for a real-rooted polynomial), and the eigenvector is a
//! column of the adjugate of K − λI; the answer is accepted only if its residual ‖Kq − λq‖ is at
//! rounding level. Otherwise (nearly tied eigenvalues, where the adjugate vanishes) the 4×4
//! eigenproblem is solved by cyclic Jacobi rotations, which is unconditionally stable. Where the
//! answer is not unique (rank-deficient A, or det A < 0 with tied singular values) both methods
//! pick some minimiser; ours is deterministic and prefers the identity on exact ties (A = 0 →
//! identity).

use crate::quat::{self, Mat3, Quat};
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
    if let Some(q) = largest_eigenvector_fast(&k) {
        return q;
    }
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

#[inline]
fn det3(a: [f64; 9]) -> f64 {
    a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) + a[2] * (a[3] * a[7] - a[4] * a[6])
}

/// The minor of the 4×4 `a` without row `r` and column `c`.
#[inline]
fn minor(a: &[[f64; 4]; 4], r: usize, c: usize) -> f64 {
    let mut m = [0.0; 9];
    let mut n = 0;
    for (i, row) in a.iter().enumerate() {
        if i == r {
            continue;
        }
        for (j, &x) in row.iter().enumerate() {
            if j != c {
                m[n] = x;
                n += 1;
            }
        }
    }
    det3(m)
}

/// The unit eigenvector of the largest eigenvalue of the symmetric, traceless 4×4 `k` (entries of
/// magnitude at most 3), or None where it is not well determined (then Jacobi decides).
#[allow(clippy::needless_range_loop)]
fn largest_eigenvector_fast(k: &[[f64; 4]; 4]) -> Option<Quat> {
    // Characteristic polynomial λ⁴ + c2 λ² + c1 λ + c0 of a traceless matrix (Newton's identities).
    let mut k2 = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            k2[i][j] = (0..4).map(|l| k[i][l] * k[l][j]).sum();
        }
    }
    let tr2: f64 = (0..4).map(|i| k2[i][i]).sum();
    let tr3: f64 = (0..4).map(|i| (0..4).map(|l| k2[i][l] * k[l][i]).sum::<f64>()).sum();
    let det = (0..4).map(|c| if c % 2 == 0 { 1.0 } else { -1.0 } * k[0][c] * minor(k, 0, c)).sum::<f64>();
    let (c2, c1, c0) = (-0.5 * tr2, -tr3 / 3.0, det);
    let mut lambda = tr2.sqrt(); // ≥ every |eigenvalue|
    if lambda == 0.0 {
        return None;
    }
    for _ in 0..60 {
        let l2 = lambda * lambda;
        let p = (l2 + c2) * l2 + c1 * lambda + c0;
        let dp = 4.0 * l2 * lambda + 2.0 * c2 * lambda + c1;
        if dp <= 0.0 {
            break;
        }
        let step = p / dp;
        lambda -= step;
        if step.abs() <= 1e-15 * lambda.abs().max(1e-300) {
            break;
        }
    }
    // A column of adj(K − λI) is a multiple of the eigenvector: take the one with the largest
    // diagonal cofactor (the largest |q_i|).
    let mut a = *k;
    for (i, row) in a.iter_mut().enumerate() {
        row[i] -= lambda;
    }
    let diag: [f64; 4] = std::array::from_fn(|i| minor(&a, i, i).abs());
    let col = (0..4).fold(0, |best, i| if diag[i] > diag[best] { i } else { best });
    let v: [f64; 4] = std::array::from_fn(|r| if (r + col) % 2 == 0 { 1.0 } else { -1.0 } * minor(&a, col, r));
    let norm = quat::norm(&v);
    if !(norm > 1e-6 * tr2 * tr2.sqrt()) {
        return None; // eigenvalues (nearly) tied: the adjugate vanishes
    }
    let q = [v[0] / norm, v[1] / norm, v[2] / norm, v[3] / norm];
    let residual: f64 = (0..4).map(|i| ((0..4).map(|j| k[i][j] * q[j]).sum::<f64>() - lambda * q[i]).powi(2)).sum::<f64>().sqrt();
    (residual <= 1e-12 * tr2.sqrt().max(1.0)).then_some(q)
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

// Gram–Schmidt (the r6 map) lives in so3.rs, beside the other rotation-matrix maps: repr.rs
// decodes r6 with it too, and neither module imports the other through it.
pub use crate::so3::gram_schmidt;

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
    fn the_fast_eigenvector_agrees_with_jacobi_and_is_used_almost_always() {
        let mut seed: u64 = 12345;
        let mut uniform = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut fast = 0;
        for _ in 0..20_000 {
            let m: [f64; 9] = std::array::from_fn(|_| uniform());
            let (m00, m01, m02, m10, m11, m12, m20, m21, m22) = (m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]);
            let k = [
                [m00 - m11 - m22, m01 + m10, m02 + m20, m21 - m12],
                [m01 + m10, m11 - m00 - m22, m12 + m21, m02 - m20],
                [m02 + m20, m12 + m21, m22 - m00 - m11, m10 - m01],
                [m21 - m12, m02 - m20, m10 - m01, m00 + m11 + m22],
            ];
            let mut kj = k;
            let v = jacobi_eigen4(&mut kj);
            let best = (0..4).fold(3, |b, i| if kj[i][i] > kj[b][b] { i } else { b });
            let slow = quat::normalize(&[v[0][best], v[1][best], v[2][best], v[3][best]]);
            if let Some(q) = largest_eigenvector_fast(&k) {
                fast += 1;
                let dot = (0..4).map(|i| q[i] * slow[i]).sum::<f64>().abs();
                assert!(1.0 - dot < 1e-9, "{m:?}: fast {q:?} vs Jacobi {slow:?}");
            }
        }
        assert!(fast > 19_900, "the fast path answered {fast} of 20,000");
    }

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
