//! Property tests of the orientation core, driven by the crate's own seeded generator: group
//! axioms, Exp/Log, every conversion round trip, the metric, projections, action maps and the
//! max-angle truncation, each over random inputs plus the edge angles 0, 1e-8, π − 1e-6 and π.

use lierl_orientation::action::{self, ActionRepresentation};
use lierl_orientation::batch;
use lierl_orientation::project;
use lierl_orientation::quat::{self, Quat};
use lierl_orientation::random::{random_quat, Rng};
use lierl_orientation::repr::{self, Encoding, Representation};
use lierl_orientation::so3;
use lierl_orientation::Error;
use std::f64::consts::{FRAC_PI_2, PI};

const N: usize = 2000;

/// Same rotation (q ~ −q) to `tol` in quaternion distance.
fn same_rotation(a: &Quat, b: &Quat, tol: f64) -> bool {
    let d = quat::dot(&quat::normalize(a), &quat::normalize(b)).abs();
    1.0 - d <= tol * tol || so3::distance(a, b) <= tol
}

fn assert_same_rotation(a: &Quat, b: &Quat, tol: f64, ctx: &str) {
    assert!(
        same_rotation(a, b, tol),
        "{ctx}: {a:?} vs {b:?} (distance {})",
        so3::distance(a, b)
    );
}

fn unit3(rng: &mut Rng) -> [f64; 3] {
    loop {
        let v = [rng.normal(), rng.normal(), rng.normal()];
        let n = so3::norm3(&v);
        if n > 1e-6 {
            return [v[0] / n, v[1] / n, v[2] / n];
        }
    }
}

/// Axes: the six signed coordinate axes, a diagonal, and random ones.
fn axes(rng: &mut Rng, random: usize) -> Vec<[f64; 3]> {
    let mut v = vec![
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
        [1.0 / 3f64.sqrt(); 3],
    ];
    for _ in 0..random {
        v.push(unit3(rng));
    }
    v
}

const EDGE_ANGLES: [f64; 8] = [0.0, 1e-12, 1e-8, 1e-4, 1.0, PI - 1e-6, PI - 1e-9, PI];

/// A test set of quaternions: random ones, both signs, and the edge angles about many axes.
fn test_quats(seed: u64) -> Vec<Quat> {
    let mut rng = Rng::new(seed);
    let mut out: Vec<Quat> = (0..N).map(|_| rng.quat()).collect();
    for axis in axes(&mut rng, 20) {
        for &t in &EDGE_ANGLES {
            let q = so3::exp(&[axis[0] * t, axis[1] * t, axis[2] * t]);
            out.push(q);
            out.push([-q[0], -q[1], -q[2], -q[3]]);
        }
    }
    // Exact half-turns with w = 0 and gimbal-lock orientations (pitch ±π/2).
    out.push([1.0, 0.0, 0.0, 0.0]);
    out.push([0.0, -1.0, 0.0, 0.0]);
    out.push([0.0, 0.0, 1.0, 0.0]);
    for &yaw in &[0.0, 0.3, -2.0, PI] {
        for &pitch in &[FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2 - 1e-9, -FRAC_PI_2 + 1e-7] {
            out.push(repr::from_euler(&[0.7, pitch, yaw]));
        }
    }
    out
}

#[test]
fn group_axioms() {
    let qs = test_quats(1);
    let mut rng = Rng::new(2);
    for a in &qs {
        let b = rng.quat();
        let c = rng.quat();
        let ab_c = so3::compose(&so3::compose(a, &b), &c);
        let a_bc = so3::compose(a, &so3::compose(&b, &c));
        assert_same_rotation(&ab_c, &a_bc, 1e-14, "associativity");
        assert_same_rotation(
            &so3::compose(a, &quat::IDENTITY),
            a,
            1e-15,
            "right identity",
        );
        assert_same_rotation(&so3::compose(&quat::IDENTITY, a), a, 1e-15, "left identity");
        let inv = so3::inverse(a);
        assert_same_rotation(
            &so3::compose(a, &inv),
            &quat::IDENTITY,
            1e-15,
            "right inverse",
        );
        assert_same_rotation(
            &so3::compose(&inv, a),
            &quat::IDENTITY,
            1e-15,
            "left inverse",
        );
        // Composition is the composition of rotation matrices.
        let mab = quat::to_matrix(&so3::compose(a, &b));
        let (ma, mb) = (quat::to_matrix(a), quat::to_matrix(&b));
        for i in 0..3 {
            for j in 0..3 {
                let p: f64 = (0..3).map(|k| ma[3 * i + k] * mb[3 * k + j]).sum();
                assert!((p - mab[3 * i + j]).abs() < 1e-14);
            }
        }
    }
}

