//! The one finished rule (`finished`): a job directory's `DONE` of its `job.json`'s id, that job file's
//! settings hashing to it, and sound, mutually consistent metrics of that job — and the one reader of
//! the worker's metrics CSV files (`read_table`).

use std::fs;
use std::io;
use std::path::Path;


use super::*;
use crate::job::Job;

/// Whether a job directory holds a finished result: the one rule that `run`, `plan`, `status` and
/// `report` all apply.
#[derive(Debug, Clone, PartialEq)]
pub enum Finished {
    /// No `DONE` (or one of another job than `job.json` names: a stale marker): not finished.
    No,
    /// `DONE` holds this job id, and the metrics are sound.
    Done(String),
    /// `DONE` is there but the metrics are not: what is wrong, naming the file.
    Damaged(String),
}

/// The metrics files' whole-number columns: the report reads them as integers, so a finished
/// job's must be ("64.0" is not a step count).
pub const INT_COLUMNS: [&str; 7] = ["schema_version", "seed", "env_steps", "updates", "total_steps", "evaluations", "torch_threads"];
/// The metrics files' real-number columns: finite numbers in a finished job (the report reads them
/// as floats; one odd value would stop it reading any job).
pub const FLOAT_COLUMNS: [&str; 11] = [
    "success_rate", "mean_reward", "mean_final_angle", "wall_seconds", "final_success_rate", "final_mean_reward",
    "final_mean_final_angle", "train_seconds", "rollout_seconds", "eval_seconds", "checkpoint_seconds",
];
/// The columns that are fractions of episodes, so in [0, 1].
const RATES: [&str; 2] = ["success_rate", "final_success_rate"];

/// Apply the finished rule to `dir`: `DONE` holding the id of `job.json`, the job file sound (valid
/// JSON; of this lierl's job schema, its settings hashing to its id: a hand-edited file does not
/// stand as the result of settings that did not run), and every metrics file present, readable and of this job: result.json valid JSON of
/// this job id; eval.csv and summary.csv with a job_id column, at least one data row, every row of
/// this job id, as many fields as the header, finite numbers where numbers belong (success rates in
/// [0, 1]); and the two agreeing: as many evaluations as summary.csv counts, in increasing env steps,
/// the last at its total steps and with its final numbers (a truncated eval.csv is not a result).
pub fn finished(dir: &Path) -> Finished {
    let Ok(done) = fs::read_to_string(dir.join(DONE_FILE)) else { return Finished::No };
    let id = done.trim().to_string();
    let text = match fs::read_to_string(dir.join(JOB_FILE)) {
        Ok(text) => text,
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            return Finished::Damaged(format!("{JOB_FILE} is missing (`lierl run` of its grid restores it)"))
        }
        Err(e) => return Finished::Damaged(format!("{JOB_FILE} cannot be read: {e}")),
    };
    let Ok(value) = serde_json::from_str::<serde_json::Value>(&text) else {
        return Finished::Damaged(format!("{JOB_FILE} is not valid JSON"));
    };
    if value.get("job_id").and_then(|v| v.as_str()) != Some(id.as_str()) {
        return Finished::No; // a marker left by other settings: this job has not run
    }

    // A job file of another job schema was hashed by another lierl: taken as written.
    let schema = value.get("schema_version").and_then(|v| v.as_u64());
    match serde_json::from_value::<Job>(value).map_err(|e| e.to_string()) {
        _ if schema != Some(crate::job::JOB_SCHEMA_VERSION) => {}
        Err(e) => return Finished::Damaged(format!("{JOB_FILE} does not read as a job: {e}")),
        Ok(job) if job.identity() != id => {
            return Finished::Damaged(format!(
                "{JOB_FILE}'s settings were changed after lierl wrote it (they hash to {}, not to its job_id {id})",
                job.identity()
            ))
        }
        Ok(_) => {}
    }
    match metrics_problem(dir, &id) {
        None => Finished::Done(id),
        Some(problem) => Finished::Damaged(problem),
    }
}

/// What is wrong with a job's metrics file, in words (the file named).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct MetricsProblem(pub String);

/// A metrics CSV file (eval.csv, summary.csv) read and checked as the finished rule reads it: its
/// header and rows. [`read_table`] is the one reader of the worker's CSV files.
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// The number of data rows (at least one).
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Never: a table without data rows is refused by [`read_table`].
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The number in `row`'s column `name` (checked finite by `read_table`).
    pub fn number(&self, row: usize, name: &str) -> Option<f64> {
        self.rows.get(row)?.get(self.column(name)?)?.parse().ok()
    }

    /// Column `name` as numbers, a row each; empty where the column is absent.
    pub fn numbers(&self, name: &str) -> Vec<f64> {
        (0..self.rows.len()).filter_map(|r| self.number(r, name)).collect()
    }
}

