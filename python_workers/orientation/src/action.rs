//! The action maps of SPEC §2: a raw network action in one of seven action representations and
//! the current state quaternion s give the desired state s_des = s·ΔR (Euler: angles added; RM:
//! a step on S³ from s), and the max-angle geodesic truncation then gives the new state
//! s' = s·Exp(min(1, max_angle/‖Log δ‖)·Log δ) with δ = s⁻¹·s_des.
//!
//! That is the authors' `rel` mode with lierl's continuous quaternion sign, the study's dynamics
//! ([`apply_action`]). [`Dynamics`] adds the authors' other action modes (`rel_scale`, `abs`:
//! [`ActionMode`]) and their sign-preserving composition of the state quaternion ([`QuatSign`]);
//! with `rel` and `continuous` it computes exactly [`apply_action`].

use crate::error::Error;
use crate::project;
use crate::quat::{self, Quat};
use crate::repr::{self, Representation};
use crate::so3;
use std::fmt;
use std::str::FromStr;

/// An action representation: the six state representations plus the Riemannian-manifold action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ActionRepresentation {
    Tangent,
    Matrix,
    R6,
    Quat,
    QuatPlus,
    Euler,
    /// Alhousani et al. 2023: a tangent vector at the identity of S³, parallel-transported to s and
    /// mapped by the sphere exponential at s.
    Rm,
}

/// The config names: the state representations' and "rm".
pub const ACTION_REPRESENTATION_NAMES: &[&str] = &[
    "tangent",
    "matrix",
    "r6",
    "quat",
    "quat_plus",
    "euler",
    "rm",
];

/// The Euler action adds a ⊙ (π, π/2, π) to the current angles (the observation scale, inverted).
pub const EULER_ACTION_SCALE: [f64; 3] = repr::EULER_OBS_SCALE;

/// Default scale of the tangent action, ΔR = Exp(a·π/√3): the authors' "rel" (‖a·scale‖ ≤ π for
/// a ∈ [−1, 1]³).
pub const DEFAULT_TANGENT_SCALE: f64 = std::f64::consts::PI / 1.732_050_807_568_877_2;

impl ActionRepresentation {
    /// Whether the action's numbers are angles (tangent, euler, rm): read only up to
    /// `error::MAX_ANGLE_VALUE`.
    pub fn is_angles(self) -> bool {
        matches!(self, ActionRepresentation::Tangent | ActionRepresentation::Euler | ActionRepresentation::Rm)
    }

    pub const ALL: [ActionRepresentation; 7] = [
        ActionRepresentation::Tangent,
        ActionRepresentation::Matrix,
        ActionRepresentation::R6,
        ActionRepresentation::Quat,
        ActionRepresentation::QuatPlus,
        ActionRepresentation::Euler,
        ActionRepresentation::Rm,
    ];

    /// The state representation of the same name (None for `rm`).
    pub fn state_representation(self) -> Option<Representation> {
        Some(match self {
            ActionRepresentation::Tangent => Representation::Tangent,
            ActionRepresentation::Matrix => Representation::Matrix,
            ActionRepresentation::R6 => Representation::R6,
            ActionRepresentation::Quat => Representation::Quat,
            ActionRepresentation::QuatPlus => Representation::QuatPlus,
            ActionRepresentation::Euler => Representation::Euler,
            ActionRepresentation::Rm => return None,
        })
    }

    /// The order of the paper's figures and time table: the states' [`Representation::PAPER_ORDER`]
    /// with RM last.
    pub const PAPER_ORDER: [ActionRepresentation; 7] = [
        ActionRepresentation::Tangent,
        ActionRepresentation::Matrix,
        ActionRepresentation::R6,
        ActionRepresentation::QuatPlus,
        ActionRepresentation::Quat,
        ActionRepresentation::Euler,
        ActionRepresentation::Rm,
    ];