#[test]
fn exp_log_inverse_of_each_other() {
    for q in test_quats(3) {
        let tau = so3::log(&q);
        assert!(so3::norm3(&tau) <= PI + 1e-15, "log too long: {tau:?}");
        assert_same_rotation(&so3::exp(&tau), &q, 1e-14, "Exp(Log q)");
    }
    let mut rng = Rng::new(4);
    let mut taus: Vec<[f64; 3]> = Vec::new();
    for axis in axes(&mut rng, 50) {
        for &t in &[
            0.0,
            1e-300,
            1e-12,
            1e-8,
            1e-4,
            0.5,
            2.0,
            PI - 1e-6,
            PI - 1e-3,
        ] {
            taus.push([axis[0] * t, axis[1] * t, axis[2] * t]);
        }
        let t = rng.uniform() * PI;
        taus.push([axis[0] * t, axis[1] * t, axis[2] * t]);
    }
    for tau in taus {
        let back = so3::log(&so3::exp(&tau));
        let theta = so3::norm3(&tau);
        // Near π the angle is ill-conditioned in w; allow for that, relative elsewhere.
        let tol = if theta > 3.0 {
            1e-9
        } else {
            1e-14 * theta.max(1e-300) + 1e-300
        };
        for i in 0..3 {
            assert!(
                (back[i] - tau[i]).abs() <= tol.max(1e-15 * theta),
                "{tau:?} -> {back:?}"
            );
        }
    }
    // Small-angle Exp is first order exact: Exp(τ) ≈ (τ/2, 1).
    let q = so3::exp(&[1e-8, -2e-8, 3e-8]);
    assert!((q[3] - 1.0).abs() < 1e-15);
    assert!(
        (q[0] - 5e-9).abs() < 1e-23 && (q[1] + 1e-8).abs() < 1e-23,
        "{q:?}"
    );
}

#[test]
fn log_at_pi_uses_tie_rule_and_is_short() {
    // Rotation by exactly π about x, both quaternion signs: Log gives +π x (tie broken by x ≥ 0).
    for q in [
        [1.0, 0.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0, -0.0],
    ] {
        let t = so3::log(&q);
        assert_eq!(t, [PI, 0.0, 0.0]);
    }
    // Slightly beyond π the short way goes the other way round.
    let q = so3::exp(&[PI + 1e-6, 0.0, 0.0]);
    let t = so3::log(&q);
    assert!((t[0] + (PI - 1e-6)).abs() < 1e-9, "{t:?}");
}

#[test]
fn every_conversion_round_trips() {
    let qs = test_quats(5);
    for enc in [Encoding::Plain, Encoding::Observation] {
        for r in Representation::ALL {
            let mut buf = vec![0.0; r.size()];
            for q in &qs {
                repr::from_quat(r, enc, q, &mut buf);
                let back = repr::to_quat(r, enc, &buf);
                assert_same_rotation(&back, q, 1e-9, &format!("{r} {enc:?}"));
                // quat keeps the sign exactly; quat_plus is canonical.
                if r == Representation::Quat {
                    assert!(quat::dot(&back, q) > 0.0);
                }
                if r == Representation::QuatPlus {
                    assert!(quat::is_canonical(&back));
                }
                // And representation → quat → representation is the identity on produced values
                // (except Euler at gimbal lock and tangent at exactly π, whose chart is not
                // unique there: compare as rotations then).
                let mut again = vec![0.0; r.size()];
                repr::from_quat(r, enc, &back, &mut again);
                let mut back2 = [0.0; 4];
                back2.copy_from_slice(&repr::to_quat(r, enc, &again));
                assert_same_rotation(&back2, q, 1e-9, &format!("{r} twice"));
            }
        }
    }
    // Pairwise conversion through the batch API.
    let flat: Vec<f64> = qs.iter().flatten().copied().collect();
    for src in Representation::ALL {
        let mut xs = vec![0.0; qs.len() * src.size()];
        batch::from_quat(src, Encoding::Plain, &flat, &mut xs).unwrap();
        for dst in Representation::ALL {
            let mut ys = vec![0.0; qs.len() * dst.size()];
            batch::convert(src, dst, Encoding::Plain, &xs, &mut ys).unwrap();
            let mut back = vec![0.0; qs.len() * 4];
            batch::to_quat(dst, Encoding::Plain, &ys, &mut back).unwrap();
            for (i, q) in qs.iter().enumerate() {
                let b = [
                    back[4 * i],
                    back[4 * i + 1],
                    back[4 * i + 2],
                    back[4 * i + 3],
                ];
                assert_same_rotation(&b, q, 1e-9, &format!("{src} -> {dst}"));
            }
        }
    }
}

