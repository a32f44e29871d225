//! A job: one training run (task, state representation, action representation, seed, settings),
//! its identity and the job file the worker reads.
//!
//! The identity is a hash of the settings that change results (everything but the sweep's name and
//! the checkpoint interval) and of the schema version, so a changed budget or learning rate is a
//! different job, while renaming a sweep is not.
//!
//! Schema 2 is the authors' protocol (SPEC §4–5): it added the settings where SB3 and the authors
//! differ (`network_inputs`, `minibatches`, `noise_space`, `warmup_actions`, `her_future_start`,
//! `eval.at_start`, `eval.after_training`). Schema-1 job files stay readable (`JobHeader`, and the
//! worker runs them as they ran then), but their jobs never match a schema-2 job: results of the two
//! protocols do not mix.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

pub use lierl_orientation::{ActionMode, ActionRepresentation, QuatSign, Representation};
use serde::{Deserialize, Serialize};

use crate::choices::choices;

choices! {
    /// The tasks (SPEC §3): A, direct orientation control; B, end-effector orientation control of a
    /// robot arm; C, pick-and-place with a goal orientation. Their paper settings: `job::task_defaults`.
    Task, "task" { Direct = "direct", Arm = "arm", Pickplace = "pickplace" }
}
impl Task {
    /// The numbers the actor and critic read besides the state's orientations, and how many orientations
    /// of `state_repr` size: observation ‖ desired goal, as the worker's envs build them
    /// (python_workers/lierl_worker/envs; job_schema.json's `contract.tasks`, checked there against the
    /// envs' spaces). A: the orientation and its goal; B: + angular velocity (3) and the arm's joints (7);
    /// C: gripper and object poses, finger opening, object velocity, angular velocity, joints, and a
    /// goal with a position.
    pub const fn network_input_parts(self) -> (usize, usize) {
        match self {
            Task::Direct => (2, 0),
            Task::Arm => (2, 10),
            Task::Pickplace => (3, 23),
        }
    }

    /// The network input size for a state of `state_size` numbers.
    pub const fn network_inputs(self, state_size: usize) -> usize {
        let (orientations, other) = self.network_input_parts();
        orientations * state_size + other
    }

    /// The action numbers besides the rotation's: C's position step (3) and gripper (1).
    pub const fn extra_actions(self) -> usize {
        match self {
            Task::Pickplace => 4,
            Task::Direct | Task::Arm => 0,
        }
    }

    /// Whether the task has a scripted expert (`algorithm.expert_fraction` acts with it): C's guidance.
    pub const fn has_expert(self) -> bool {
        matches!(self, Task::Pickplace)
    }
}

choices! { AlgorithmName, "algorithm" { Ddpg = "ddpg", Td3 = "td3" } }
choices! {
    /// When the target networks move: once per training call (the authors') or per gradient step (SB3's).
    TargetUpdate, "value" { PerTrainCall = "per_train_call", PerGradientStep = "per_gradient_step" }
}
choices! {
    /// The paper's per-representation heads after the tanh (SPEC §2), or the tanh alone.
    ActorHead, "value" { Manifold = "manifold", Tanh = "tanh" }
}
choices! {
    /// quat_plus's w after the trunk: σ(2z) (tanh(z)/2 + 1/2, lierl's default and the authors' pose
    /// actor) or σ(z) (the authors' orientation actor).
    QuatPlusHead, "value" { Sigmoid2z = "sigmoid_2z", Sigmoid = "sigmoid" }
}
choices! {
    /// Precision of the gradient updates (bfloat16: fused trunks with float32 master weights, opt-in).
    Precision, "value" { Float32 = "float32", Bfloat16 = "bfloat16" }
}
choices! {
    /// Whose float32 matrix products the gradient updates use on CPU: torch's own (MKL on x86, the
    /// default, every committed run's) or numpy's bundled OpenBLAS (opt-in, other bits: issue 47).
    MatmulLibrary, "value" { Torch = "torch", Openblas = "openblas" }
}
choices! {
    /// What actor and critic read: observation ‖ desired_goal (the authors') or every key (SB3's
    /// CombinedExtractor, which adds achieved_goal).
    NetworkInputs, "value" { ObservationGoal = "observation_goal", AllKeys = "all_keys" }
}
choices! {
    /// Actor and critic each draw a minibatch per gradient step (the authors') or share one.
    Minibatches, "value" { Independent = "independent", Shared = "shared" }
}
choices! {
    /// Where exploration noise is added and clipped: the env's action units (the authors') or SB3's
    /// rescaled [-1, 1] space (which halves σ on quat_plus's w).
    NoiseSpace, "value" { Env = "env", Scaled = "scaled" }
}
choices! {
    /// Actions before `learning_starts`: policy + exploration (the authors') or uniform (SB3's).
    WarmupActions, "value" { Policy = "policy", Uniform = "uniform" }
}
choices! {
    /// HER's "future" goals for step t: achieved goals of steps t … T−1 before their action (the
    /// authors') or after it (SB3's: t+1 … T).
    HerFutureStart, "value" { Current = "current", Next = "next" }
}

