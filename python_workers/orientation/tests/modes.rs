//! The authors' action modes and quaternion sign conventions (`action::Dynamics`): every mode of
//! every action against the authors' max-angle test (a saturating action turns by exactly the step
//! limit, Euler in `rel_scale` by at most it; random actions never by more), `rel` with the
//! continuous sign bit for bit the study's `apply_action`, and where the sign flips.

use lierl_orientation::action::{
    self, euler_rel_scale_factor, pow_sign_preserving, ActionMode, ActionRepresentation as A, Dynamics, QuatSign,
};
use lierl_orientation::quat::{self, Quat, IDENTITY};
use lierl_orientation::random::Rng;
use lierl_orientation::so3;
use std::f64::consts::PI;

/// The authors' saturating actions (so3_primer `tests/unit/test_max_angle.py`), and RM's. Their
/// matrix action is a reflection (a permutation of det −1), whose nearest rotation is not unique (any
/// SVD's answer is right): here the half turn about x their SVD makes of it, as their other saturating
/// actions are half turns.
fn saturating(repr: A) -> Vec<f64> {
    match repr {
        A::Euler | A::Tangent | A::Rm => vec![1.0, 1.0, 1.0],
        A::Quat | A::QuatPlus => vec![1.0, 0.0, 0.0, 0.0],
        A::Matrix => vec![1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0],
        A::R6 => vec![0.0, 1.0, 0.0, 1.0, 0.0, 0.0],
    }
}

fn random_action(repr: A, rng: &mut Rng) -> Vec<f64> {
    (0..repr.size())
        .map(|i| {
            let u = rng.uniform();
            if repr == A::QuatPlus && i == 3 { u } else { 2.0 * u - 1.0 }
        })
        .collect()
}

fn dynamics(step_len: f64, mode: ActionMode, quat_sign: QuatSign) -> Dynamics {
    Dynamics { max_angle: step_len * PI, tangent_scale: action::DEFAULT_TANGENT_SCALE, mode, quat_sign }
}

#[test]
fn every_mode_of_every_action_keeps_the_authors_step_limit() {
    let mut rng = Rng::new(11);
    for step_len in [0.05, 0.1, 0.2] {
        for mode in ActionMode::ALL {
            for sign in QuatSign::ALL {
                let d = dynamics(step_len, mode, sign);
                d.check().unwrap();
                for repr in A::ALL {
                    let moved = so3::distance(&IDENTITY, &d.step(&IDENTITY, repr, &saturating(repr)));
                    let ctx = format!("{repr} in {} ({}), step_len {step_len}", mode.name(), sign.name());
                    if mode == ActionMode::RelScale && repr == A::Euler {
                        assert!(moved <= step_len * PI + 1e-9, "{ctx}: {moved} > the limit");
                        assert!(moved > 0.5 * step_len * PI, "{ctx}: {moved}, the factor scales too much");
                    } else {
                        assert!((moved - step_len * PI).abs() < 1e-9, "{ctx}: {moved} is not exactly the limit");
                    }
                    for _ in 0..100 {
                        let s = rng.quat();
                        let a = random_action(repr, &mut rng);
                        let next = d.step(&s, repr, &a);
                        assert!(so3::distance(&s, &next) <= step_len * PI + 1e-9, "{ctx}: a random action");
                        assert!((quat::norm(&next) - 1.0).abs() < 1e-12);
                    }
                }
            }
        }
    }
}

#[test]
fn rel_with_the_continuous_sign_is_the_study_dynamics_bit_for_bit() {
    let mut rng = Rng::new(12);
    let d = Dynamics::study(0.1 * PI, action::DEFAULT_TANGENT_SCALE);
    for repr in A::ALL {
        for _ in 0..500 {
            let s = rng.quat();
            let a = random_action(repr, &mut rng);
            let expected = action::apply_action(&s, repr, &a, 0.1 * PI, action::DEFAULT_TANGENT_SCALE);
            assert_eq!(d.step(&s, repr, &a).map(f64::to_bits), expected.map(f64::to_bits), "{repr}");
        }
    }
}

#[test]
fn rel_scale_tangent_is_rel_at_the_limit_per_component() {
    // The box-bound study's tangent jobs (rel, tangent_scale = 0.1π) have the dynamics of rel_scale:
    // lierl writes them as one job (the grid's canonical form), so they must step alike.
    let mut rng = Rng::new(13);
    let scaled = dynamics(0.1, ActionMode::RelScale, QuatSign::Continuous);
    let rel = Dynamics::study(0.1 * PI, 0.1 * PI);
    for _ in 0..500 {
        let s = rng.quat();
        let a = random_action(A::Tangent, &mut rng);
        assert_eq!(scaled.step(&s, A::Tangent, &a).map(f64::to_bits), rel.step(&s, A::Tangent, &a).map(f64::to_bits));
    }
}