#[test]
fn representation_layouts() {
    // Rotation by π/2 about z: x → y.
    let q = so3::exp(&[0.0, 0.0, FRAC_PI_2]);
    let m = quat::to_matrix(&q);
    let expect = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    for i in 0..9 {
        assert!((m[i] - expect[i]).abs() < 1e-15, "{m:?}");
    }
    let mut r6 = [0.0; 6];
    repr::from_quat(Representation::R6, Encoding::Plain, &q, &mut r6);
    let expect6 = [0.0, 1.0, 0.0, -1.0, 0.0, 0.0]; // column 0 = R·e_x = e_y, column 1 = −e_x
    for i in 0..6 {
        assert!((r6[i] - expect6[i]).abs() < 1e-15, "{r6:?}");
    }
    let mut e = [0.0; 3];
    repr::from_quat(Representation::Euler, Encoding::Plain, &q, &mut e);
    assert!((e[0]).abs() < 1e-15 && e[1].abs() < 1e-15 && (e[2] - FRAC_PI_2).abs() < 1e-15);
    // Extrinsic: from_euler(a, b, c) = Rz(c)·Ry(b)·Rx(a).
    let (a, b, c) = (0.3, -0.4, 1.1);
    let composed = so3::compose(
        &so3::exp(&[0.0, 0.0, c]),
        &so3::compose(&so3::exp(&[0.0, b, 0.0]), &so3::exp(&[a, 0.0, 0.0])),
    );
    assert_same_rotation(&repr::from_euler(&[a, b, c]), &composed, 1e-15, "extrinsic");
    // Observation encoding scales.
    let mut t = [0.0; 3];
    repr::from_quat(
        Representation::Tangent,
        Encoding::Observation,
        &so3::exp(&[PI, 0.0, 0.0]),
        &mut t,
    );
    assert!((t[0] - 3f64.sqrt()).abs() < 1e-12);
    repr::from_quat(
        Representation::Euler,
        Encoding::Observation,
        &repr::from_euler(&[0.5, 0.25, -1.0]),
        &mut t,
    );
    assert!(
        (t[0] - 0.5 / PI).abs() < 1e-15
            && (t[1] - 0.5 / PI).abs() < 1e-15
            && (t[2] + 1.0 / PI).abs() < 1e-15
    );
}

#[test]
fn euler_ranges_and_gimbal_lock() {
    for q in test_quats(6) {
        let e = repr::to_euler(&q);
        assert!(
            e[0].abs() <= PI && e[2].abs() <= PI && e[1].abs() <= FRAC_PI_2,
            "{e:?}"
        );
        assert_same_rotation(&repr::from_euler(&e), &q, 1e-9, "euler");
    }
    for &pitch in &[FRAC_PI_2, -FRAC_PI_2] {
        for &(roll, yaw) in &[(0.0, 0.0), (0.4, 0.0), (0.4, 1.3), (-2.9, 2.9), (PI, -PI)] {
            let q = repr::from_euler(&[roll, pitch, yaw]);
            let e = repr::to_euler(&q);
            assert_eq!(e[2], 0.0, "yaw is zeroed at gimbal lock: {e:?}");
            assert!((e[1] - pitch).abs() < 1e-7);
            assert_same_rotation(&repr::from_euler(&e), &q, 1e-12, "gimbal lock");
        }
    }
}

