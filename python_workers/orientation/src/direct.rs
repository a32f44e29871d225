//! Task A of the study (SPEC §3 A), direct orientation control, as one batch of n environments
//! stepped in one call: n current orientations and goals (unit quaternions), their step counters
//! and one seeded generator. A step applies the action map with the max-angle truncation, the
//! sparse reward (0 within the success threshold, else −1), truncation after `episode_steps`
//! steps (never termination) and, for the copies that finished, the autoreset to a new uniform
//! state and goal, keeping their true final observation for the replay buffer. It writes every
//! result into the caller's buffers and allocates nothing.
//!
//! Observations are float32 in the authors' observation encoding of the state representation
//! (tangent × √3/π, euler / (π, π/2, π)), clipped to the observation bound (√3 for tangent, else
//! 1), exactly as the Python environment did it: the f64 encoding cast to f32, then clipped.
//! `observation` and `achieved_goal` are both the current orientation, `desired_goal` the goal.

use crate::action::{ActionMode, ActionRepresentation, Dynamics, QuatSign};
use crate::error::Error;
use crate::quat::{Quat, IDENTITY};
use crate::random::Rng;
use crate::repr::{self, Encoding, Representation};
use crate::so3;

/// Task A's settings in the paper (SPEC §3 A), owned here: the wheel's defaults, the grid's
/// (`grid::task_defaults`) and, through the job schema lierl writes, the Python env's.
pub const PAPER_MAX_ANGLE: f64 = 0.1 * std::f64::consts::PI;
pub const PAPER_SUCCESS_THRESHOLD: f64 = 0.1;
pub const PAPER_EPISODE_STEPS: u64 = 50;

/// The task's settings (the paper's: max angle 0.1π, threshold 0.1 rad, 50 steps, scale π/√3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectParams {
    pub state_repr: Representation,
    pub action_repr: ActionRepresentation,
    /// Radians per step at most (≥ 0, +∞ = no limit).
    pub max_angle: f64,
    /// Success (reward 0) when the geodesic angle to the goal is at most this, in radians.
    pub success_threshold: f64,
    /// Steps per episode; the step that reaches it is truncated (done).
    pub episode_steps: u64,
    pub tangent_scale: f64,
    /// The authors' action mode (`rel`, the study's, by default).
    pub action_mode: ActionMode,
    /// The state quaternion's sign from step to step (lierl's continuous one by default).
    pub quat_sign: QuatSign,
}

impl DirectParams {
    /// The dynamics these settings step by.
    pub fn dynamics(&self) -> Dynamics {
        Dynamics {
            max_angle: self.max_angle,
            tangent_scale: self.tangent_scale,
            mode: self.action_mode,
            quat_sign: self.quat_sign,
        }
    }

    /// Checks every setting; the error names the bad one.
    pub fn check(&self) -> Result<(), Error> {
        self.dynamics().check()?;
        if !(self.success_threshold.is_finite() && self.success_threshold >= 0.0) {
            return Err(Error::BadParameter {
                name: "success_threshold",
                value: self.success_threshold,
                requirement: "a finite, non-negative angle in radians",
            });
        }
        if self.episode_steps == 0 {
            return Err(Error::BadParameter {
                name: "episode_steps",
                value: 0.0,
                requirement: "at least 1",
            });
        }
        Ok(())
    }

    /// Per-component bound of the observation encoding (tangent's norm is at most √3).
    pub fn observation_bound(&self) -> f64 {
        if self.state_repr == Representation::Tangent {
            3f64.sqrt()
        } else {
            1.0
        }
    }
}

/// The three parts of a goal-environment observation, each n·d float32 values (d = the state
/// representation's size), row-major.
pub struct Observations<'a> {
    pub observation: &'a mut [f32],
    pub achieved_goal: &'a mut [f32],
    pub desired_goal: &'a mut [f32],
}

impl Observations<'_> {
    fn check(&self, n: usize, d: usize, what: &'static str) -> Result<(), Error> {
        for part in [
            &*self.observation,
            &*self.achieved_goal,
            &*self.desired_goal,
        ] {
            check_len(what, part.len(), n, d)?;
        }
        Ok(())
    }
}

