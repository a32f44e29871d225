//! The job file's schema: every field of `job.json` with its type and allowed values — the one
//! statement of them. `grid` checks every job it expands against it ([`check`]); `lierl schema`
//! writes it as JSON for the worker, whose committed copy `python_workers/lierl_worker/job_schema.json`
//! job.py checks every job file against (a test keeps the copy equal to what this module writes),
//! and as the Markdown table of docs/protocol.md's "Allowed values" (a test keeps that equal too).
//!
//! Rules between fields (env-step counts that must be multiples of `n_envs`, `learning_starts`
//! against the first finished episode, the scripted expert's task) are code on both sides: they are
//! not values of one field.

use std::f64::consts::PI;

use serde::Serialize;

use crate::job::{
    ActorHead, AlgorithmName, HerFutureStart, Job, MatmulLibrary, Minibatches, NetworkInputs, NoiseSpace, Precision, QuatPlusHead, TargetUpdate,
    Task, WarmupActions,
};

/// A value the schema does not allow: the field's path and the message, which names the path and what
/// is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct Violation {
    pub path: String,
    pub message: String,
}

/// What one field may hold.
#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Rule {
    /// A whole number in `min ..= max`.
    Integer { min: u64, max: u64 },
    /// A real number in an interval (NaN never is); `interval` is how messages write it.
    Real { min: f64, min_open: bool, max: Option<f64>, max_open: bool, interval: &'static str },
    Boolean,
    /// One of `choices`; `noun` is what messages call a value ("unknown representation").
    Choice { choices: Vec<&'static str>, noun: &'static str },
    /// Any text.
    Text,
    /// A list of `min_len ..= max_len` whole numbers, each in `min ..= max`.
    IntegerList { min_len: usize, max_len: usize, min: u64, max: u64 },
}

#[derive(Debug, Clone, Serialize)]
pub struct Field {
    /// Dotted path in the job file, e.g. `algorithm.tau`.
    pub path: &'static str,
    #[serde(flatten)]
    pub rule: Rule,
    /// For a field added within the schema (`job::OPTIONAL_FIELDS`): the value a job file that
    /// leaves it out means, and which a job's identity does not hash.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub default: Option<&'static str>,
}

/// 10¹² env steps: 100,000 × the paper's task-C budget; past it a count is a typo (or would overflow).
const STEPS: u64 = 1_000_000_000_000;
/// The largest seed numpy takes.
pub const MAX_SEED: u64 = u32::MAX as u64;

fn field(path: &'static str, rule: Rule) -> Field {
    let default = crate::job::OPTIONAL_FIELDS.iter().find(|(p, _)| *p == path).map(|(_, d)| *d);
    Field { path, rule, default }
}

fn int(path: &'static str, min: u64, max: u64) -> Field {
    field(path, Rule::Integer { min, max })
}

fn real(path: &'static str, min: f64, min_open: bool, max: Option<f64>, max_open: bool, interval: &'static str) -> Field {
    field(path, Rule::Real { min, min_open, max, max_open, interval })
}

fn choice(path: &'static str, choices: &[&'static str], noun: &'static str) -> Field {
    field(path, Rule::Choice { choices: choices.to_vec(), noun })
}

fn boolean(path: &'static str) -> Field {
    field(path, Rule::Boolean)
}

fn text(path: &'static str) -> Field {
    field(path, Rule::Text)
}