    /// The paper's symbol in plain text, for figure labels.
    pub fn symbol(self) -> &'static str {
        self.state_representation().map_or("RM", Representation::symbol)
    }

    /// The paper's symbol in LaTeX (its time table's header).
    pub fn latex(self) -> &'static str {
        self.state_representation().map_or("RM", Representation::latex)
    }

    /// The config name.
    pub const fn name(self) -> &'static str {
        match self {
            ActionRepresentation::Tangent => Representation::Tangent.name(),
            ActionRepresentation::Matrix => Representation::Matrix.name(),
            ActionRepresentation::R6 => Representation::R6.name(),
            ActionRepresentation::Quat => Representation::Quat.name(),
            ActionRepresentation::QuatPlus => Representation::QuatPlus.name(),
            ActionRepresentation::Euler => Representation::Euler.name(),
            ActionRepresentation::Rm => "rm",
        }
    }

    /// Number of raw action values (the actor's output size).
    pub fn size(self) -> usize {
        match self.state_representation() {
            Some(r) => r.size(),
            None => 3,
        }
    }

    pub fn parse(name: &str) -> Result<Self, Error> {
        if name == "rm" {
            return Ok(ActionRepresentation::Rm);
        }
        let r = Representation::parse(name).map_err(|_| Error::UnknownRepresentation {
            name: name.to_string(),
            valid: ACTION_REPRESENTATION_NAMES,
        })?;
        Ok(match r {
            Representation::Tangent => ActionRepresentation::Tangent,
            Representation::Matrix => ActionRepresentation::Matrix,
            Representation::R6 => ActionRepresentation::R6,
            Representation::Quat => ActionRepresentation::Quat,
            Representation::QuatPlus => ActionRepresentation::QuatPlus,
            Representation::Euler => ActionRepresentation::Euler,
        })
    }
}

impl FromStr for ActionRepresentation {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        ActionRepresentation::parse(s)
    }
}

impl fmt::Display for ActionRepresentation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

/// How an action's numbers become the desired state: the authors' control modes (SPEC §2), a mode of
/// the environment for every action type. `step_len` below is max_angle/π (0.1 at the paper's 0.1π).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ActionMode {
    /// A relative rotation, s_des = s·ΔR (Euler: angles added; RM: a step on S³ from s): the
    /// study's, and the table of SPEC §2; tangent's scale is `tangent_scale`.
    #[default]
    Rel,
    /// Relative, scaled towards the step limit: tangent ΔR = Exp(a·max_angle); quat, quat_plus,
    /// matrix, r6 the mapped ΔR raised to the power step_len (geodesically, sign-preserving); Euler's
    /// increment a·(π, π/2, π) times the authors' empirical factor ([`euler_rel_scale_factor`]); RM
    /// (lierl's choice, the authors' env has no RM) the tangent vector a·max_angle/2, so that a
    /// saturated component turns by exactly max_angle, as tangent's does.
    RelScale,
    /// The mapped action is the target orientation itself: tangent Exp(a·π), Euler
    /// from_euler(a·(π, π/2, π)), quat, quat_plus, matrix, r6 their projections; RM (lierl's
    /// choice) the sphere exponential at the identity of (a·π/2, 0).
    Abs,
}

/// The config names of [`ActionMode`], in its order.
pub const ACTION_MODE_NAMES: &[&str] = &["rel", "rel_scale", "abs"];

impl ActionMode {
    pub const ALL: [ActionMode; 3] = [ActionMode::Rel, ActionMode::RelScale, ActionMode::Abs];

    pub const fn name(self) -> &'static str {
        match self {
            ActionMode::Rel => "rel",
            ActionMode::RelScale => "rel_scale",
            ActionMode::Abs => "abs",
        }
    }

    pub fn parse(name: &str) -> Result<Self, Error> {
        Self::ALL.into_iter().find(|m| m.name() == name).ok_or_else(|| Error::UnknownName {
            what: "action mode",
            name: name.to_string(),
            valid: ACTION_MODE_NAMES,
        })
    }
}

impl FromStr for ActionMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        ActionMode::parse(s)
    }
}

/// The sign of the state quaternion from step to step (SPEC §2, "Quaternion sign in the dynamics").
/// The rotation is the same either way; only a `quat` observation shows the difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum QuatSign {
    /// lierl's: s' stays in s's hemisphere of S³ (⟨s, s'⟩ ≥ 0), so a quaternion state moves
    /// continuously and the double cover never shows in an episode.
    #[default]
    Continuous,
    /// The authors': s' = s·δ^f with δ = s⁻¹·s_des as the action map's quaternions multiply and a
    /// sign-preserving power ([`pow_sign_preserving`]), so the state flips sign whenever δ has w < 0
    /// (a quat action with w < 0; Euler's conversion; an RM step past a quarter turn of S³).
    SignPreserving,
}

