//! `DirectOrientationBatch`: task A's batched stepper (`direct.rs`) for Python, writing each step into
//! numpy buffers the caller owns.

use crate::direct::{DirectBatch, DirectParams, Observations, StepOutput};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use super::arrays::*;

/// Splits a contiguous (3, n, d) buffer into its observation, achieved_goal and desired_goal parts.
pub(super) fn three(buf: &mut [f32]) -> Observations<'_> {
    let part = buf.len() / 3;
    let (observation, rest) = buf.split_at_mut(part);
    let (achieved_goal, desired_goal) = rest.split_at_mut(part);
    Observations {
        observation,
        achieved_goal,
        desired_goal,
    }
}

pub(super) fn quats_in(arg: &str, obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
    let x = extract(arg, obj)?;
    if x.shape != [n, 4] {
        return Err(PyValueError::new_err(format!(
            "{arg}: expected shape ({n}, 4), got {}",
            shape_str(&x.shape)
        )));
    }
    Ok(x.values().into_owned())
}

pub(super) fn quats_out<'py>(py: Python<'py>, q: &[[f64; 4]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = q.iter().flatten().copied().collect();
    PyArray1::from_vec(py, flat)
        .reshape([q.len(), 4])
        .expect("n·4 values")
}

/// DirectOrientationBatch(n, state_repr="tangent", action_repr="tangent", max_angle=0.1*pi,
/// success_threshold=0.1, episode_steps=50, tangent_scale=pi/sqrt(3), seed=None, action_mode="rel",
/// quat_sign="continuous")
///
/// Task A (SPEC 3 A) for n environments, stepped in one call. States and goals are unit
/// quaternions (x, y, z, w); they start at the identity until `reset`. Observations are float32
/// (3, n, d) buffers holding observation, achieved_goal and desired_goal (d = size(state_repr)),
/// in the authors' observation encoding clipped to the observation bound (sqrt(3) for tangent,
/// else 1). `seed=None` seeds the generator (xoshiro256++) from the OS.
#[pyclass(name = "DirectOrientationBatch", module = "lierl_orientation._core")]
pub(super) struct PyDirectBatch {
    inner: DirectBatch,
}

