//! The action maps of SPEC §2: a raw network action in one of seven action representations and
//! the current state quaternion s give the desired state s_des = s·ΔR (Euler: angles added; RM:
//! a step on S³ from s), and the max-angle geodesic truncation then gives the new state
//! s' = s·Exp(min(1, max_angle/‖Log δ‖)·Log δ) with δ = s⁻¹·s_des.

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

/// Checks the scalar parameters of [`apply_action`]: max_angle ≥ 0 (+∞ = no limit), tangent_scale
/// finite.
pub fn check_parameters(max_angle: f64, tangent_scale: f64) -> Result<(), Error> {
    if max_angle.is_nan() || max_angle < 0.0 {
        return Err(Error::BadParameter {
            name: "max_angle",
            value: max_angle,
            requirement: "a non-negative angle in radians (inf for no limit)",
        });
    }
    if !tangent_scale.is_finite() {
        return Err(Error::BadParameter {
            name: "tangent_scale",
            value: tangent_scale,
            requirement: "finite",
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