/// The config names of [`QuatSign`], in its order.
pub const QUAT_SIGN_NAMES: &[&str] = &["continuous", "sign_preserving"];

impl QuatSign {
    pub const ALL: [QuatSign; 2] = [QuatSign::Continuous, QuatSign::SignPreserving];

    pub const fn name(self) -> &'static str {
        match self {
            QuatSign::Continuous => "continuous",
            QuatSign::SignPreserving => "sign_preserving",
        }
    }

    pub fn parse(name: &str) -> Result<Self, Error> {
        Self::ALL.into_iter().find(|m| m.name() == name).ok_or_else(|| Error::UnknownName {
            what: "quaternion sign convention",
            name: name.to_string(),
            valid: QUAT_SIGN_NAMES,
        })
    }
}

impl FromStr for QuatSign {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        QuatSign::parse(s)
    }
}

/// The authors' empirical factor on Euler's increment in `rel_scale` (their table for step_len 0.05,
/// 0.1 and 0.2: 0.0244, 0.0488, 0.0976, chosen so that a saturated Euler action stays within the
/// limit); between and beyond those, the same proportion, 0.488·step_len (lierl's extension).
pub fn euler_rel_scale_factor(step_len: f64) -> f64 {
    const TABLE: [(f64, f64); 3] = [(0.05, 0.0244), (0.1, 0.0488), (0.2, 0.0976)];
    TABLE
        .iter()
        .find(|(s, _)| (step_len - s).abs() <= 1e-12)
        .map_or(0.488 * step_len, |&(_, f)| f)
}

/// q^t along the shortest geodesic, keeping q's sign: Exp(t·Log q) for w ≥ 0, −(−q)^t for w < 0
/// (the authors' `jax_rot_pow`). `Log` takes the short way, so (−q)^t is Exp(t·Log q) too.
pub fn pow_sign_preserving(q: &Quat, t: f64) -> Quat {
    let tau = so3::log(q);
    let p = so3::exp(&[tau[0] * t, tau[1] * t, tau[2] * t]);
    if q[3] < 0.0 {
        [-p[0], -p[1], -p[2], -p[3]]
    } else {
        p
    }
}

/// The orientation dynamics of a task: the step limit, tangent's scale in `rel`, the action mode and
/// the quaternion sign convention. `Dynamics::study(max_angle, tangent_scale)` is [`apply_action`]'s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics {
    /// Radians per step at most (≥ 0, +∞ = no limit; finite in `rel_scale`).
    pub max_angle: f64,
    /// The tangent action's per-component scale in `rel` (π/√3 by default).
    pub tangent_scale: f64,
    pub mode: ActionMode,
    pub quat_sign: QuatSign,
}

impl Dynamics {
    /// `rel` with the continuous sign: the study's dynamics.
    pub fn study(max_angle: f64, tangent_scale: f64) -> Dynamics {
        Dynamics { max_angle, tangent_scale, mode: ActionMode::Rel, quat_sign: QuatSign::Continuous }
    }

    /// The authors' step_len: the limit in units of π.
    pub fn step_len(&self) -> f64 {
        self.max_angle / std::f64::consts::PI
    }

    /// Checks every parameter; the error names the bad one.
    pub fn check(&self) -> Result<(), Error> {
        check_parameters(self.max_angle, self.tangent_scale)?;
        if self.mode == ActionMode::RelScale && !self.max_angle.is_finite() {
            return Err(Error::BadParameter {
                name: "max_angle",
                value: self.max_angle,
                requirement: "finite in the rel_scale mode (it scales every action)",
            });
        }
        Ok(())
    }

    /// The rotation of a quat, quat_plus, matrix or r6 action as a quaternion. Its sign matters to
    /// the sign-preserving convention only; there a matrix's is the authors' (scipy's `from_matrix`:
    /// the largest-pivot component positive), as an r6's already is.
    fn mapped(&self, repr: ActionRepresentation, a: &[f64]) -> Quat {
        let q = project::raw_to_quat(repr.state_representation().expect("not rm"), a);
        if repr == ActionRepresentation::Matrix && self.quat_sign == QuatSign::SignPreserving {
            quat::from_matrix(&quat::to_matrix(&q))
        } else {
            q
        }
    }