/// serde for the orientation crate's names (it has no serde): the name, read with its `FromStr`.
pub(crate) mod by_name {
    use serde::{Deserialize, Deserializer, Serializer};

    pub trait Named: std::str::FromStr + Copy {
        fn name_of(self) -> &'static str;
    }
    impl Named for super::Representation {
        fn name_of(self) -> &'static str {
            self.name()
        }
    }
    impl Named for super::ActionRepresentation {
        fn name_of(self) -> &'static str {
            self.name()
        }
    }
    impl Named for super::ActionMode {
        fn name_of(self) -> &'static str {
            self.name()
        }
    }
    impl Named for super::QuatSign {
        fn name_of(self) -> &'static str {
            self.name()
        }
    }

    pub fn serialize<T: Named, S: Serializer>(value: &T, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(value.name_of())
    }

    pub fn deserialize<'de, T: Named, D: Deserializer<'de>>(deserializer: D) -> Result<T, D::Error>
    where
        T::Err: std::fmt::Display,
    {
        String::deserialize(deserializer)?.parse().map_err(serde::de::Error::custom)
    }
}

/// The fields added within schema 2, each with its default: the behaviour of every job before it.
/// A job file may leave them out (every file written before them does), and a job's identity hashes
/// them only where they differ from it (`Job::identity`; the worker's `settings_id` calls the same code).
pub const OPTIONAL_FIELDS: &[(&str, &str)] = &[
    ("algorithm.matmul_library", "torch"),
    ("algorithm.quat_plus_head", "sigmoid_2z"),
    ("env.action_mode", "rel"),
    ("env.quat_sign", "continuous"),
];

/// The top-level fields a job's identity leaves out: its id, and the names and checkpoint interval,
/// which do not change results.
pub const UNHASHED: &[&str] = &["job_id", "sweep", "variant", "checkpoint"];

/// Version of the job file's schema; the worker reads this one and the older ones (docs/protocol.md).
pub const JOB_SCHEMA_VERSION: u64 = 2;