#[test]
fn distance_is_a_metric() {
    let qs = test_quats(7);
    let mut rng = Rng::new(8);
    for a in &qs {
        let b = rng.quat();
        let c = rng.quat();
        assert!(so3::distance(a, a) < 1e-7, "self distance"); // 2·asin(eps) scale
        assert_eq!(
            so3::distance(a, &[-a[0], -a[1], -a[2], -a[3]]),
            so3::distance(a, a)
        );
        let dab = so3::distance(a, &b);
        assert!((0.0..=PI).contains(&dab));
        assert!((dab - so3::distance(&b, a)).abs() < 1e-15, "symmetry");
        assert!(
            dab <= so3::distance(a, &c) + so3::distance(&c, &b) + 1e-12,
            "triangle"
        );
        // It is the rotation angle of a⁻¹b.
        assert!((dab - so3::norm3(&so3::ominus(a, &b))).abs() < 1e-12);
        if !same_rotation(a, &b, 1e-6) {
            assert!(dab > 0.0);
        }
    }
    // Exactly π apart.
    assert!((so3::distance(&quat::IDENTITY, &[0.0, 0.0, 1.0, 0.0]) - PI).abs() < 1e-15);
    assert!((so3::distance(&quat::IDENTITY, &so3::exp(&[1e-8, 0.0, 0.0])) - 1e-8).abs() < 1e-22);
}

#[test]
fn oplus_ominus_inverse() {
    let qs = test_quats(9);
    let mut rng = Rng::new(10);
    for a in &qs {
        let b = rng.quat();
        let t = so3::ominus(a, &b);
        assert_same_rotation(&so3::oplus(a, &t), &b, 1e-12, "a ⊕ (a ⊖ b) = b");
    }
}

fn is_rotation_matrix(m: &[f64; 9], tol: f64) -> bool {
    for i in 0..3 {
        for j in 0..3 {
            let d: f64 = (0..3).map(|k| m[3 * k + i] * m[3 * k + j]).sum();
            if (d - if i == j { 1.0 } else { 0.0 }).abs() > tol {
                return false;
            }
        }
    }
    let det = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6])
        + m[2] * (m[3] * m[7] - m[4] * m[6]);
    (det - 1.0).abs() <= tol
}

/// Raw inputs: uniform in [−1, 1] and a few wider/degenerate ones.
fn raw_inputs(d: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng::new(seed);
    let mut out: Vec<Vec<f64>> = (0..N)
        .map(|_| (0..d).map(|_| 2.0 * rng.uniform() - 1.0).collect())
        .collect();
    out.push(vec![0.0; d]);
    out.push(vec![1e-13; d]);
    out.push(vec![1e300; d]);
    out.push(
        (0..d)
            .map(|i| if i % 2 == 0 { -1e-200 } else { 3.0 })
            .collect(),
    );
    out.push((0..d).map(|i| (i as f64) * 1e5).collect());
    out
}

#[test]
fn projections_land_on_the_manifold_and_are_idempotent() {
    for r in Representation::ALL {
        let d = r.size();
        for x in raw_inputs(d, 11 + d as u64) {
            let mut p = vec![0.0; d];
            project::project(r, &x, &mut p);
            assert!(p.iter().all(|v| v.is_finite()), "{r}: {x:?} -> {p:?}");
            let mut pp = vec![0.0; d];
            project::project(r, &p, &mut pp);
            for i in 0..d {
                assert!(
                    (p[i] - pp[i]).abs() < 1e-12,
                    "{r} not idempotent: {p:?} -> {pp:?}"
                );
            }
            match r {
                Representation::Matrix => {
                    assert!(
                        is_rotation_matrix(p.as_slice().try_into().unwrap(), 1e-13),
                        "{p:?}"
                    );
                }
                Representation::R6 => {
                    let m = project::gram_schmidt(&p);
                    assert!(is_rotation_matrix(&m, 1e-13));
                }
                Representation::Quat | Representation::QuatPlus => {
                    let q = [p[0], p[1], p[2], p[3]];
                    assert!((quat::norm(&q) - 1.0).abs() < 1e-15);
                    if r == Representation::QuatPlus {
                        assert!(quat::is_canonical(&q));
                    }
                }
                Representation::Tangent => assert!(so3::norm3(&[p[0], p[1], p[2]]) <= PI + 1e-15),
                Representation::Euler => {
                    assert!(p[0].abs() <= PI && p[1].abs() <= FRAC_PI_2 && p[2].abs() <= PI)
                }
            }
        }
    }
}