/// Reads metrics file `name` of job `id` in `dir`: every row of that job, typed columns parsed, rates in
/// [0, 1]; the problem in words otherwise.
pub fn read_table(dir: &Path, name: &str, id: &str) -> Result<Table, MetricsProblem> {
    table_of(dir, name, id).map_err(MetricsProblem)
}

fn table_of(dir: &Path, name: &str, id: &str) -> Result<Table, String> {
    let text = match fs::read(dir.join(name)) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Err(format!("{name} is missing")),
        Err(e) => return Err(format!("{name} cannot be read: {e}")),
        Ok(bytes) if bytes.is_empty() => return Err(format!("{name} is empty")),
        Ok(bytes) => String::from_utf8(bytes).map_err(|_| format!("{name} is not UTF-8 text"))?,
    };
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or_default().split(',').map(str::to_string).collect();
    let id_column = header.iter().position(|h| h == "job_id").ok_or_else(|| format!("{name} has no job_id column"))?;
    let typed = |list: &[&str]| -> Vec<usize> { header.iter().enumerate().filter(|(_, h)| list.contains(&h.as_str())).map(|(i, _)| i).collect() };
    let (integers, numeric) = (typed(&INT_COLUMNS), typed(&FLOAT_COLUMNS));
    let mut rows = Vec::new();
    for (k, line) in lines.enumerate() {
        let fields: Vec<String> = line.split(',').map(str::to_string).collect();
        let at = || format!("{name} line {}", k + 2);
        if fields.len() != header.len() {
            return Err(format!("{}: {} fields, the header has {}", at(), fields.len(), header.len()));
        }
        if fields[id_column] != id {
            return Err(format!("{}: a row of job {}, not {id}", at(), fields[id_column]));
        }
        if let Some(&i) = integers.iter().find(|&&i| fields[i].parse::<i64>().is_err()) {
            return Err(format!("{}: {} = {:?} is not a whole number", at(), header[i], fields[i]));
        }
        for &i in &numeric {
            match fields[i].parse::<f64>() {
                Ok(x) if x.is_finite() => {
                    if RATES.contains(&header[i].as_str()) && !(0.0..=1.0).contains(&x) {
                        return Err(format!("{}: {} = {x} is not a rate in [0, 1]", at(), header[i]));
                    }
                }
                Ok(_) => return Err(format!("{}: {} = {:?} is not a finite number", at(), header[i], fields[i])),
                Err(_) => return Err(format!("{}: {} = {:?} is not a number", at(), header[i], fields[i])),
            }
        }
        rows.push(fields);
    }
    if rows.is_empty() {
        return Err(format!("{name} has no data rows"));
    }
    Ok(Table { header, rows })
}

pub(super) fn metrics_problem(dir: &Path, id: &str) -> Option<String> {
    let tables = (table_of(dir, RESULT_FILES[0], id), table_of(dir, RESULT_FILES[1], id));
    let (eval, summary) = match tables {
        (Err(problem), _) | (_, Err(problem)) => return Some(problem),
        (Ok(eval), Ok(summary)) => (eval, summary),
    };
    let result = RESULT_FILES[2];
    match fs::read(dir.join(result)) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Some(format!("{result} is missing")),
        Err(e) => return Some(format!("{result} cannot be read: {e}")),
        Ok(bytes) => match serde_json::from_slice::<serde_json::Value>(&bytes) {
            Err(_) => return Some(format!("{result} is not valid JSON")),
            Ok(v) => match v.get("job_id").and_then(|j| j.as_str()) {
                Some(other) if other != id => return Some(format!("{result} is of job {other}, not {id}")),
                _ => {}
            },
        },
    }
    // eval.csv against summary.csv: the evaluations summary.csv counts, ending where the run ended.
    let steps: Vec<f64> = (0..eval.rows.len()).filter_map(|r| eval.number(r, "env_steps")).collect();
    if let Some(k) = steps.windows(2).position(|w| w[1] <= w[0]) {
        return Some(format!("eval.csv line {}: env_steps {} does not follow {}", k + 3, steps[k + 1], steps[k]));
    }
    let last = eval.rows.len() - 1;
    if let Some(count) = summary.number(0, "evaluations") {
        if count != eval.rows.len() as f64 {
            return Some(format!("eval.csv has {} evaluations, summary.csv counts {count} (a truncated eval.csv?)", eval.rows.len()));
        }
    }
    if let (Some(total), Some(&end)) = (summary.number(0, "total_steps"), steps.last()) {
        if end != total {
            return Some(format!("eval.csv ends at {end} env steps, summary.csv's run at {total} (a truncated eval.csv?)"));
        }
    }
    for (column, final_column) in [("success_rate", "final_success_rate"), ("mean_reward", "final_mean_reward")] {
        if let (Some(x), Some(y)) = (eval.number(last, column), summary.number(0, final_column)) {
            if x != y {
                return Some(format!("eval.csv's last {column} is {x}, summary.csv's {final_column} {y}"));
            }
        }
    }
    None
}
