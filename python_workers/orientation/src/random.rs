//! Seeded uniform random rotations: a xoshiro256++ generator seeded through SplitMix64, standard
//! normals by Box–Muller, and unit quaternions as normalised 4-D Gaussians (uniform on S³, hence
//! Haar-uniform on SO(3)). Same seed, same numbers, on every platform.

use crate::quat::{self, Quat};

/// xoshiro256++ (Blackman & Vigna): small, fast, and good enough for sampling initial states.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
    /// The second Box–Muller normal, kept for the next call.
    spare: Option<f64>,
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        let s = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        // SplitMix64 outputs are never all zero for four consecutive draws; xoshiro needs that.
        Rng { s, spare: None }
    }

    /// The generator's whole state: the four xoshiro words and the spare Box–Muller normal.
    /// [`Rng::from_state`] of it continues the stream exactly (checkpoints).
    pub fn state(&self) -> ([u64; 4], Option<f64>) {
        (self.s, self.spare)
    }

    /// A generator continuing from a [`Rng::state`]; None for the all-zero words, which
    /// xoshiro never reaches (it would output zeros forever).
    pub fn from_state(s: [u64; 4], spare: Option<f64>) -> Option<Self> {
        if s == [0; 4] {
            return None;
        }
        Some(Rng { s, spare })
    }

    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal (Box–Muller; u1 ∈ (0, 1] so the logarithm is finite).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }

    /// A uniformly distributed unit quaternion (sign as drawn).
    pub fn quat(&mut self) -> Quat {
        loop {
            let g = [self.normal(), self.normal(), self.normal(), self.normal()];
            // A norm this small has probability ~1e-48; redraw rather than bias towards identity.
            if quat::norm(&g) > 1e-12 {
                return quat::normalize(&g);
            }
        }
    }
}

/// `n` uniform random unit quaternions (x, y, z, w) from `seed`, flat (length 4n).
pub fn random_quat(n: usize, seed: u64) -> Vec<f64> {
    try_random_quat(n, seed).expect("n random quaternions fit in memory")
}

/// [`random_quat`], or `Error::TooLarge` where 4·n values cannot be allocated.
pub fn try_random_quat(n: usize, seed: u64) -> Result<Vec<f64>, crate::Error> {
    let too_large = || crate::Error::TooLarge { what: "random quaternions", n };
    let len = n.checked_mul(4).filter(|len| len.checked_mul(8).is_some_and(|b| b <= isize::MAX as usize)).ok_or_else(too_large)?;
    let mut out = Vec::new();
    out.try_reserve_exact(len).map_err(|_| too_large())?;
    let mut rng = Rng::new(seed);
    for _ in 0..n {
        out.extend_from_slice(&rng.quat());
    }
    Ok(out)
}