/// Every field of a job file of the current schema, in the order they are checked (the first
/// that fails is named; `learning_starts` last, since its default derives from fields before it).
pub fn fields() -> Vec<Field> {
    use lierl_orientation::{ACTION_REPRESENTATION_NAMES, REPRESENTATION_NAMES};
    vec![
        int("schema_version", 1, crate::job::JOB_SCHEMA_VERSION),
        text("job_id"),
        text("sweep"),
        // A name, like `sweep` (not hashed); left out of the job files of grids without axes.
        Field { default: Some(""), ..text("variant") },
        choice("task", Task::NAMES, Task::NOUN),
        choice("state_repr", REPRESENTATION_NAMES, "representation"),
        choice("action_repr", ACTION_REPRESENTATION_NAMES, "representation"),
        int("seed", 0, MAX_SEED),
        int("total_steps", 1, STEPS),
        choice("algorithm.name", AlgorithmName::NAMES, AlgorithmName::NOUN),
        int("algorithm.n_envs", 1, 65_536),
        int("algorithm.train_freq", 1, STEPS),
        int("algorithm.gradient_steps", 0, 1_000_000),
        int("algorithm.batch_size", 1, 1 << 24),
        real("algorithm.learning_rate", 0.0, true, None, true, "(0, ∞)"),
        real("algorithm.tau", 0.0, true, Some(1.0), false, "(0, 1]"),
        real("algorithm.gamma", 0.0, true, Some(1.0), true, "(0, 1)"),
        field("algorithm.net_arch", Rule::IntegerList { min_len: 0, max_len: 64, min: 1, max: 1_048_576 }),
        int("algorithm.buffer_size", 1, 10_000_000_000),
        int("algorithm.her_n_sampled_goal", 0, 1_000),
        real("algorithm.noise_sigma", 0.0, false, None, true, "[0, ∞)"),
        real("algorithm.noise_uniform_prob", 0.0, false, Some(1.0), false, "[0, 1]"),
        boolean("algorithm.td_target_clamp"),
        real("algorithm.grad_clip_norm", 0.0, false, None, true, "[0, ∞) (0 disables the clip)"),
        choice("algorithm.target_update", TargetUpdate::NAMES, TargetUpdate::NOUN),
        choice("algorithm.actor_head", ActorHead::NAMES, ActorHead::NOUN),
        choice("algorithm.update_precision", Precision::NAMES, Precision::NOUN),
        real("algorithm.expert_fraction", 0.0, false, Some(1.0), false, "[0, 1]"),
        choice("algorithm.network_inputs", NetworkInputs::NAMES, NetworkInputs::NOUN),
        choice("algorithm.minibatches", Minibatches::NAMES, Minibatches::NOUN),
        choice("algorithm.noise_space", NoiseSpace::NAMES, NoiseSpace::NOUN),
        choice("algorithm.warmup_actions", WarmupActions::NAMES, WarmupActions::NOUN),
        choice("algorithm.her_future_start", HerFutureStart::NAMES, HerFutureStart::NOUN),
        text("algorithm.device"),
        choice("algorithm.quat_plus_head", QuatPlusHead::NAMES, QuatPlusHead::NOUN),
        choice("algorithm.matmul_library", MatmulLibrary::NAMES, MatmulLibrary::NOUN),
        real("env.max_angle", 0.0, true, Some(PI), false, "(0, π]"),
        real("env.success_threshold", 0.0, true, Some(PI), false, "(0, π]"),
        int("env.episode_steps", 1, 100_000_000),
        real("env.tangent_scale", 0.0, true, Some(lierl_orientation::error::MAX_ANGLE_VALUE), false, "(0, 1e12]"),
        choice("env.action_mode", lierl_orientation::ACTION_MODE_NAMES, "action mode"),
        choice("env.quat_sign", lierl_orientation::QUAT_SIGN_NAMES, "quaternion sign convention"),
        int("eval.every", 1, STEPS),
        int("eval.episodes", 1, 100_000_000),
        boolean("eval.at_start"),
        boolean("eval.after_training"),
        int("checkpoint.every", 0, STEPS),
        int("algorithm.learning_starts", 0, STEPS),
    ]
}