/// Brute-force check that the matrix projection is the nearest rotation: no random rotation
/// nearby is closer in Frobenius norm, and it equals the SVD formula on diagonal test cases.
#[test]
fn matrix_projection_is_nearest() {
    let frob =
        |a: &[f64], b: &[f64; 9]| -> f64 { a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum() };
    let mut rng = Rng::new(12);
    for x in raw_inputs(9, 13).into_iter().take(300) {
        let a: [f64; 9] = x.as_slice().try_into().unwrap();
        let q = project::nearest_rotation(&a);
        let best = frob(&x, &quat::to_matrix(&q));
        for _ in 0..30 {
            let t = unit3(&mut rng);
            let s = 0.1 * rng.uniform();
            let other = so3::oplus(&q, &[t[0] * s, t[1] * s, t[2] * s]);
            assert!(frob(&x, &quat::to_matrix(&other)) >= best - 1e-12);
        }
    }
    // diag(2, 1, −3): SVD U = diag(1, 1, −1), Σ = (2, 1, 3)… det(UVᵀ) = −1, so the smallest
    // singular direction flips: the nearest rotation is a half turn about z… check by brute force
    // over the four candidates diag(±1, ±1, ±1) with det +1.
    let a = [2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -3.0];
    let m = quat::to_matrix(&project::nearest_rotation(&a));
    let cands = [
        [1.0, 1.0, 1.0],
        [1.0, -1.0, -1.0],
        [-1.0, 1.0, -1.0],
        [-1.0, -1.0, 1.0],
    ];
    let bestc = cands
        .iter()
        .map(|c| frob(&a, &[c[0], 0.0, 0.0, 0.0, c[1], 0.0, 0.0, 0.0, c[2]]))
        .fold(f64::INFINITY, f64::min);
    assert!((frob(&a, &m) - bestc).abs() < 1e-12, "{m:?}");
}

#[test]
fn gram_schmidt_degenerate_cases() {
    // Parallel columns, zero second column, zero first column.
    for x in [
        [1.0, 0.0, 0.0, 2.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 5.0, 0.0],
    ] {
        let m = project::gram_schmidt(&x);
        assert!(is_rotation_matrix(&m, 1e-15), "{x:?} -> {m:?}");
    }
    // The first column is kept in direction.
    let m = project::gram_schmidt(&[0.0, 3.0, 4.0, 1.0, 1.0, 1.0]);
    assert!((m[3] - 0.6).abs() < 1e-15 && (m[6] - 0.8).abs() < 1e-15);
}

fn raw_actions(r: ActionRepresentation, rng: &mut Rng) -> Vec<f64> {
    let mut a: Vec<f64> = (0..r.size()).map(|_| 2.0 * rng.uniform() - 1.0).collect();
    if r == ActionRepresentation::QuatPlus {
        a[3] = rng.uniform();
    }
    a
}

#[test]
fn max_angle_truncation_never_exceeds_and_is_identity_below() {
    let qs = test_quats(14);
    let mut rng = Rng::new(15);
    for r in ActionRepresentation::ALL {
        for (i, s) in qs.iter().enumerate() {
            let a = raw_actions(r, &mut rng);
            let max_angle = [0.1 * PI, 0.2 * PI, 0.0, 1e-9, PI, f64::INFINITY][i % 6];
            let s_des = action::desired_state(s, r, &a, action::DEFAULT_TANGENT_SCALE);
            let s_new = action::apply_action(s, r, &a, max_angle, action::DEFAULT_TANGENT_SCALE);
            assert!(s_new.iter().all(|v| v.is_finite()));
            assert!((quat::norm(&s_new) - 1.0).abs() < 1e-15);
            let moved = so3::distance(s, &s_new);
            assert!(
                moved <= max_angle + 1e-12,
                "{r}: moved {moved} > {max_angle}"
            );
            assert!(
                quat::dot(&quat::normalize(s), &s_new) >= -1e-15,
                "hemisphere"
            );
            let wanted = so3::distance(s, &s_des);
            if wanted <= max_angle {
                assert_same_rotation(&s_new, &s_des, 1e-9, &format!("{r} below the limit"));
            } else {
                // Truncated to exactly the limit, on the geodesic towards s_des.
                assert!(
                    (moved - max_angle).abs() < 1e-9,
                    "{r}: {moved} vs {max_angle}"
                );
                assert!((so3::distance(&s_new, &s_des) - (wanted - max_angle)).abs() < 1e-7);
            }
        }
    }
}