#[test]
fn rel_scale_raises_the_relative_rotation_to_the_step_len() {
    // quat in rel_scale: ΔR^0.1, so a 0.5π relative rotation becomes 0.05π, inside the limit.
    let d = dynamics(0.1, ActionMode::RelScale, QuatSign::Continuous);
    let half_turn_x = so3::exp(&[0.5 * PI, 0.0, 0.0]);
    let next = d.step(&IDENTITY, A::Quat, &half_turn_x);
    let tau = so3::log(&next);
    assert!((tau[0] - 0.05 * PI).abs() < 1e-12 && tau[1].abs() < 1e-12 && tau[2].abs() < 1e-12, "{tau:?}");
    // Euler's factor is the authors' table, and proportional elsewhere.
    assert_eq!(euler_rel_scale_factor(0.1), 0.0488);
    assert_eq!(euler_rel_scale_factor(0.2), 0.0976);
    assert!((euler_rel_scale_factor(0.15) - 0.0732).abs() < 1e-15);
}

#[test]
fn abs_takes_the_action_as_the_target() {
    // With no limit, abs reaches the mapped action whatever the state.
    let d = Dynamics { max_angle: f64::INFINITY, ..dynamics(0.1, ActionMode::Abs, QuatSign::Continuous) };
    let mut rng = Rng::new(14);
    let target = rng.quat();
    for _ in 0..50 {
        let s = rng.quat();
        let next = d.step(&s, A::Quat, &target);
        assert!(so3::distance(&next, &target) < 1e-9);
        let tangent = so3::log(&target).map(|x| x / PI);
        assert!(so3::distance(&d.step(&s, A::Tangent, &tangent), &target) < 1e-9);
    }
}

#[test]
fn the_sign_flips_only_under_the_authors_convention_and_where_they_predict() {
    let mut rng = Rng::new(15);
    for mode in [ActionMode::Rel, ActionMode::RelScale] {
        let authors = dynamics(0.1, mode, QuatSign::SignPreserving);
        let ours = dynamics(0.1, mode, QuatSign::Continuous);
        let (mut flips, mut steps) = (0, 0);
        for _ in 0..2000 {
            let s = rng.quat();
            let mut a = random_action(A::Quat, &mut rng);
            if rng.uniform() < 0.5 {
                a[3] = -a[3].abs();
            }
            let theirs = authors.step(&s, A::Quat, &a);
            let mine = ours.step(&s, A::Quat, &a);
            // Same rotation either way; only the sign differs.
            assert!(so3::distance(&theirs, &mine) < 1e-9);
            assert!(quat::dot(&s, &mine) >= 0.0, "continuous: s' in s's hemisphere");
            let flipped = quat::dot(&s, &theirs) < 0.0;
            // The authors' rule: the state flips exactly when the relative rotation has w < 0.
            let delta_w = quat::normalize(&[a[0], a[1], a[2], a[3]])[3];
            if delta_w.abs() > 1e-6 {
                assert_eq!(flipped, delta_w < 0.0, "{a:?}");
            }
            flips += usize::from(flipped);
            steps += 1;
        }
        assert!(flips > steps / 4, "{flips} of {steps}: half the actions have w < 0");
    }
    // A power keeps the sign: q^1 = q, (−q)^t = −(q^t).
    let q: Quat = quat::normalize(&[0.3, -0.2, 0.5, -0.7]);
    let p = pow_sign_preserving(&q, 1.0);
    assert!(p.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-12), "{p:?}");
    let neg = pow_sign_preserving(&q.map(|x| -x), 0.3);
    let pos = pow_sign_preserving(&q, 0.3);
    assert!(neg.iter().zip(&pos).all(|(a, b)| (a + b).abs() < 1e-12));
}

#[test]
fn names_parse_and_rel_scale_needs_a_finite_limit() {
    for m in ActionMode::ALL {
        assert_eq!(ActionMode::parse(m.name()).unwrap(), m);
    }
    for s in QuatSign::ALL {
        assert_eq!(QuatSign::parse(s.name()).unwrap(), s);
    }
    let err = ActionMode::parse("relative").unwrap_err().to_string();
    assert_eq!(err, "unknown action mode 'relative'; valid names are 'rel', 'rel_scale', 'abs'");
    let d = Dynamics { max_angle: f64::INFINITY, ..dynamics(0.1, ActionMode::RelScale, QuatSign::Continuous) };
    assert!(d.check().unwrap_err().to_string().contains("finite in the rel_scale mode"));
}
