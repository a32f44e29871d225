//! The worker contract, stated once: the files a worker writes into its job's directory (their
//! names and their columns, in order), how it ends (exit codes), and what lierl writes beside them.
//! `lierl schema` puts it into python_workers/lierl_worker/job_schema.json ("contract"), which the
//! worker (`lierl_worker.contract`) and the fake worker of the tests read: neither writes a column
//! name or an exit code of its own. docs/protocol.md describes each column.

/// The job file lierl writes and the worker reads.
pub const JOB_FILE: &str = "job.json";
/// One row per evaluation, as they happen.
pub const EVAL_FILE: &str = "eval.csv";
/// The run's totals: one row.
pub const SUMMARY_FILE: &str = "summary.csv";
/// The totals with the machine and the code that ran (JSON).
pub const RESULT_FILE: &str = "result.json";
/// One row per training call: the update's diagnostics (jobs from before it have none).
pub const TRAIN_FILE: &str = "train.csv";
/// Written last: the job id. A job is finished when it holds its id (`store::finished`).
pub const DONE_FILE: &str = "DONE";

pub const EVAL_COLUMNS: [&str; 11] = [
    "job_id", "task", "state_repr", "action_repr", "seed", "env_steps", "updates", "success_rate", "mean_reward",
    "mean_final_angle", "wall_seconds",
];
pub const SUMMARY_COLUMNS: [&str; 18] = [
    "schema_version", "job_id", "sweep", "task", "state_repr", "action_repr", "seed", "total_steps", "evaluations",
    "final_success_rate", "final_mean_reward", "final_mean_final_angle", "train_seconds", "rollout_seconds",
    "eval_seconds", "checkpoint_seconds", "wall_seconds", "torch_threads",
];
/// The diagnostics of a training call, each a mean over its gradient steps (docs/protocol.md).
pub const DIAGNOSTICS: [&str; 7] =
    ["critic_loss", "actor_loss", "q_mean", "action_abs_mean", "action_saturated", "critic_grad_norm", "actor_grad_norm"];
pub const TRAIN_KEYS: [&str; 3] = ["job_id", "env_steps", "updates"];

/// train.csv's columns: the keys, then the diagnostics.
pub fn train_columns() -> Vec<&'static str> {
    TRAIN_KEYS.iter().chain(DIAGNOSTICS.iter()).copied().collect()
}

/// The version of the metrics files' layout (summary.csv's `schema_version`).
pub const METRICS_SCHEMA_VERSION: u64 = 2;

/// The worker's exit codes: finished; the job file refused (not retried); stopped on request after a
/// checkpoint (EX_TEMPFAIL: the same job, run again, continues; Slurm's array task requeues itself on it).
/// Anything else is a crash (retried `--retries` times).
pub const EXIT_DONE: i32 = 0;
pub const EXIT_BAD_JOB: i32 = 2;
pub const EXIT_INTERRUPTED: i32 = 75;

/// The contract as the worker reads it.
/// Each task's network sizes as lierl's estimates count them (`job::Task`): the envs' spaces are checked
/// against these (python_workers/tests/test_envs.py), so an env that grows an observation fails a test
/// rather than the estimates drifting.
fn tasks() -> serde_json::Value {
    let tasks = crate::job::Task::ALL.iter().map(|&task| {
        let (orientations, other) = task.network_input_parts();
        let value = serde_json::json!({
            "network_inputs": { "orientations": orientations, "other": other },
            "extra_actions": task.extra_actions(),
            "has_expert": task.has_expert(),
        });
        (task.name().to_string(), value)
    });
    serde_json::Value::Object(tasks.collect())
}

pub fn json() -> serde_json::Value {
    serde_json::json!({
        "files": {
            "job": JOB_FILE, "eval": EVAL_FILE, "summary": SUMMARY_FILE, "result": RESULT_FILE,
            "train": TRAIN_FILE, "done": DONE_FILE,
        },
        "columns": {
            EVAL_FILE: EVAL_COLUMNS,
            SUMMARY_FILE: SUMMARY_COLUMNS,
            TRAIN_FILE: train_columns(),
        },
        "diagnostics": DIAGNOSTICS,
        "metrics_schema_version": METRICS_SCHEMA_VERSION,
        "exit": { "done": EXIT_DONE, "bad_job": EXIT_BAD_JOB, "interrupted": EXIT_INTERRUPTED },
        "tasks": tasks(),
        "identity": { "unhashed": crate::job::UNHASHED },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every number a worker writes is checked by the finished rule as the number it is (a new column
    /// is typed here, or `store::finished` would take any text in it).
    #[test]
    fn every_metrics_column_is_text_or_a_checked_number() {
        let text = ["job_id", "sweep", "task", "state_repr", "action_repr"];
        for column in EVAL_COLUMNS.iter().chain(SUMMARY_COLUMNS.iter()) {
            assert!(
                text.contains(column) || crate::store::INT_COLUMNS.contains(column) || crate::store::FLOAT_COLUMNS.contains(column),
                "{column}: neither text nor one of store's INT_COLUMNS and FLOAT_COLUMNS"
            );
        }
        assert_eq!(train_columns().len(), TRAIN_KEYS.len() + DIAGNOSTICS.len());
        let value = json();
        assert_eq!(value["exit"]["interrupted"], 75);
        assert_eq!(value["columns"]["eval.csv"].as_array().unwrap().len(), EVAL_COLUMNS.len());
    }
}