/// A field's value as `check` reads it.
#[derive(Debug, Clone, PartialEq)]
pub enum Value<'a> {
    Integer(u64),
    Real(f64),
    Boolean(bool),
    Text(&'a str),
    IntegerList(&'a [u64]),
}

/// The value of `path` in `job` (None for a path the job has not: a test keeps `fields` and this
/// in step with the job's serialised form).
pub fn value<'a>(job: &'a Job, path: &str) -> Option<Value<'a>> {
    use Value::*;
    let (a, e, v) = (&job.algorithm, &job.env, &job.eval);
    Some(match path {
        "schema_version" => Integer(job.schema_version),
        "job_id" => Text(&job.job_id),
        "sweep" => Text(&job.sweep),
        "variant" => Text(&job.variant),
        "task" => Text(job.task.name()),
        "state_repr" => Text(job.state_repr.name()),
        "action_repr" => Text(job.action_repr.name()),
        "seed" => Integer(job.seed),
        "total_steps" => Integer(job.total_steps),
        "algorithm.name" => Text(a.name.name()),
        "algorithm.n_envs" => Integer(a.n_envs),
        "algorithm.train_freq" => Integer(a.train_freq),
        "algorithm.gradient_steps" => Integer(a.gradient_steps),
        "algorithm.learning_starts" => Integer(a.learning_starts),
        "algorithm.batch_size" => Integer(a.batch_size),
        "algorithm.learning_rate" => Real(a.learning_rate),
        "algorithm.tau" => Real(a.tau),
        "algorithm.gamma" => Real(a.gamma),
        "algorithm.net_arch" => IntegerList(&a.net_arch),
        "algorithm.buffer_size" => Integer(a.buffer_size),
        "algorithm.her_n_sampled_goal" => Integer(a.her_n_sampled_goal),
        "algorithm.noise_sigma" => Real(a.noise_sigma),
        "algorithm.noise_uniform_prob" => Real(a.noise_uniform_prob),
        "algorithm.td_target_clamp" => Boolean(a.td_target_clamp),
        "algorithm.grad_clip_norm" => Real(a.grad_clip_norm),
        "algorithm.target_update" => Text(a.target_update.name()),
        "algorithm.actor_head" => Text(a.actor_head.name()),
        "algorithm.update_precision" => Text(a.update_precision.name()),
        "algorithm.expert_fraction" => Real(a.expert_fraction),
        "algorithm.network_inputs" => Text(a.network_inputs.name()),
        "algorithm.minibatches" => Text(a.minibatches.name()),
        "algorithm.noise_space" => Text(a.noise_space.name()),
        "algorithm.warmup_actions" => Text(a.warmup_actions.name()),
        "algorithm.her_future_start" => Text(a.her_future_start.name()),
        "algorithm.device" => Text(&a.device),
        "algorithm.quat_plus_head" => Text(a.quat_plus_head.name()),
        "algorithm.matmul_library" => Text(a.matmul_library.name()),
        "env.max_angle" => Real(e.max_angle),
        "env.success_threshold" => Real(e.success_threshold),
        "env.episode_steps" => Integer(e.episode_steps),
        "env.tangent_scale" => Real(e.tangent_scale),
        "env.action_mode" => Text(e.action_mode.name()),
        "env.quat_sign" => Text(e.quat_sign.name()),
        "eval.every" => Integer(v.every),
        "eval.episodes" => Integer(v.episodes),
        "eval.at_start" => Boolean(v.at_start),
        "eval.after_training" => Boolean(v.after_training),
        "checkpoint.every" => Integer(job.checkpoint.every),
        _ => return None,
    })
}

impl Rule {
    /// Whether `value` is allowed; the message names `path` and what is allowed.
    pub fn check(&self, path: &str, value: &Value) -> Result<(), Violation> {
        let bad = |message: String| Err(Violation { path: path.to_string(), message });
        match (self, value) {
            (Rule::Integer { min, max }, Value::Integer(v)) => {
                if !(min..=max).contains(&v) {
                    return bad(format!("{path} = {v} is out of range ({min} to {max})"));
                }
            }
            (Rule::Real { min, min_open, max, max_open, interval }, Value::Real(v)) => {
                let above = if *min_open { *v > *min } else { *v >= *min };
                let below = match max {
                    Some(m) => if *max_open { *v < *m } else { *v <= *m },
                    None => v.is_finite(),
                };
                if !(above && below) {
                    return bad(format!("{path} = {v} must be in {interval}"));
                }
            }
            (Rule::Choice { choices, noun }, Value::Text(v)) => {
                if !choices.contains(v) {
                    return bad(format!("{path}: unknown {noun} \"{v}\" (known: {})", choices.join(", ")));
                }
            }
            (Rule::IntegerList { min_len, max_len, min, max }, Value::IntegerList(list)) => {
                if !(min_len..=max_len).contains(&&list.len()) {
                    return bad(format!("{path}: {} entries, out of range ({min_len} to {max_len})", list.len()));
                }
                if let Some(w) = list.iter().find(|w| !(min..=max).contains(w)) {
                    return bad(format!("{path}: an entry of {w} is out of range ({min} to {max})"));
                }
            }
            (Rule::Boolean, Value::Boolean(_)) | (Rule::Text, Value::Text(_)) => {}
            (rule, value) => return bad(format!("{path}: {value:?} is not of the schema's type ({rule:?})")),
        }
        Ok(())
    }

    /// The allowed values in words, for the docs.
    pub fn describe(&self) -> String {
        match self {
            Rule::Integer { min, max } => format!("integer, {min} to {max}"),
            Rule::Real { interval, .. } => format!("number in {interval}"),
            Rule::Boolean => "true or false".into(),
            Rule::Choice { choices, .. } => choices.iter().map(|c| format!("`{c}`")).collect::<Vec<_>>().join(", "),
            Rule::Text => "text".into(),
            Rule::IntegerList { min_len, max_len, min, max } => format!("list of {min_len} to {max_len} integers, each {min} to {max}"),
        }
    }
}

/// Check one value against the rule of the field at `path`.
pub fn check_one(path: &str, value: &Value) -> Result<(), Violation> {
    let field = fields().into_iter().find(|f| f.path == path).unwrap_or_else(|| panic!("no schema field {path}"));
    field.rule.check(path, value)
}