/// What one step writes, one row per copy.
pub struct StepOutput<'a> {
    /// The observations after the step; for copies that were reset, the new episode's first.
    pub observations: Observations<'a>,
    /// 0 when the angle to the goal is within the threshold, else −1 (before any reset).
    pub reward: &'a mut [f32],
    /// Truncated: the copy reached `episode_steps` steps (before any reset).
    pub done: &'a mut [bool],
    /// Geodesic angle to the goal in [0, π], radians (before any reset).
    pub angle: &'a mut [f64],
    /// Only the rows of copies that were reset: their final observation (unwritten rows keep
    /// whatever they held).
    pub terminal: Observations<'a>,
}

fn check_len(what: &'static str, len: usize, n: usize, d: usize) -> Result<(), Error> {
    if len != n * d {
        return Err(Error::BadLength { what, item: d, len });
    }
    Ok(())
}

/// n task-A environments. States and goals start at the identity with counters at 0 until the
/// first [`DirectBatch::reset`].
#[derive(Debug, Clone)]
pub struct DirectBatch {
    params: DirectParams,
    bound: f32,
    state: Vec<Quat>,
    goal: Vec<Quat>,
    /// The goals' observation encoding (n·d), kept so that a step encodes only the states.
    goal_obs: Vec<f32>,
    t: Vec<u64>,
    rng: Rng,
}

impl DirectBatch {
    pub fn new(n: usize, params: DirectParams, seed: u64) -> Result<Self, Error> {
        params.check()?;
        // A batch that cannot be allocated is an error (MemoryError in Python), not an abort.
        fn filled<T: Clone>(value: T, len: Option<usize>, n: usize) -> Result<Vec<T>, Error> {
            let too_large = Error::TooLarge { what: "task A environments", n };
            let len = len.ok_or(too_large.clone())?;
            let mut v = Vec::new();
            v.try_reserve_exact(len).map_err(|_| too_large)?;
            v.resize(len, value);
            Ok(v)
        }
        let d = params.state_repr.size();
        let mut batch = DirectBatch {
            params,
            bound: params.observation_bound() as f32,
            state: filled(IDENTITY, Some(n), n)?,
            goal: filled(IDENTITY, Some(n), n)?,
            goal_obs: filled(0.0, n.checked_mul(d), n)?,
            t: filled(0, Some(n), n)?,
            rng: Rng::new(seed),
        };
        batch.encode_goals();
        Ok(batch)
    }

    pub fn len(&self) -> usize {
        self.state.len()
    }

    pub fn is_empty(&self) -> bool {
        self.state.is_empty()
    }

    pub fn params(&self) -> &DirectParams {
        &self.params
    }

    /// Values of one observation row (the state representation's size).
    pub fn observation_size(&self) -> usize {
        self.params.state_repr.size()
    }

    /// Restarts the generator from `seed` (states, goals and counters stay).
    pub fn seed(&mut self, seed: u64) {
        self.rng = Rng::new(seed);
    }

    pub fn states(&self) -> &[Quat] {
        &self.state
    }

    pub fn goals(&self) -> &[Quat] {
        &self.goal
    }

    pub fn steps(&self) -> &[u64] {
        &self.t
    }

    pub fn rng_state(&self) -> ([u64; 4], Option<f64>) {
        self.rng.state()
    }

    /// Continues the generator from a saved [`DirectBatch::rng_state`].
    pub fn set_rng_state(&mut self, s: [u64; 4], spare: Option<f64>) -> Result<(), Error> {
        self.rng = Rng::from_state(s, spare).ok_or(Error::BadParameter {
            name: "rng_state",
            value: 0.0,
            requirement: "a saved generator state (four words, not all zero)",
        })?;
        Ok(())
    }

    /// Replaces the states (n·4 finite values, stored bit for bit, so a checkpoint resumes exactly).
    pub fn set_states(&mut self, q: &[f64]) -> Result<(), Error> {
        Self::copy_quats("states", q, &mut self.state)
    }

    /// Replaces the goals (n·4 finite values, stored bit for bit).
    pub fn set_goals(&mut self, q: &[f64]) -> Result<(), Error> {
        Self::copy_quats("goals", q, &mut self.goal)?;
        self.encode_goals();
        Ok(())
    }