    /// The desired state before truncation, its quaternion's sign as the action map makes it.
    /// `a.len() == repr.size()`; inputs finite.
    pub fn desired_state(&self, s: &Quat, repr: ActionRepresentation, a: &[f64]) -> Quat {
        use ActionRepresentation as A;
        use std::f64::consts::PI;
        match self.mode {
            ActionMode::Rel if repr == A::Matrix && self.quat_sign == QuatSign::SignPreserving => {
                quat::normalize(&quat::mul(&quat::normalize(s), &self.mapped(repr, a)))
            }
            ActionMode::Rel => desired_state(s, repr, a, self.tangent_scale),
            ActionMode::RelScale => {
                let s = quat::normalize(s);
                let m = self.max_angle;
                let delta = match repr {
                    A::Tangent => so3::exp(&[a[0] * m, a[1] * m, a[2] * m]),
                    A::Euler => {
                        let e = repr::to_euler(&s);
                        let f = euler_rel_scale_factor(self.step_len());
                        return repr::from_euler(&[
                            e[0] + a[0] * EULER_ACTION_SCALE[0] * f,
                            e[1] + a[1] * EULER_ACTION_SCALE[1] * f,
                            e[2] + a[2] * EULER_ACTION_SCALE[2] * f,
                        ]);
                    }
                    A::Rm => return rm_step(&s, &[a[0] * m / 2.0, a[1] * m / 2.0, a[2] * m / 2.0]),
                    other => pow_sign_preserving(&self.mapped(other, a), self.step_len()),
                };
                quat::normalize(&quat::mul(&s, &delta))
            }
            ActionMode::Abs => match repr {
                A::Tangent => so3::exp(&[a[0] * PI, a[1] * PI, a[2] * PI]),
                A::Euler => repr::from_euler(&[
                    a[0] * EULER_ACTION_SCALE[0],
                    a[1] * EULER_ACTION_SCALE[1],
                    a[2] * EULER_ACTION_SCALE[2],
                ]),
                A::Rm => rm_step(&quat::IDENTITY, &[a[0] * PI / 2.0, a[1] * PI / 2.0, a[2] * PI / 2.0]),
                other => self.mapped(other, a),
            },
        }
    }

    /// One step: the desired state reached along the geodesic from s by at most `max_angle` radians,
    /// with the sign convention's quaternion. Parameters must pass [`Dynamics::check`].
    pub fn step(&self, s: &Quat, repr: ActionRepresentation, a: &[f64]) -> Quat {
        if self.mode == ActionMode::Rel && self.quat_sign == QuatSign::Continuous {
            return apply_action(s, repr, a, self.max_angle, self.tangent_scale);
        }
        let s_des = self.desired_state(s, repr, a);
        match self.quat_sign {
            QuatSign::Continuous => so3::truncate_towards(s, &s_des, self.max_angle),
            QuatSign::SignPreserving => {
                let s = quat::normalize(s);
                let delta = quat::mul(&quat::conj(&s), &quat::normalize(&s_des));
                let theta = so3::angle(&delta);
                let f = if theta > self.max_angle { self.max_angle / theta } else { 1.0 };
                let step = if f == 1.0 { delta } else { pow_sign_preserving(&delta, f) };
                quat::normalize(&quat::mul(&s, &step))
            }
        }
    }
}

/// Checks the scalar parameters of [`apply_action`]: max_angle ≥ 0 (+∞ = no limit), tangent_scale
/// in (0, 1e12] (an angle per unit of action: past `MAX_ANGLE_VALUE` a float cannot tell one turn
/// from the next).
pub fn check_parameters(max_angle: f64, tangent_scale: f64) -> Result<(), Error> {
    if max_angle.is_nan() || max_angle < 0.0 {
        return Err(Error::BadParameter {
            name: "max_angle",
            value: max_angle,
            requirement: "a non-negative angle in radians (inf for no limit)",
        });
    }
    if !(tangent_scale > 0.0 && tangent_scale <= crate::error::MAX_ANGLE_VALUE) {
        return Err(Error::BadParameter {
            name: "tangent_scale",
            value: tangent_scale,
            requirement: "a positive angle per unit of action, at most 1e12 rad",
        });
    }
    Ok(())
}

