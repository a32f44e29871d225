//! The results store: a directory per job, keyed task/state/action/seed-N under the sweep's results
//! directory, and the state of each job read from it.
//!
//! A job directory holds `job.json` (written before the worker starts), the worker's metrics
//! (`eval.csv`, `summary.csv`, `result.json`), its logs, and `DONE`, which the worker writes last:
//! only a `DONE` holding the job's id counts as finished. Files are written to a temporary name and
//! renamed, so a crash never leaves one half-written.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::grid::Grid;
use crate::job::Job;

pub const JOB_FILE: &str = "job.json";
pub const DONE_FILE: &str = "DONE";
pub const FAILED_FILE: &str = "FAILED.json";
pub const SWEEP_FILE: &str = "sweep.json";

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error(
        "{dir} holds a job with other settings (id {found}, the grid now gives {expected}); nothing was \
         changed. Keep those results by giving this sweep another name or --results DIR, or delete that \
         directory to run the new settings there"
    )]
    Conflict { dir: PathBuf, found: String, expected: String },
    #[error("{path} is not a valid job file: {message}")]
    Corrupt { path: PathBuf, message: String },
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> StoreError + '_ {
    move |source| StoreError::Io { path: path.to_owned(), source }
}

/// Why an earlier attempt failed, kept beside the job.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Failure {
    pub job_id: String,
    pub attempts: u32,
    pub exit: String,
    pub stderr_tail: String,
}

#[derive(Debug, Clone)]
pub enum JobState {
    /// Nothing on disk yet.
    New,
    /// Started before but not finished (interrupted, or failed earlier).
    Partial { failure: Option<Failure> },
    Done,
}

pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), StoreError> {
    let tmp = path.with_extension("tmp");
    fs::write(&tmp, contents).map_err(io_err(&tmp))?;
    fs::rename(&tmp, path).map_err(io_err(path))
}

pub fn state_of(job: &Job, results: &Path) -> Result<JobState, StoreError> {
    let dir = job.dir(results);
    let job_file = dir.join(JOB_FILE);
    let text = match fs::read_to_string(&job_file) {
        Ok(text) => text,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(JobState::New),
        Err(e) => return Err(StoreError::Io { path: job_file, source: e }),
    };
    let on_disk: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| StoreError::Corrupt { path: job_file.clone(), message: e.to_string() })?;
    let found = on_disk.get("job_id").and_then(|v| v.as_str()).unwrap_or("").to_string();
    if found != job.job_id {
        return Err(StoreError::Conflict { dir, found, expected: job.job_id.clone() });
    }
    match fs::read_to_string(dir.join(DONE_FILE)) {
        Ok(done) if done.trim() == job.job_id => return Ok(JobState::Done),
        _ => {}
    }
    let failure = fs::read_to_string(dir.join(FAILED_FILE)).ok().and_then(|t| serde_json::from_str(&t).ok());
    Ok(JobState::Partial { failure })
}

/// Create the job's directory and write its job file (unchanged if it is already there).
pub fn prepare(job: &Job, results: &Path) -> Result<PathBuf, StoreError> {
    let dir = job.dir(results);
    fs::create_dir_all(&dir).map_err(io_err(&dir))?;
    let path = dir.join(JOB_FILE);
    if !path.exists() {
        let text = serde_json::to_string_pretty(job).expect("a job serialises") + "\n";
        write_atomic(&path, text.as_bytes())?;
    }
    Ok(path)
}

pub fn record_failure(job: &Job, results: &Path, failure: &Failure) -> Result<(), StoreError> {
    let text = serde_json::to_string_pretty(failure).expect("a failure serialises") + "\n";
    write_atomic(&job.dir(results).join(FAILED_FILE), text.as_bytes())
}

pub fn clear_failure(job: &Job, results: &Path) {
    let _ = fs::remove_file(job.dir(results).join(FAILED_FILE));
}

/// The sweep's own record in its results directory: its name and the grid file that made it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepRecord {
    pub name: String,
    pub grid: PathBuf,
    pub lierl_version: String,
}

pub fn write_sweep(grid: &Grid) -> Result<(), StoreError> {
    fs::create_dir_all(&grid.results).map_err(io_err(&grid.results))?;
    let record = SweepRecord {
        name: grid.name.clone(),
        grid: grid.path.clone(),
        lierl_version: env!("CARGO_PKG_VERSION").into(),
    };
    let text = serde_json::to_string_pretty(&record).expect("a record serialises") + "\n";
    write_atomic(&grid.results.join(SWEEP_FILE), text.as_bytes())?;
    write_atomic(&grid.results.join("grid.toml"), grid.source.as_bytes())
}

pub fn read_sweep(dir: &Path) -> Option<SweepRecord> {
    serde_json::from_str(&fs::read_to_string(dir.join(SWEEP_FILE)).ok()?).ok()
}

/// Every finished job directory under `root` (any depth), sorted.
pub fn finished_job_dirs(root: &Path) -> Result<Vec<PathBuf>, StoreError> {
    let mut found = Vec::new();
    let mut stack = vec![root.to_owned()];
    while let Some(dir) = stack.pop() {
        let entries = fs::read_dir(&dir).map_err(io_err(&dir))?;
        for entry in entries {
            let entry = entry.map_err(io_err(&dir))?;
            let path = entry.path();
            if entry.file_type().map_err(io_err(&path))?.is_dir() {
                stack.push(path);
            } else if path.file_name().is_some_and(|n| n == DONE_FILE) {
                found.push(dir.clone());
            }
        }
    }
    found.sort();
    Ok(found)
}