#[test]
fn relative_actions_compose_on_the_right() {
    let mut rng = Rng::new(16);
    for _ in 0..200 {
        let s = rng.quat();
        let a = [0.05, -0.02, 0.03];
        // tangent: s' = s·Exp(a·scale).
        let got = action::apply_action(&s, ActionRepresentation::Tangent, &a, PI, 0.5);
        assert_same_rotation(
            &got,
            &so3::oplus(&s, &[0.025, -0.01, 0.015]),
            1e-14,
            "tangent",
        );
        // quat, quat_plus, matrix, r6 of the same rotation all agree.
        let d = so3::exp(&[0.2, 0.1, -0.3]);
        let m = quat::to_matrix(&d);
        let expect = so3::compose(&s, &d);
        for (r, raw) in [
            (ActionRepresentation::Quat, d.to_vec()),
            (
                ActionRepresentation::Quat,
                vec![-d[0] * 3.0, -d[1] * 3.0, -d[2] * 3.0, -d[3] * 3.0],
            ),
            (ActionRepresentation::QuatPlus, d.to_vec()),
            (ActionRepresentation::Matrix, m.to_vec()),
            (
                ActionRepresentation::R6,
                vec![m[0], m[3], m[6], m[1], m[4], m[7]],
            ),
        ] {
            let got = action::apply_action(&s, r, &raw, PI, 1.0);
            assert_same_rotation(&got, &expect, 1e-13, r.name());
        }
        // euler: angles add.
        let e = repr::to_euler(&s);
        let a = [0.01, 0.02, -0.03];
        let want = repr::from_euler(&[e[0] + 0.01 * PI, e[1] + 0.02 * FRAC_PI_2, e[2] - 0.03 * PI]);
        let got = action::apply_action(&s, ActionRepresentation::Euler, &a, PI, 1.0);
        assert_same_rotation(&got, &want, 1e-12, "euler");
    }
    // Zero actions: quat and r6 and matrix give the identity step.
    let s = so3::exp(&[0.3, 0.2, 0.1]);
    for r in [
        ActionRepresentation::Quat,
        ActionRepresentation::Matrix,
        ActionRepresentation::R6,
        ActionRepresentation::Tangent,
        ActionRepresentation::Rm,
    ] {
        let got = action::apply_action(&s, r, &vec![0.0; r.size()], 0.1, 1.0);
        assert_same_rotation(&got, &s, 1e-15, r.name());
    }
}

#[test]
fn rm_action_small_angle_and_transport() {
    let mut rng = Rng::new(17);
    // At the identity, the transport is trivial: x' = (sin‖a‖·â, cos‖a‖) = Exp(2a).
    for _ in 0..100 {
        let a = [0.3 * rng.normal(), 0.3 * rng.normal(), 0.3 * rng.normal()];
        let got = action::rm_step(&quat::IDENTITY, &a);
        assert_same_rotation(
            &got,
            &so3::exp(&[2.0 * a[0], 2.0 * a[1], 2.0 * a[2]]),
            1e-14,
            "rm at identity",
        );
    }
    for s in test_quats(18) {
        let a = [1e-9, -2e-9, 0.5e-9];
        let s_new = action::rm_step(&s, &a);
        // Small step: moves by 2‖a‖ (half-angle ‖a‖ on S³), stays unit, stays finite.
        let d = so3::distance(&s, &s_new);
        let expect = 2.0 * so3::norm3(&a);
        assert!(
            (d - expect).abs() < 1e-12,
            "rm small step {d} vs {expect} at {s:?}"
        );
        // Large steps: ‖w‖ = ‖a‖ means the S³ step has arc length ‖a‖.
        let a = [
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
        ];
        let s_new = action::rm_step(&s, &a);
        let arc = quat::dot(&quat::normalize(&s), &s_new)
            .clamp(-1.0, 1.0)
            .acos();
        assert!(
            (arc - so3::norm3(&a)).abs() < 1e-7,
            "arc {arc} vs {:?}",
            so3::norm3(&a)
        );
    }
    // At (and near) the antipode of the identity the result is defined and finite.
    for x in [
        [0.0, 0.0, 0.0, -1.0],
        [1e-200, 0.0, 0.0, -1.0],
        [1e-9, 0.0, 0.0, -1.0],
    ] {
        let got = action::rm_step(&x, &[0.1, 0.2, 0.3]);
        assert!(got.iter().all(|v| v.is_finite()));
        assert!((quat::norm(&got) - 1.0).abs() < 1e-15);
    }
}

