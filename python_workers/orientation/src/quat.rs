//! Unit quaternions as the group element: storage order, the Hamilton product, conjugate,
//! normalisation, the canonical sign (S³⁺), and the exact quaternion ↔ rotation-matrix maps.
//!
//! Order is (x, y, z, w): the vector part first, the scalar last (the authors' and scipy's order).
//! A quaternion q rotates a vector v as q·(v, 0)·q*, i.e. the active rotation whose matrix is
//! [`to_matrix`]. Functions here never fail. The one rule for lengths, everywhere in the crate: a
//! quaternion is normalised before it is used, whatever its length (1e-300 and 1e300 alike, without
//! overflow or underflow); only the exact zero, which has no direction, is the identity.

/// A quaternion (x, y, z, w).
pub type Quat = [f64; 4];
/// A 3×3 matrix, row-major: `m[3 * row + col]`.
pub type Mat3 = [f64; 9];

/// The identity rotation.
pub const IDENTITY: Quat = [0.0, 0.0, 0.0, 1.0];

/// Relative degeneracy threshold: a part shorter than this times its input's length (a Gram–Schmidt
/// residual of parallel columns, a gimbal-lock radius) is rounding noise and has no direction.
pub const ZERO_NORM: f64 = 1e-12;

/// Squared lengths in this range multiply and add without overflow or underflow, so quaternions of
/// such length are used as they are; outside it they are scaled to unit length first.
const SAFE_SQUARED: std::ops::RangeInclusive<f64> = 1e-100..=1e100;

#[inline]
pub fn dot(a: &Quat, b: &Quat) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

/// Euclidean norm without overflow or underflow for any finite input.
#[inline]
pub fn norm(q: &Quat) -> f64 {
    let s = dot(q, q);
    if s.is_finite() && s > 1e-200 {
        return s.sqrt();
    }
    let m = q.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    let r = [q[0] / m, q[1] / m, q[2] / m, q[3] / m];
    m * dot(&r, &r).sqrt()
}