#[pymethods]
impl PyDirectBatch {
    #[new]
    #[pyo3(signature = (
        n, state_repr="tangent", action_repr="tangent", max_angle=crate::direct::PAPER_MAX_ANGLE,
        success_threshold=crate::direct::PAPER_SUCCESS_THRESHOLD, episode_steps=crate::direct::PAPER_EPISODE_STEPS,
        tangent_scale=crate::DEFAULT_TANGENT_SCALE, seed=None, action_mode="rel", quat_sign="continuous"
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        n: usize,
        state_repr: &str,
        action_repr: &str,
        max_angle: f64,
        success_threshold: f64,
        episode_steps: u64,
        tangent_scale: f64,
        seed: Option<u64>,
        action_mode: &str,
        quat_sign: &str,
    ) -> PyResult<Self> {
        let params = DirectParams {
            state_repr: parse_repr(state_repr)?,
            action_repr: parse_action_repr(action_repr)?,
            max_angle,
            success_threshold,
            episode_steps,
            tangent_scale,
            action_mode: crate::action::ActionMode::parse(action_mode).map_err(value_error)?,
            quat_sign: crate::action::QuatSign::parse(quat_sign).map_err(value_error)?,
        };
        let seed = seed.unwrap_or_else(entropy_seed);
        Ok(PyDirectBatch {
            inner: DirectBatch::new(n, params, seed).map_err(value_error)?,
        })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    #[getter]
    fn state_repr(&self) -> &'static str {
        self.inner.params().state_repr.name()
    }

    #[getter]
    fn action_repr(&self) -> &'static str {
        self.inner.params().action_repr.name()
    }

    #[getter]
    fn max_angle(&self) -> f64 {
        self.inner.params().max_angle
    }

    #[getter]
    fn success_threshold(&self) -> f64 {
        self.inner.params().success_threshold
    }

    #[getter]
    fn episode_steps(&self) -> u64 {
        self.inner.params().episode_steps
    }

    #[getter]
    fn tangent_scale(&self) -> f64 {
        self.inner.params().tangent_scale
    }

    #[getter]
    fn action_mode(&self) -> &'static str {
        self.inner.params().action_mode.name()
    }

    #[getter]
    fn quat_sign(&self) -> &'static str {
        self.inner.params().quat_sign.name()
    }

    #[getter]
    fn observation_bound(&self) -> f64 {
        self.inner.params().observation_bound()
    }

    /// Restarts the generator from `seed` (None: from the OS); states and goals stay.
    #[pyo3(signature = (seed=None))]
    fn seed(&mut self, seed: Option<u64>) {
        self.inner.seed(seed.unwrap_or_else(entropy_seed));
    }

    /// New uniform state and goal in every copy, counters to 0; writes the first observations.
    fn reset(&mut self, observations: &Bound<'_, PyAny>) -> PyResult<()> {
        let shape = [3, self.inner.len(), self.inner.observation_size()];
        let mut obs = out_buffer::<f32>("observations", observations, "float32", &shape)?;
        let obs = obs.as_slice_mut().expect("checked contiguous");
        self.inner.reset(three(obs)).map_err(value_error)
    }

    /// Writes the current observations.
    fn observe(&self, observations: &Bound<'_, PyAny>) -> PyResult<()> {
        let shape = [3, self.inner.len(), self.inner.observation_size()];
        let mut obs = out_buffer::<f32>("observations", observations, "float32", &shape)?;
        let obs = obs.as_slice_mut().expect("checked contiguous");
        self.inner.observe(three(obs)).map_err(value_error)
    }

    /// One step of every copy; returns how many copies were reset.
    ///
    /// actions: (n, action_size(action_repr)) float32/float64. Writes observations (3, n, d)
    /// float32 (after the step and any reset), rewards (n,) float32 (0 or -1), dones (n,) bool
    /// (truncated), angles (n,) float64 (to the goal), all before any reset, and, with
    /// `autoreset`, in terminal_observations (3, n, d) float32 the final observation of each copy
    /// that is done and was reset (its other rows are left as they were). Without `autoreset`
    /// done copies are not reset and their counters go on.
    #[pyo3(signature = (actions, observations, rewards, dones, angles, terminal_observations, autoreset=true))]
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        observations: &Bound<'py, PyAny>,
        rewards: &Bound<'py, PyAny>,
        dones: &Bound<'py, PyAny>,
        angles: &Bound<'py, PyAny>,
        terminal_observations: &Bound<'py, PyAny>,
        autoreset: bool,
    ) -> PyResult<usize> {
        let n = self.inner.len();
        let obs_shape = [3, n, self.inner.observation_size()];
        let a = extract("actions", actions)?;
        let da = self.inner.params().action_repr.size();
        if a.shape != [n, da] {
            return Err(PyValueError::new_err(format!(
                "actions: expected shape ({n}, {da}) for action representation '{}', got {}",
                self.inner.params().action_repr,
                shape_str(&a.shape)
            )));
        }
        let mut obs = out_buffer::<f32>("observations", observations, "float32", &obs_shape)?;
        let mut reward = out_buffer::<f32>("rewards", rewards, "float32", &[n])?;
        let mut done = out_buffer::<bool>("dones", dones, "bool", &[n])?;
        let mut angle = out_buffer::<f64>("angles", angles, "float64", &[n])?;
        let mut term = out_buffer::<f32>(
            "terminal_observations",
            terminal_observations,
            "float32",
            &obs_shape,
        )?;
        let out = StepOutput {
            observations: three(obs.as_slice_mut().expect("checked contiguous")),
            reward: reward.as_slice_mut().expect("checked contiguous"),
            done: done.as_slice_mut().expect("checked contiguous"),
            angle: angle.as_slice_mut().expect("checked contiguous"),
            terminal: three(term.as_slice_mut().expect("checked contiguous")),
        };
        let inner = &mut self.inner;
        let detach = n >= DETACH_ITEMS;
        let result = match &a.data {
            Data::F32(x) => match c_slice(x) {
                // Without the GIL on a copy: another thread cannot change it under the finite check.
                Some(v) if detach => {
                    let owned = v.to_vec();
                    py.detach(|| inner.step(&owned, autoreset, out))
                }
                Some(v) => inner.step(v, autoreset, out),
                None => inner.step(
                    &x.as_array().iter().copied().collect::<Vec<f32>>(),
                    autoreset,
                    out,
                ),
            },
            Data::F64(_) => {
                let v = a.values();
                if detach {
                    py.detach(|| inner.step(&v, autoreset, out))
                } else {
                    inner.step(&v, autoreset, out)
                }
            }
        };
        result.map_err(value_error)
    }

    /// The current orientations, (n, 4) float64 (a copy); assigning replaces them bit for bit.
    #[getter]
    fn get_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        quats_out(py, self.inner.states())
    }

    #[setter]
    fn set_state(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let q = quats_in("state", value, self.inner.len())?;
        self.inner.set_states(&q).map_err(value_error)
    }

    /// The goals, (n, 4) float64 (a copy); assigning replaces them bit for bit.
    #[getter]
    fn get_goal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        quats_out(py, self.inner.goals())
    }

    #[setter]
    fn set_goal(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let q = quats_in("goal", value, self.inner.len())?;
        self.inner.set_goals(&q).map_err(value_error)
    }

    /// Steps taken in the current episode, (n,) int64 (a copy); assignable.
    #[getter]
    fn get_t<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_iter(py, self.inner.steps().iter().map(|&t| t as i64))
    }

    #[setter]
    fn set_t(&mut self, value: Vec<i64>) -> PyResult<()> {
        let t: Vec<u64> = value
            .iter()
            .map(|&v| u64::try_from(v))
            .collect::<Result<_, _>>()
            .map_err(|_| PyValueError::new_err("t: step counters must be >= 0"))?;
        self.inner.set_steps(&t).map_err(value_error)
    }

    /// The generator's state, ((s0, s1, s2, s3), spare normal or None); assigning it continues the
    /// stream exactly.
    #[getter]
    fn get_rng_state(&self) -> ((u64, u64, u64, u64), Option<f64>) {
        let (s, spare) = self.inner.rng_state();
        ((s[0], s[1], s[2], s[3]), spare)
    }

    #[setter]
    fn set_rng_state(&mut self, value: ((u64, u64, u64, u64), Option<f64>)) -> PyResult<()> {
        let ((a, b, c, d), spare) = value;
        self.inner
            .set_rng_state([a, b, c, d], spare)
            .map_err(value_error)
    }
}

/// A seed from the OS's randomness (std's per-process random hash keys, fresh per call).
pub(super) fn entropy_seed() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0),
    );
    h.finish()
}