    pub fn set_steps(&mut self, t: &[u64]) -> Result<(), Error> {
        check_len("step counters", t.len(), self.len(), 1)?;
        self.t.copy_from_slice(t);
        Ok(())
    }

    fn copy_quats(what: &'static str, q: &[f64], dst: &mut [Quat]) -> Result<(), Error> {
        check_len(what, q.len(), dst.len(), 4)?;
        crate::error::check_finite(what, q)?;
        for (d, s) in dst.iter_mut().zip(q.chunks_exact(4)) {
            *d = [s[0], s[1], s[2], s[3]];
        }
        Ok(())
    }

    /// Writes the encoding of `q` (f64 encoding → f32 → clipped to the bound) into `out`.
    #[inline]
    fn encode(&self, q: &Quat, out: &mut [f32]) {
        let d = out.len();
        let mut buf = [0.0f64; 9];
        repr::from_quat(
            self.params.state_repr,
            Encoding::Observation,
            q,
            &mut buf[..d],
        );
        for (o, v) in out.iter_mut().zip(&buf[..d]) {
            *o = (*v as f32).clamp(-self.bound, self.bound);
        }
    }

    fn encode_goals(&mut self) {
        let d = self.observation_size();
        let mut goal_obs = std::mem::take(&mut self.goal_obs);
        for (g, out) in self.goal.iter().zip(goal_obs.chunks_exact_mut(d)) {
            self.encode(g, out);
        }
        self.goal_obs = goal_obs;
    }

    /// A new uniform state, then a new uniform goal, for copy `i`; its counter to 0.
    fn reset_one(&mut self, i: usize) {
        self.state[i] = self.rng.quat();
        self.goal[i] = self.rng.quat();
        self.t[i] = 0;
        let d = self.observation_size();
        let mut row = [0.0f32; 9];
        let goal = self.goal[i];
        self.encode(&goal, &mut row[..d]);
        self.goal_obs[i * d..(i + 1) * d].copy_from_slice(&row[..d]);
    }

    /// Starts a new episode in every copy (in copy order, state then goal from the generator) and
    /// writes the first observations.
    pub fn reset(&mut self, out: Observations<'_>) -> Result<(), Error> {
        out.check(self.len(), self.observation_size(), "observation buffer")?;
        for i in 0..self.len() {
            self.reset_one(i);
        }
        self.observe(out)
    }

    /// Writes the current observations.
    pub fn observe(&self, out: Observations<'_>) -> Result<(), Error> {
        let d = self.observation_size();
        out.check(self.len(), d, "observation buffer")?;
        for (i, s) in self.state.iter().enumerate() {
            let rows = i * d..(i + 1) * d;
            self.encode(s, &mut out.observation[rows.clone()]);
            out.achieved_goal[rows.clone()].copy_from_slice(&out.observation[rows.clone()]);
            out.desired_goal[rows.clone()].copy_from_slice(&self.goal_obs[rows]);
        }
        Ok(())
    }