/// What changed between a schema-1 job and the same settings today: why old results no longer match.
pub const SCHEMA_1_CHANGES: &str = "schema 1 predates the authors' protocol: networks saw achieved_goal too, actor and \
critic shared a minibatch, quat_plus's exploration noise was halved on w, tasks B/C began with uniform actions, \
HER goals started one step later, no evaluation before training, and evaluations ran before that step's training call";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Algorithm {
    pub name: AlgorithmName,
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
    pub target_update: TargetUpdate,
    pub actor_head: ActorHead,
    pub update_precision: Precision,
    /// Fraction of training episodes acted by the task's scripted expert (task C's guidance; 0 = none).
    pub expert_fraction: f64,
    pub network_inputs: NetworkInputs,
    pub minibatches: Minibatches,
    pub noise_space: NoiseSpace,
    pub warmup_actions: WarmupActions,
    pub her_future_start: HerFutureStart,
    pub device: String,
    /// Added within schema 2 with the behaviour before it as its default (`OPTIONAL_FIELDS`).
    #[serde(default)]
    pub quat_plus_head: QuatPlusHead,
    /// Added within schema 2 with the behaviour before it as its default (`OPTIONAL_FIELDS`).
    #[serde(default)]
    pub matmul_library: MatmulLibrary,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Env {
    pub max_angle: f64,
    pub success_threshold: f64,
    pub episode_steps: u64,
    /// Tangent's per-component scale in the `rel` mode (unused by the other actions and modes).
    pub tangent_scale: f64,
    /// The authors' action mode (SPEC §2); added within schema 2, `rel` before (`OPTIONAL_FIELDS`).
    #[serde(with = "by_name", default)]
    pub action_mode: ActionMode,
    /// The state quaternion's sign convention (SPEC §2); added within schema 2, `continuous` before.
    #[serde(with = "by_name", default)]
    pub quat_sign: QuatSign,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Eval {
    pub every: u64,
    pub episodes: u64,
    /// Evaluate the untrained policy at env step 0 (the authors').
    pub at_start: bool,
    /// The evaluation at env step k is of the policy after every training call due at or before k
    /// (the authors'); false: inside the rollout, before the training call at k (schema 1).
    pub after_training: bool,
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
    /// The grid's variant the job belongs to (its folder under the sweep's directory: the values of
    /// the grid's axes, "learning_rate=0.001,action_mode=rel_scale"); empty for a grid without axes.
    /// Like `sweep`, a name: not part of the identity.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub variant: String,
    pub task: Task,
    #[serde(with = "by_name")]
    pub state_repr: Representation,
    #[serde(with = "by_name")]
    pub action_repr: ActionRepresentation,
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
        sweep: &str, task: Task, state_repr: Representation, action_repr: ActionRepresentation, seed: u64, total_steps: u64,
        algorithm: Algorithm, env: Env, eval: Eval, checkpoint: Checkpoint,
    ) -> Job {
        let mut job = Job {
            schema_version: JOB_SCHEMA_VERSION,
            job_id: String::new(),
            sweep: sweep.into(),
            variant: String::new(),
            task,
            state_repr,
            action_repr,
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

    /// Hex digest of the result-relevant settings (all but `sweep`, `variant` and `checkpoint`, with
    /// the schema version), as canonical JSON (keys sorted by serde_json's map).
    pub fn identity(&self) -> String {
        lierl_orientation::identity::job_identity(serde_json::to_value(self).expect("a job serialises"), UNHASHED, OPTIONAL_FIELDS)
    }

    /// Where the job lives under a results directory: task/state/action/seed-N, under its variant's
    /// folder where the grid has axes.
    pub fn key(&self) -> String {
        key_of(&self.variant, self.task.name(), self.state_repr.name(), self.action_repr.name(), self.seed)
    }

    pub fn dir(&self, results: &Path) -> PathBuf {
        results.join(self.key())
    }

    /// A short human label: "direct tangent→quat s0", with "[variant]" after it where there is one.
    pub fn label(&self) -> String {
        let variant = if self.variant.is_empty() { String::new() } else { format!(" [{}]", self.variant) };
        format!("{} {}→{} s{}{variant}", self.task, self.state_repr, self.action_repr, self.seed)
    }
}

/// "variant/task/state/action/seed-N" ("task/…" where the variant is empty).
fn key_of(variant: &str, task: &str, state: &str, action: &str, seed: u64) -> String {
    let prefix = if variant.is_empty() { String::new() } else { format!("{variant}/") };
    format!("{prefix}{task}/{state}/{action}/seed-{seed}")
}

/// The part of a job file every schema has: enough to place and name a job of any version.
#[derive(Debug, Clone, Deserialize)]
pub struct JobHeader {
    pub schema_version: u64,
    pub job_id: String,
    #[serde(default)]
    pub variant: String,
    pub task: String,
    pub state_repr: String,
    pub action_repr: String,
    pub seed: u64,
}

impl JobHeader {
    pub fn key(&self) -> String {
        key_of(&self.variant, &self.task, &self.state_repr, &self.action_repr, self.seed)
    }
}

/// The paper's settings for a task (SPEC §3–4).
pub fn task_defaults(task: Task) -> (u64, Algorithm, Env, Eval) {
    let (total_steps, gamma, max_angle, episode_steps) = match task {
        Task::Direct => (200_000, 0.98, lierl_orientation::direct::PAPER_MAX_ANGLE, lierl_orientation::direct::PAPER_EPISODE_STEPS),
        Task::Arm => (2_000_000, 0.99, 0.1 * PI, 100),
        Task::Pickplace => (10_000_000, 0.99, 0.2 * PI, 100),
    };
    let algorithm = Algorithm {
        name: AlgorithmName::Ddpg,
        n_envs: 32,
        train_freq: 1600,
        gradient_steps: 40,
        learning_starts: 0,
        batch_size: 4096,
        learning_rate: 1e-3,
        tau: 0.05,
        gamma,
        net_arch: vec![256, 256, 256],
        buffer_size: total_steps, // the whole run
        her_n_sampled_goal: 4,
        noise_sigma: 0.2,
        noise_uniform_prob: 0.3,
        td_target_clamp: true,
        grad_clip_norm: 5.0,
        target_update: TargetUpdate::PerTrainCall,
        actor_head: ActorHead::Manifold,
        update_precision: Precision::Float32,
        // Task C's guidance (SPEC §3 C): a fifth of the training episodes acted by the scripted expert.
        expert_fraction: if task.has_expert() { 0.2 } else { 0.0 },
        // Where SB3 and the authors differ, the authors' (SPEC §4–5; docs/protocol.md).
        network_inputs: NetworkInputs::ObservationGoal,
        minibatches: Minibatches::Independent,
        noise_space: NoiseSpace::Env,
        warmup_actions: WarmupActions::Policy,
        her_future_start: HerFutureStart::Current,
        device: "cpu".into(),
        quat_plus_head: QuatPlusHead::Sigmoid2z,
        matmul_library: MatmulLibrary::Torch,
    };
    // The success threshold and the tangent scale are the paper's for every task (SPEC §3).
    let success_threshold = lierl_orientation::direct::PAPER_SUCCESS_THRESHOLD;
    let env = Env {
        max_angle,
        success_threshold,
        episode_steps,
        tangent_scale: lierl_orientation::DEFAULT_TANGENT_SCALE,
        action_mode: ActionMode::Rel,
        quat_sign: QuatSign::Continuous,
    };
    (total_steps, algorithm, env, Eval { every: 6400, episodes: 160, at_start: true, after_training: true })
}

impl Default for QuatPlusHead {
    fn default() -> Self {
        QuatPlusHead::Sigmoid2z
    }
}

impl Default for MatmulLibrary {
    fn default() -> Self {
        MatmulLibrary::Torch
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choices_read_and_write_their_names_and_pad_in_tables() {
        for &name in Task::NAMES {
            let task: Task = name.parse().unwrap();
            assert_eq!(serde_json::to_string(&task).unwrap(), format!("\"{name}\""));
            assert_eq!(serde_json::from_str::<Task>(&format!("\"{name}\"")).unwrap(), task);
        }
        let err = serde_json::from_str::<NoiseSpace>("\"raw\"").unwrap_err().to_string();
        assert!(err.contains("unknown value \"raw\" (known: env, scaled)"), "{err}");
        // `lierl plan` lines its columns up with width specifiers: Display must honour them.
        assert_eq!(format!("{:<10}|{:>8}|{:<8}|", Task::Direct, Representation::Quat, ActionRepresentation::Rm), "direct    |    quat|rm      |");
    }
}