/// The Hamilton product a·b (apply b first, then a).
#[inline]
pub fn mul(a: &Quat, b: &Quat) -> Quat {
    let [ax, ay, az, aw] = *a;
    let [bx, by, bz, bw] = *b;
    [
        aw * bx + bw * ax + ay * bz - az * by,
        aw * by + bw * ay + az * bx - ax * bz,
        aw * bz + bw * az + ax * by - ay * bx,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

/// The conjugate, which is the inverse of a unit quaternion.
#[inline]
pub fn conj(q: &Quat) -> Quat {
    [-q[0], -q[1], -q[2], q[3]]
}

/// q / ‖q‖ for any finite q (the exact zero: the identity).
#[inline]
pub fn normalize(q: &Quat) -> Quat {
    let n = norm(q);
    if n == 0.0 {
        return IDENTITY;
    }
    if n.is_infinite() {
        // Finite components whose length exceeds f64::MAX (four of 1e308): scaled to at most 1
        // first, then normalised (q / ∞ would be the zero quaternion, read as the identity).
        let m = q.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        let r = [q[0] / m, q[1] / m, q[2] / m, q[3] / m];
        let nr = norm(&r);
        return [r[0] / nr, r[1] / nr, r[2] / nr, r[3] / nr];
    }
    if (ZERO_NORM..=1e150).contains(&n) {
        let r = 1.0 / n; // the common case (a reciprocal and four products)
        return [q[0] * r, q[1] * r, q[2] * r, q[3] * r];
    }
    // Tiny or huge: divide (1/n would overflow, or lose bits as a subnormal).
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// q itself when its length is safe for products and sums (the common case: the scale-invariant
/// operations, Log, angles and products normalised afterwards, need no normalisation), else q
/// normalised (the exact zero: the identity).
#[inline]
pub fn nonzero(q: &Quat) -> Quat {
    if SAFE_SQUARED.contains(&dot(q, q)) {
        return *q;
    }
    normalize(q)
}

/// True when q is the representative of its rotation in S³⁺: w > 0, or on a tie at w = 0 the
/// first non-zero of x, y, z is positive.
#[inline]
pub fn is_canonical(q: &Quat) -> bool {
    for &c in [q[3], q[0], q[1], q[2]].iter() {
        if c != 0.0 {
            return c > 0.0;
        }
    }
    true
}

/// The S³⁺ representative: q or −q, whichever [`is_canonical`]. Ties are exact zeros; a w of
/// −1e-300 is negative and flips. −0.0 counts as zero.
#[inline]
pub fn canonical(q: &Quat) -> Quat {
    if q[3] != 0.0 {
        // The common case without a data-dependent branch (w's sign is random for random input).
        // `+ 0.0` turns a flipped 0.0 (now −0.0) back into +0.0.
        let s = 1.0f64.copysign(q[3]);
        return [q[0] * s + 0.0, q[1] * s + 0.0, q[2] * s + 0.0, q[3] * s];
    }
    if is_canonical(q) {
        // Also turns any -0.0 in a tie position into +0.0 so the output is bit-stable.
        [q[0] + 0.0, q[1] + 0.0, q[2] + 0.0, q[3] + 0.0]
    } else {
        [-q[0] + 0.0, -q[1] + 0.0, -q[2] + 0.0, -q[3] + 0.0]
    }
}

/// The rotation matrix of q/‖q‖ (zero → identity), without a square root: with s = 2/‖q‖² the
/// unit-quaternion formula 1 − 2(y² + z²), 2(xy − zw), … becomes 1 − s(y² + z²), s(xy − zw), ….
pub fn to_matrix(q: &Quat) -> Mat3 {
    let n2 = dot(q, q);
    let [x, y, z, w] = if n2 > 1e-200 && n2 < 1e300 {
        *q
    } else {
        normalize(q)
    };
    let s = 2.0 / (x * x + y * y + z * z + w * w);
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (xw, yw, zw) = (x * w, y * w, z * w);
    [
        1.0 - s * (yy + zz),
        s * (xy - zw),
        s * (xz + yw),
        s * (xy + zw),
        1.0 - s * (xx + zz),
        s * (yz - xw),
        s * (xz - yw),
        s * (yz + xw),
        1.0 - s * (xx + yy),
    ]
}

/// The unit quaternion of a rotation matrix by the largest-pivot (Shepperd) method, normalised.
///
/// Exact for orthonormal matrices; for a matrix that is merely close to a rotation (e.g. a float32
/// observation) it gives a nearby rotation. Use `project::nearest_rotation` for arbitrary matrices.
/// The sign of the result is not canonical.
pub fn from_matrix(m: &Mat3) -> Quat {
    let (m00, m01, m02) = (m[0], m[1], m[2]);
    let (m10, m11, m12) = (m[3], m[4], m[5]);
    let (m20, m21, m22) = (m[6], m[7], m[8]);
    let trace = m00 + m11 + m22;
    // 4w² = 1 + tr, 4x² = 1 + m00 − m11 − m22, …: divide by the largest of the four so the
    // division is by a number of at least 1/2 (after the square root).
    let q = if trace >= m00 && trace >= m11 && trace >= m22 {
        let s = (1.0 + trace).max(0.0).sqrt() * 2.0; // 4w
        [(m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s]
    } else if m00 >= m11 && m00 >= m22 {
        let s = (1.0 + m00 - m11 - m22).max(0.0).sqrt() * 2.0; // 4x
        [0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s]
    } else if m11 >= m22 {
        let s = (1.0 - m00 + m11 - m22).max(0.0).sqrt() * 2.0; // 4y
        [(m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s]
    } else {
        let s = (1.0 - m00 - m11 + m22).max(0.0).sqrt() * 2.0; // 4z
        [(m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s]
    };
    if q.iter().all(|c| c.is_finite()) {
        normalize(&q)
    } else {
        // Only reachable for a far-from-rotation input such as the zero matrix (s = 0).
        IDENTITY
    }
}

/// Rotates the vector v by the unit quaternion q.
pub fn rotate(q: &Quat, v: &[f64; 3]) -> [f64; 3] {
    let p = mul(&mul(q, &[v[0], v[1], v[2], 0.0]), &conj(q));
    [p[0], p[1], p[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_tie_rule() {
        assert_eq!(canonical(&[1.0, 0.0, 0.0, -0.0]), [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(canonical(&[-1.0, 0.0, 0.0, 0.0]), [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(canonical(&[0.0, -0.6, 0.8, 0.0]), [0.0, 0.6, -0.8, 0.0]);
        assert_eq!(canonical(&[0.0, 0.0, -1.0, 0.0]), [0.0, 0.0, 1.0, 0.0]);
        assert_eq!(canonical(&[0.3, 0.0, 0.0, -0.5]), [-0.3, 0.0, 0.0, 0.5]);
    }

    #[test]
    fn zero_normalises_to_identity() {
        assert_eq!(normalize(&[0.0; 4]), IDENTITY);
        assert_eq!(normalize(&[1e-13, 0.0, 0.0, 0.0]), [1.0, 0.0, 0.0, 0.0]); // only the exact zero has no direction
        assert_eq!(normalize(&[0.0, 0.0, -1e-310, 0.0]), [0.0, 0.0, -1.0, 0.0]);
        let big = normalize(&[1e300, 1e300, 0.0, 0.0]);
        assert!((big[0] - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15);
    }

    #[test]
    fn matrix_round_trip_all_pivots() {
        // One quaternion dominated by each component selects each branch of Shepperd's method.
        for q in [
            [0.1, 0.2, 0.3, 0.9],
            [0.9, 0.2, 0.3, 0.1],
            [0.1, 0.9, 0.3, 0.2],
            [0.1, 0.2, 0.9, 0.3],
        ] {
            let q = normalize(&q);
            let back = from_matrix(&to_matrix(&q));
            let d = dot(&q, &back).abs();
            assert!((d - 1.0).abs() < 1e-14, "{q:?} -> {back:?}");
        }
    }
}
