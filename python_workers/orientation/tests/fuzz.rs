//! A seeded fuzz run of every batch function of the orientation core: inputs of any finite value
//! (random bit patterns, 1e-300 … 1e300, zeros, signed zeros, subnormals, exact edge values) must
//! give a finite output or an `Error` — never a panic, a hang or a silent NaN (SPEC §2). Runs a few
//! seconds in `make test`; `LIERL_FUZZ_ITEMS` sets a longer run.

use lierl_orientation::action::ActionRepresentation;
use lierl_orientation::batch;
use lierl_orientation::random::Rng;
use lierl_orientation::repr::{Encoding, Representation};

fn items() -> usize {
    std::env::var("LIERL_FUZZ_ITEMS").ok().and_then(|v| v.parse().ok()).unwrap_or(200_000)
}

/// A finite f64 drawn to hit the edges: raw bit patterns, powers of ten across the whole range,
/// tiny and subnormal numbers, zeros of both signs, ±1, π and their neighbours.
fn value(rng: &mut Rng) -> f64 {
    let r = rng.next_u64();
    let sign = if r & 1 == 0 { 1.0 } else { -1.0 };
    let v = match (r >> 1) % 8 {
        0 => f64::from_bits(rng.next_u64()),
        1 => 10f64.powi(((rng.next_u64() % 617) as i32) - 308),
        2 => f64::from_bits(rng.next_u64() % (1 << 52)), // subnormal
        3 => 0.0,
        4 => [1.0, std::f64::consts::PI, std::f64::consts::FRAC_PI_2, 1e-12, 1e-6][(rng.next_u64() % 5) as usize],
        5 => f64::from_bits(std::f64::consts::PI.to_bits() + (rng.next_u64() % 5)) ,
        _ => rng.normal(),
    };
    let v = sign * v;
    if v.is_finite() { v } else { sign * 1.5 } // the bit patterns include inf and NaN: finite input only
}

fn fill(rng: &mut Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| value(rng)).collect()
}

/// Run `call` (which writes `out`), then: an error, or every output finite.
macro_rules! check {
    ($what:expr, $input:expr, $out:expr, $call:expr) => {{
        let result: Result<(), lierl_orientation::Error> = $call;
        if result.is_ok() {
            assert!($out.iter().all(|v: &f64| v.is_finite()), "{}: {:?} gave {:?}", $what, $input, $out);
        }
    }};
}

#[test]
fn every_batch_function_gives_finite_output_or_an_error_on_any_finite_input() {
    let mut rng = Rng::new(0x5eed);
    let reprs = Representation::ALL;
    let actions = ActionRepresentation::ALL;
    for k in 0..items() {
        let repr = reprs[k % reprs.len()];
        let d = repr.size();
        let enc = if k % 2 == 0 { Encoding::Plain } else { Encoding::Observation };
        let x = fill(&mut rng, d);
        let q = fill(&mut rng, 4);
        let p = fill(&mut rng, 4);
        let t = fill(&mut rng, 3);
        let mut o4 = [0.0; 4];
        let mut o3 = [0.0; 3];
        let mut o1 = [0.0; 1];
        let mut od = vec![0.0; d];
        // Valid matrices only for to_quat("matrix"): raw matrices go through project.
        if repr != Representation::Matrix {
            check!("to_quat", &x, o4, batch::to_quat(repr, enc, &x, &mut o4));
        }
        check!("from_quat", &q, od, batch::from_quat(repr, enc, &q, &mut od));
        check!("project", &x, od, batch::project(repr, &x, &mut od));
        check!("exp", &t, o4, batch::exp(&t, &mut o4));
        check!("log", &q, o3, batch::log(&q, &mut o3));
        check!("inverse", &q, o4, batch::inverse(&q, &mut o4));
        let qp: Vec<f64> = q.iter().chain(&p).copied().collect();
        check!("compose", &qp, o4, batch::compose(&q, &p, &mut o4));
        check!("ominus", &qp, o3, batch::ominus(&q, &p, &mut o3));
        check!("distance", &qp, o1, batch::distance(&q, &p, &mut o1));
        assert!(o1[0] >= 0.0 && o1[0] <= std::f64::consts::PI + 1e-12, "distance {qp:?} = {}", o1[0]);
        check!("oplus", &q, o4, batch::oplus(&q, &t, &mut o4));
        let action = actions[k % actions.len()];
        let a = fill(&mut rng, action.size());
        let max_angle = [0.1 * std::f64::consts::PI, std::f64::consts::PI, 1e-300, 0.0][k % 4];
        check!("apply_action", &a, o4, batch::apply_action(&q, action, &a, max_angle, 1.8, &mut o4));
    }
}
