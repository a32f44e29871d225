//! `lierl status`: what a sweep's results directory says about its jobs — done, running, failed
//! (with the failure's message), interrupted — read from the files alone, so it works for a sweep
//! running now, one that crashed, and one on another machine's shared filesystem.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::store::{self, Failure};

#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum State {
    Done,
    Running,
    Failed,
    /// Started and not finished, with no worker running it now: `lierl run` resumes it.
    Interrupted,
}

#[derive(Debug, Clone, Serialize)]
pub struct JobStatus {
    pub job_id: String,
    pub key: String,
    pub dir: PathBuf,
    pub state: State,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<Failure>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub running: Option<store::Running>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SweepStatus {
    pub name: String,
    pub results: PathBuf,
    pub locked_by: Option<store::LockHolder>,
    pub done: usize,
    pub running: usize,
    pub failed: usize,
    pub interrupted: usize,
    pub jobs: Vec<JobStatus>,
}

/// Every job directory under `root` (see [`store::job_dirs`]).
pub fn job_dirs(root: &Path) -> std::io::Result<Vec<PathBuf>> {
    store::job_dirs(root).map_err(std::io::Error::other)
}

pub fn sweep_status(name: &str, results: &Path) -> std::io::Result<SweepStatus> {
    let locked_by = store::is_locked(results);
    let mut jobs = Vec::new();
    for dir in job_dirs(results)? {
        let Ok(text) = std::fs::read_to_string(dir.join(store::JOB_FILE)) else { continue };
        let Ok(job) = serde_json::from_str::<crate::job::Job>(&text) else { continue };
        let done = std::fs::read_to_string(dir.join(store::DONE_FILE)).is_ok_and(|d| d.trim() == job.job_id);
        let running = store::read_running(&dir);
        let failure: Option<Failure> =
            std::fs::read_to_string(dir.join(store::FAILED_FILE)).ok().and_then(|t| serde_json::from_str(&t).ok());
        let state = if done {
            State::Done
        } else if running.is_some() && locked_by.is_some() {
            State::Running
        } else if failure.is_some() {
            State::Failed
        } else {
            State::Interrupted
        };
        jobs.push(JobStatus {
            job_id: job.job_id.clone(),
            key: job.key(),
            dir: dir.clone(),
            state,
            failure: failure.filter(|_| !done),
            running: running.filter(|_| !done),
        });
    }
    let count = |s: State| jobs.iter().filter(|j| j.state == s).count();
    Ok(SweepStatus {
        name: name.into(),
        results: results.to_owned(),
        locked_by,
        done: count(State::Done),
        running: count(State::Running),
        failed: count(State::Failed),
        interrupted: count(State::Interrupted),
        jobs,
    })
}