/// Check every field of `job` against the schema; the first that fails is named.
pub fn check(job: &Job) -> Result<(), Violation> {
    for field in fields() {
        let value = value(job, field.path).unwrap_or_else(|| panic!("schema field {} has no value in a job", field.path));
        field.rule.check(field.path, &value)?;
    }
    Ok(())
}

/// The paper's settings per task (`job::task_defaults`): what a job file holds when a grid sets
/// nothing, and what the worker's envs take as their defaults when built by hand.
fn paper_defaults() -> serde_json::Value {
    let tasks = Task::ALL.iter().map(|&task| {
        let (total_steps, algorithm, env, eval) = crate::job::task_defaults(task);
        let value = serde_json::json!({ "total_steps": total_steps, "algorithm": algorithm, "env": env, "eval": eval });
        (task.name().to_string(), value)
    });
    serde_json::Value::Object(tasks.collect())
}

/// The schema as the worker reads it (python_workers/lierl_worker/job_schema.json).
pub fn json() -> String {
    let value = serde_json::json!({
        "about": "The job file's fields and their allowed values, written by `lierl schema` from src/schema.rs \
                  (the owner); lierl_worker/job.py checks job files against it. `contract`: the files the worker \
                  writes, their columns and its exit codes (src/contract.rs). Do not edit: regenerate.",
        "schema_version": crate::job::JOB_SCHEMA_VERSION,
        "fields": fields(),
        "paper_defaults": paper_defaults(),
        "contract": crate::contract::json(),
    });
    serde_json::to_string_pretty(&value).expect("serialises") + "\n"
}

/// The "Allowed values" table of docs/protocol.md.
pub fn markdown() -> String {
    let mut md = String::from("| field | allowed |\n|---|---|\n");
    for f in fields() {
        let default = match f.default {
            Some("") => " (may be left out: empty)".to_string(),
            Some(d) => format!(" (may be left out: `{d}`)"),
            None => String::new(),
        };
        md.push_str(&format!("| `{}` | {}{default} |\n", f.path, f.rule.describe()));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leaves(value: &serde_json::Value, prefix: &str, out: &mut Vec<String>) {
        match value.as_object() {
            Some(map) => {
                for (k, v) in map {
                    let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    leaves(v, &path, out);
                }
            }
            None => out.push(prefix.to_string()),
        }
    }

    fn some_job() -> Job {
        let source = "name = \"s\"\nstate_reprs = [\"tangent\"]\naction_reprs = [\"tangent\"]\n[[tasks]]\nname = \"direct\"\n";
        crate::grid::Grid::parse(std::path::Path::new("s.toml"), source.to_string())
            .expect("a valid grid")
            .jobs
            .remove(0)
    }

    #[test]
    fn every_field_of_a_job_file_has_exactly_one_rule() {
        let mut job = some_job();
        job.variant = "learning_rate=0.001".into(); // written only where the grid has axes
        let mut paths = Vec::new();
        leaves(&serde_json::to_value(&job).unwrap(), "", &mut paths);
        let mut ruled: Vec<String> = fields().iter().map(|f| f.path.to_string()).collect();
        paths.sort();
        ruled.sort();
        assert_eq!(paths, ruled, "the job file's fields and the schema's");
        for f in fields() {
            assert!(value(&job, f.path).is_some(), "{} has no value", f.path);
        }
        check(&job).expect("the paper's defaults pass the schema");
    }

    #[test]
    fn rules_refuse_what_is_outside_them() {
        let interval = Rule::Real { min: 0.0, min_open: true, max: Some(1.0), max_open: false, interval: "(0, 1]" };
        assert!(interval.check("t", &Value::Real(1.0)).is_ok());
        assert_eq!(interval.check("t", &Value::Real(0.0)).unwrap_err().to_string(), "t = 0 must be in (0, 1]");
        assert!(interval.check("t", &Value::Real(f64::NAN)).is_err());
        let open = Rule::Real { min: 0.0, min_open: true, max: None, max_open: true, interval: "(0, ∞)" };
        assert!(open.check("r", &Value::Real(f64::INFINITY)).is_err());
        let list = Rule::IntegerList { min_len: 0, max_len: 2, min: 1, max: 9 };
        assert!(list.check("n", &Value::IntegerList(&[1, 2, 3])).unwrap_err().message.contains("3 entries"));
        assert!(list.check("n", &Value::IntegerList(&[0])).unwrap_err().message.contains("an entry of 0"));
    }
}