    /// One step of every copy with raw actions (n·action size, finite; f32 or f64). With
    /// `autoreset`, each copy that is done starts a new episode (in copy order) after its final
    /// observation is written to `out.terminal`; without it, done copies stay as they are and their
    /// counters go on. Returns how many copies were reset. Nothing changes when it fails.
    pub fn step<A: Copy + Into<f64>>(
        &mut self,
        actions: &[A],
        autoreset: bool,
        out: StepOutput<'_>,
    ) -> Result<usize, Error> {
        let (n, d, da) = (
            self.len(),
            self.observation_size(),
            self.params.action_repr.size(),
        );
        check_len("action input", actions.len(), n, da)?;
        if let Some(index) = actions.iter().position(|a| !(*a).into().is_finite()) {
            return Err(Error::NonFinite {
                what: "action input",
                index,
            });
        }
        if self.params.action_repr.is_angles() {
            if let Some(index) = actions.iter().position(|a| (*a).into().abs() > crate::error::MAX_ANGLE_VALUE) {
                return Err(Error::AngleTooLarge { what: "action input", index, value: actions[index].into() });
            }
        }
        out.observations.check(n, d, "observation buffer")?;
        out.terminal.check(n, d, "terminal observation buffer")?;
        check_len("reward buffer", out.reward.len(), n, 1)?;
        check_len("done buffer", out.done.len(), n, 1)?;
        check_len("angle buffer", out.angle.len(), n, 1)?;

        let p = self.params;
        let dynamics = p.dynamics();
        let StepOutput {
            observations: obs,
            reward,
            done,
            angle,
            terminal,
        } = out;
        let mut a = [0.0f64; 9];
        let mut resets = 0;
        for (i, ai) in actions.chunks_exact(da).enumerate() {
            for (dst, src) in a.iter_mut().zip(ai) {
                *dst = (*src).into();
            }
            let s = dynamics.step(&self.state[i], p.action_repr, &a[..da]);
            self.state[i] = s;
            self.t[i] += 1;
            let theta = so3::distance(&s, &self.goal[i]);
            angle[i] = theta;
            reward[i] = if theta <= p.success_threshold {
                0.0
            } else {
                -1.0
            };
            let finished = self.t[i] >= p.episode_steps;
            done[i] = finished;
            let rows = i * d..(i + 1) * d;
            self.encode(&s, &mut obs.observation[rows.clone()]);
            if finished && autoreset {
                terminal.observation[rows.clone()].copy_from_slice(&obs.observation[rows.clone()]);
                terminal.achieved_goal[rows.clone()]
                    .copy_from_slice(&obs.observation[rows.clone()]);
                terminal.desired_goal[rows.clone()].copy_from_slice(&self.goal_obs[rows.clone()]);
                self.reset_one(i);
                let fresh = self.state[i];
                self.encode(&fresh, &mut obs.observation[rows.clone()]);
                resets += 1;
            }
            obs.achieved_goal[rows.clone()].copy_from_slice(&obs.observation[rows.clone()]);
            obs.desired_goal[rows.clone()].copy_from_slice(&self.goal_obs[rows]);
        }
        Ok(resets)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DEFAULT_TANGENT_SCALE;
    use std::f64::consts::PI;

    fn params(state: &str, action: &str) -> DirectParams {
        DirectParams {
            state_repr: Representation::parse(state).unwrap(),
            action_repr: ActionRepresentation::parse(action).unwrap(),
            max_angle: 0.1 * PI,
            success_threshold: 0.1,
            episode_steps: 3,
            tangent_scale: DEFAULT_TANGENT_SCALE,
            action_mode: ActionMode::Rel,
            quat_sign: QuatSign::Continuous,
        }
    }

    struct Buffers {
        obs: [Vec<f32>; 3],
        term: [Vec<f32>; 3],
        reward: Vec<f32>,
        done: Vec<bool>,
        angle: Vec<f64>,
    }

    impl Buffers {
        fn new(n: usize, d: usize) -> Self {
            let v = || vec![f32::NAN; n * d];
            Buffers {
                obs: [v(), v(), v()],
                term: [v(), v(), v()],
                reward: vec![f32::NAN; n],
                done: vec![false; n],
                angle: vec![f64::NAN; n],
            }
        }

        fn step(
            &mut self,
            b: &mut DirectBatch,
            a: &[f64],
            autoreset: bool,
        ) -> Result<usize, Error> {
            let [o, ag, dg] = &mut self.obs;
            let [to, tag, tdg] = &mut self.term;
            b.step(
                a,
                autoreset,
                StepOutput {
                    observations: Observations {
                        observation: o,
                        achieved_goal: ag,
                        desired_goal: dg,
                    },
                    reward: &mut self.reward,
                    done: &mut self.done,
                    angle: &mut self.angle,
                    terminal: Observations {
                        observation: to,
                        achieved_goal: tag,
                        desired_goal: tdg,
                    },
                },
            )
        }

        fn reset(&mut self, b: &mut DirectBatch) {
            let [o, ag, dg] = &mut self.obs;
            b.reset(Observations {
                observation: o,
                achieved_goal: ag,
                desired_goal: dg,
            })
            .unwrap();
        }
    }

    #[test]
    fn a_step_matches_the_item_functions_and_autoreset_keeps_the_final_observation() {
        let n = 5;
        let mut b = DirectBatch::new(n, params("euler", "tangent"), 7).unwrap();
        let mut buf = Buffers::new(n, 3);
        buf.reset(&mut b);
        let actions: Vec<f64> = (0..3 * n).map(|k| ((k as f64) * 0.37).sin()).collect();
        for step in 1..=3 {
            let before: Vec<Quat> = b.states().to_vec();
            let goals: Vec<Quat> = b.goals().to_vec();
            let resets = buf.step(&mut b, &actions, true).unwrap();
            assert_eq!(resets, if step == 3 { n } else { 0 });
            for i in 0..n {
                let s = crate::action::apply_action(
                    &before[i],
                    ActionRepresentation::Tangent,
                    &actions[3 * i..3 * i + 3],
                    0.1 * PI,
                    DEFAULT_TANGENT_SCALE,
                );
                let theta = so3::distance(&s, &goals[i]);
                assert_eq!(buf.angle[i], theta);
                assert_eq!(buf.done[i], step == 3);
                let mut e = [0.0; 3];
                repr::from_quat(Representation::Euler, Encoding::Observation, &s, &mut e);
                let row = if step == 3 { &buf.term[0] } else { &buf.obs[0] };
                for k in 0..3 {
                    assert_eq!(row[3 * i + k], (e[k] as f32).clamp(-1.0, 1.0));
                }
                if step == 3 {
                    assert_eq!(b.steps()[i], 0);
                    assert_ne!(b.states()[i], s);
                    assert_eq!(buf.term[0][3 * i..3 * i + 3], buf.term[1][3 * i..3 * i + 3]);
                }
            }
        }
    }

    #[test]
    fn same_seed_same_run_and_bad_input_changes_nothing() {
        let run = || {
            let mut b = DirectBatch::new(4, params("quat", "rm"), 3).unwrap();
            let mut buf = Buffers::new(4, 4);
            buf.reset(&mut b);
            for _ in 0..7 {
                buf.step(&mut b, &[0.3; 12], true).unwrap();
            }
            (b.states().to_vec(), b.goals().to_vec(), b.rng_state().0)
        };
        assert_eq!(run(), run());

        let mut b = DirectBatch::new(2, params("quat", "tangent"), 3).unwrap();
        let mut buf = Buffers::new(2, 4);
        buf.reset(&mut b);
        let saved = b.clone();
        assert!(matches!(
            buf.step(&mut b, &[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0], true),
            Err(Error::NonFinite { index: 2, .. })
        ));
        assert!(matches!(
            buf.step(&mut b, &[0.0; 5], true),
            Err(Error::BadLength { .. })
        ));
        assert_eq!(b.states(), saved.states());
        assert_eq!(b.steps(), saved.steps());
    }

    #[test]
    fn without_autoreset_done_copies_stay() {
        let mut b = DirectBatch::new(1, params("tangent", "tangent"), 1).unwrap();
        let mut buf = Buffers::new(1, 3);
        buf.reset(&mut b);
        for step in 1..=4u64 {
            assert_eq!(buf.step(&mut b, &[0.0; 3], false).unwrap(), 0);
            assert_eq!(buf.done[0], step >= 3);
            assert_eq!(b.steps()[0], step);
        }
    }

    #[test]
    fn rng_state_round_trips() {
        let mut b = DirectBatch::new(3, params("matrix", "quat"), 11).unwrap();
        let mut buf = Buffers::new(3, 9);
        buf.reset(&mut b);
        let (s, spare) = b.rng_state();
        let mut c = DirectBatch::new(3, params("matrix", "quat"), 0).unwrap();
        c.set_states(&b.states().concat()).unwrap();
        c.set_goals(&b.goals().concat()).unwrap();
        c.set_steps(b.steps()).unwrap();
        c.set_rng_state(s, spare).unwrap();
        let mut cbuf = Buffers::new(3, 9);
        for _ in 0..5 {
            buf.step(&mut b, &[0.5; 12], true).unwrap();
            cbuf.step(&mut c, &[0.5; 12], true).unwrap();
            assert_eq!(buf.obs, cbuf.obs);
        }
        assert!(c.set_rng_state([0; 4], None).is_err());
    }
}