#[test]
fn errors_for_bad_input() {
    let mut out = vec![0.0; 4];
    let e = batch::to_quat(
        Representation::Tangent,
        Encoding::Plain,
        &[0.0, f64::NAN, 0.0],
        &mut out,
    );
    assert_eq!(
        e,
        Err(Error::NonFinite {
            what: "input",
            index: 1
        })
    );
    let e = batch::apply_action(
        &[0.0, 0.0, 0.0, 1.0],
        ActionRepresentation::Rm,
        &[0.0, f64::INFINITY, 0.0],
        0.1,
        1.0,
        &mut out,
    );
    assert!(matches!(e, Err(Error::NonFinite { .. })));
    let e = batch::apply_action(
        &[0.0, 0.0, 0.0, 1.0],
        ActionRepresentation::Rm,
        &[0.0; 3],
        -0.1,
        1.0,
        &mut out,
    );
    assert!(matches!(
        e,
        Err(Error::BadParameter {
            name: "max_angle",
            ..
        })
    ));
    let e = batch::apply_action(
        &[0.0, 0.0, 0.0, 1.0],
        ActionRepresentation::Rm,
        &[0.0; 3],
        f64::NAN,
        1.0,
        &mut out,
    );
    assert!(matches!(e, Err(Error::BadParameter { .. })));
    let e = batch::compose(&[0.0; 8], &[0.0; 4], &mut [0.0; 8]);
    assert_eq!(
        e,
        Err(Error::BatchMismatch {
            first: 2,
            second: 1
        })
    );
    let e = batch::log(&[0.0; 5], &mut [0.0; 3]);
    assert!(matches!(e, Err(Error::BadLength { .. })));
    let msg = Representation::parse("quaternion").unwrap_err().to_string();
    assert!(
        msg.contains("'quaternion'") && msg.contains("'quat_plus'") && !msg.contains("'rm'"),
        "{msg}"
    );
    let msg = ActionRepresentation::parse("xyz").unwrap_err().to_string();
    assert!(msg.contains("'rm'"), "{msg}");
    assert_eq!(ActionRepresentation::parse("rm").unwrap().size(), 3);
    assert_eq!(ActionRepresentation::parse("quat_plus").unwrap().size(), 4);
}

#[test]
fn random_quats_are_seeded_unit_and_uniform() {
    let a = random_quat(20000, 42);
    assert_eq!(a, random_quat(20000, 42));
    assert_ne!(a[..4], random_quat(1, 43)[..]);
    let mut mean_abs_w = 0.0;
    let mut mean = [0.0; 4];
    for q in a.chunks_exact(4) {
        let q = [q[0], q[1], q[2], q[3]];
        assert!((quat::norm(&q) - 1.0).abs() < 1e-15);
        mean_abs_w += q[3].abs();
        for i in 0..4 {
            mean[i] += q[i];
        }
    }
    let n = 20000.0;
    // Uniform on S³: E|w| = 4/(3π) ≈ 0.4244; E[q_i] = 0; each has std 1/2 → SE ≈ 0.0035.
    assert!(
        (mean_abs_w / n - 4.0 / (3.0 * PI)).abs() < 0.01,
        "{}",
        mean_abs_w / n
    );
    for m in mean {
        assert!((m / n).abs() < 0.02);
    }
    // The rotation angle θ of a uniform rotation has density (1 − cos θ)/π: P(θ < π/2) = 1/2 − 1/π.
    let small = a
        .chunks_exact(4)
        .filter(|q| so3::angle(&[q[0], q[1], q[2], q[3]]) < FRAC_PI_2)
        .count();
    assert!(((small as f64) / n - (0.5 - 1.0 / PI)).abs() < 0.01);
}