/// The RM step: v = (a, 0) at the identity p = (0, 0, 0, 1), parallel-transported along the S³
/// geodesic from p to x (x as it is, no sign flip), then x' = x·cos‖w‖ + (w/‖w‖)·sin‖w‖.
///
/// Transport of v ⟂ p from p to x: w = v − ⟨x, v⟩/(1 + ⟨p, x⟩)·(p + x). With ⟨p, x⟩ = x_w this is
/// evaluated without cancellation: 1 + x_w = ‖x_xyz‖²/(1 − x_w) when x_w < 0, and the w
/// component is exactly −⟨x, v⟩. At the antipode x = −p every geodesic is a shortest one; we take
/// one orthogonal to v, along which v is unchanged: w = v. Transport is an isometry, ‖w‖ = ‖a‖.
pub fn rm_step(x: &Quat, a: &[f64; 3]) -> Quat {
    let x = quat::normalize(x);
    let xyz = [x[0], x[1], x[2]];
    let xv = xyz[0] * a[0] + xyz[1] * a[1] + xyz[2] * a[2];
    let nxyz = so3::norm3(&xyz);
    let w: Quat = if x[3] < 0.0 && nxyz < 1e-150 {
        [a[0], a[1], a[2], 0.0]
    } else {
        let one_plus_w = if x[3] >= 0.0 {
            1.0 + x[3]
        } else {
            nxyz * nxyz / (1.0 - x[3])
        };
        let k = xv / one_plus_w;
        [a[0] - k * xyz[0], a[1] - k * xyz[1], a[2] - k * xyz[2], -xv]
    };
    let nw = quat::norm(&w);
    let (c, sinc) = if nw < 1e-4 {
        let t2 = nw * nw;
        (
            1.0 - t2 / 2.0 + t2 * t2 / 24.0,
            1.0 - t2 / 6.0 + t2 * t2 / 120.0,
        )
    } else {
        (nw.cos(), nw.sin() / nw)
    };
    quat::normalize(&[
        x[0] * c + w[0] * sinc,
        x[1] * c + w[1] * sinc,
        x[2] * c + w[2] * sinc,
        x[3] * c + w[3] * sinc,
    ])
}

/// The desired state before truncation: s·ΔR for the relative representations, from_euler of the
/// summed angles for `euler`, the RM step for `rm`. `a.len() == repr.size()`; inputs finite.
pub fn desired_state(s: &Quat, repr: ActionRepresentation, a: &[f64], tangent_scale: f64) -> Quat {
    let s = quat::normalize(s);
    let delta = match repr {
        ActionRepresentation::Tangent => so3::exp(&[
            a[0] * tangent_scale,
            a[1] * tangent_scale,
            a[2] * tangent_scale,
        ]),
        ActionRepresentation::Euler => {
            let e = repr::to_euler(&s);
            return repr::from_euler(&[
                e[0] + a[0] * EULER_ACTION_SCALE[0],
                e[1] + a[1] * EULER_ACTION_SCALE[1],
                e[2] + a[2] * EULER_ACTION_SCALE[2],
            ]);
        }
        ActionRepresentation::Rm => return rm_step(&s, &[a[0], a[1], a[2]]),
        other => project::raw_to_quat(other.state_representation().expect("not rm"), a),
    };
    quat::normalize(&quat::mul(&s, &delta))
}

/// One step of the dynamics: the desired state of [`desired_state`], reached along the geodesic
/// from s but by at most `max_angle` radians (see `so3::truncate_towards`). Parameters must pass
/// [`check_parameters`]. The result is in s's hemisphere of S³ (⟨s, s'⟩ ≥ 0).
pub fn apply_action(
    s: &Quat,
    repr: ActionRepresentation,
    a: &[f64],
    max_angle: f64,
    tangent_scale: f64,
) -> Quat {
    let s_des = desired_state(s, repr, a, tangent_scale);
    so3::truncate_towards(s, &s_des, max_angle)
}
