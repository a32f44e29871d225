//! A job: one training run (task, state representation, action representation, seed, settings),
//! its identity and the job file the worker reads.
//!
//! The identity is a hash of the settings that change results (everything but the sweep's name), so
//! a changed budget or learning rate is a different job, while renaming a sweep is not.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Version of the job file's schema; the worker refuses other versions.
pub const JOB_SCHEMA_VERSION: u64 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Algorithm {
    pub name: String,
    pub n_envs: u64,
    /// Env steps (summed over the parallel envs) between training calls.
    pub train_freq: u64,
    pub gradient_steps: u64,
    pub learning_starts: u64,
    pub batch_size: u64,
    pub learning_rate: f64,
    pub tau: f64,
    pub gamma: f64,
    pub net_arch: Vec<u64>,
    pub buffer_size: u64,
    pub her_n_sampled_goal: u64,
    pub noise_sigma: f64,
    pub noise_uniform_prob: f64,
    /// Clamp TD targets to [−1/(1−γ), 0], the range of the sparse return.
    pub td_target_clamp: bool,
    /// Gradient-norm clip of actor and critic; 0 disables.
    pub grad_clip_norm: f64,
    /// "per_train_call" (the authors') or "per_gradient_step" (SB3's).
    pub target_update: String,
    /// "manifold" (the paper's per-representation heads after the tanh, SPEC §2) or "tanh".
    pub actor_head: String,
    /// Precision of the gradient updates: "float32", or "bfloat16" (autocast, opt-in).
    pub update_precision: String,
    /// Fraction of training episodes acted by the task's scripted expert (task C's guidance; 0 = none).
    pub expert_fraction: f64,
    pub device: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Env {
    pub max_angle: f64,
    pub success_threshold: f64,
    pub episode_steps: u64,
    pub tangent_scale: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Eval {
    pub every: u64,
    pub episodes: u64,
}

/// How often the worker checkpoints (env steps; 0 = never). Not part of the job's identity: it
/// never changes a result (resume is exact on CPU).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    pub every: u64,
}

/// The job file (job.json), exactly as the worker reads it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    pub schema_version: u64,
    pub job_id: String,
    pub sweep: String,
    pub task: String,
    pub state_repr: String,
    pub action_repr: String,
    pub seed: u64,
    pub total_steps: u64,
    pub algorithm: Algorithm,
    pub env: Env,
    pub eval: Eval,
    pub checkpoint: Checkpoint,
}

impl Job {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        sweep: &str, task: &str, state_repr: &str, action_repr: &str, seed: u64, total_steps: u64,
        algorithm: Algorithm, env: Env, eval: Eval, checkpoint: Checkpoint,
    ) -> Job {
        let mut job = Job {
            schema_version: JOB_SCHEMA_VERSION,
            job_id: String::new(),
            sweep: sweep.into(),
            task: task.into(),
            state_repr: state_repr.into(),
            action_repr: action_repr.into(),
            seed,
            total_steps,
            algorithm,
            env,
            eval,
            checkpoint,
        };
        job.job_id = job.identity();
        job
    }

    /// Hex digest of the result-relevant settings (all but `sweep` and `checkpoint`), as canonical JSON (keys sorted by serde_json's map).
    pub fn identity(&self) -> String {
        let mut value = serde_json::to_value(self).expect("a job serialises");
        let map = value.as_object_mut().expect("a job is an object");
        map.remove("job_id");
        map.remove("sweep");
        map.remove("checkpoint");
        // Settings added after the first results were made count only where they change something,
        // so that results made before they existed keep their ids.
        if let Some(algorithm) = map.get_mut("algorithm").and_then(|a| a.as_object_mut()) {
            if algorithm.get("expert_fraction").and_then(|v| v.as_f64()) == Some(0.0) {
                algorithm.remove("expert_fraction");
            }
        }
        let canonical = serde_json::to_string(&value).expect("a value serialises");
        let digest = Sha256::digest(canonical.as_bytes());
        digest.iter().take(8).map(|b| format!("{b:02x}")).collect()
    }

    /// Where the job lives under a results directory: task/state/action/seed-N.
    pub fn key(&self) -> String {
        format!("{}/{}/{}/seed-{}", self.task, self.state_repr, self.action_repr, self.seed)
    }

    pub fn dir(&self, results: &Path) -> PathBuf {
        results.join(&self.task).join(&self.state_repr).join(&self.action_repr).join(format!("seed-{}", self.seed))
    }

    /// A short human label: "direct tangent→quat s0".
    pub fn label(&self) -> String {
        format!("{} {}→{} s{}", self.task, self.state_repr, self.action_repr, self.seed)
    }
}
