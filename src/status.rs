//! `lierl status`: what a sweep's results directory says about its jobs — done, running, failed
//! (with the failure's message), interrupted — read from the files alone, so it works for a sweep
//! running now, one that crashed, and one on another machine's shared filesystem. For a sweep
//! submitted to Slurm it adds what `squeue` says (pending with the reason, running) and, where the
//! cluster keeps accounting, how the tasks that left the queue ended (`sacct`).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::text::thousands;
use crate::store::{self, Failure};

#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum State {
    Done,
    Running,
    /// Waiting in Slurm's queue (`slurm.reason` says why).
    Pending,
    Failed,
    /// Started and not finished, with no worker running it now: `lierl run` resumes it.
    Interrupted,
    /// Its files break the finished rule (`store::finished`): `problem` says how.
    Damaged,
}

#[derive(Debug, Clone, Serialize)]
pub struct JobStatus {
    pub job_id: String,
    pub key: String,
    pub dir: PathBuf,
    pub state: State,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<Failure>,
    /// What is wrong with a damaged job's files.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub problem: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub running: Option<store::Running>,
    /// The Slurm array task running or holding this job, while it is in Slurm's queue.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slurm: Option<crate::backend::TaskState>,
    /// How its last Slurm task ended (sacct), for a job that left the queue unfinished.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slurm_end: Option<String>,
    /// How far an unfinished job has come (running or interrupted).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub progress: Option<Progress>,
}

/// An unfinished job's progress, from its files: the last evaluation row and the newest checkpoint.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Progress {
    pub total_steps: Option<u64>,
    /// The last evaluation's env steps and success rate (eval.csv's last row).
    pub evaluated_steps: Option<u64>,
    pub success_rate: Option<f64>,
    /// The env steps of the newest complete checkpoint: where `lierl run` resumes it (the worker's
    /// layout, `checkpoint/step-<env steps>/`); None: it starts over.
    pub checkpoint_steps: Option<u64>,
    /// Its pace so far, in wall seconds per env step: between its first and last evaluation rows
    /// (their `wall_seconds`, which run on across resumes), so the start-up before the first
    /// evaluation is left out. None before two evaluations, or without the column.
    pub seconds_per_step: Option<f64>,
}

impl Progress {
    fn read(dir: &Path) -> Progress {
        let total_steps = std::fs::read_to_string(dir.join(store::JOB_FILE))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["total_steps"].as_u64());
        let (mut evaluated_steps, mut success_rate, mut seconds_per_step) = (None, None, None);
        if let Ok(text) = std::fs::read_to_string(dir.join("eval.csv")) {
            let mut lines = text.lines();
            let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
            let column = |name: &str| header.iter().position(|h| *h == name);
            // The whole rows (a row torn by a kill has fewer fields); the last one says where it is.
            let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect::<Vec<_>>()).filter(|r| r.len() == header.len()).collect();
            if let (Some(row), Some(steps), Some(rate)) = (rows.last(), column("env_steps"), column("success_rate")) {
                evaluated_steps = row[steps].parse().ok();
                success_rate = row[rate].parse().ok();
                let point = |r: &Vec<&str>| -> Option<(f64, f64)> { Some((r[steps].parse().ok()?, r[column("wall_seconds")?].parse().ok()?)) };
                if let (Some((s0, w0)), Some((s1, w1))) = (rows.first().and_then(point), point(row)) {
                    seconds_per_step = (s1 > s0 && w1 >= w0).then(|| (w1 - w0) / (s1 - s0));
                }
            }
        }
        let checkpoint_steps = std::fs::read_dir(dir.join("checkpoint"))
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.path().is_dir())
            .filter_map(|e| e.file_name().to_str()?.strip_prefix("step-")?.parse::<u64>().ok())
            .max();
        Progress { total_steps, evaluated_steps, success_rate, checkpoint_steps, seconds_per_step }
    }

    /// "at 51,200 of 200,000 env steps (success rate 0.969)".
    fn at(&self) -> String {
        let Some(steps) = self.evaluated_steps else { return "no evaluation yet".into() };
        let total = self.total_steps.map(|t| format!(" of {}", thousands(t))).unwrap_or_default();
        let rate = self.success_rate.map(|r| format!(" (success rate {r:.3})")).unwrap_or_default();
        format!("evaluated at {}{total} env steps{rate}", thousands(steps))
    }

    /// A running job's time to its last step at its pace so far: "~12.5 min left at its pace so far".
    fn left(&self) -> Option<String> {
        let left = self.total_steps?.saturating_sub(self.evaluated_steps?) as f64 * self.seconds_per_step?;
        Some(format!("~{} left at its pace so far", crate::text::human(left)))
    }

    /// Where `lierl run` picks it up again.
    fn resumes(&self) -> String {
        match self.checkpoint_steps {
            Some(steps) => format!("resumes from its checkpoint at {} env steps", thousands(steps)),
            None => "no checkpoint: it starts over".into(),
        }
    }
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
    pub pending: usize,
    pub damaged: usize,
    /// What the Slurm part of the status rests on, or why it is missing.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slurm_note: Option<String>,
    pub jobs: Vec<JobStatus>,
}

/// Every job directory under `root` (see [`store::job_dirs`]).
pub fn job_dirs(root: &Path) -> std::io::Result<Vec<PathBuf>> {
    store::job_dirs(root).map_err(std::io::Error::other)
}

pub fn sweep_status(name: &str, results: &Path) -> std::io::Result<SweepStatus> {
    let locked_by = store::is_locked(results);
    // What the backend the sweep ran on holds (a local sweep: nothing beyond the files).
    let backend = crate::backend::create(crate::backend::of_results(results), &Default::default());
    let (queue, ended, slurm_note) = match backend.held(results) {
        Ok(queue) => {
            let ended = backend.ended(results);
            let note = backend.status_note(ended.is_some());
            (queue, ended.unwrap_or_default(), note)
        }
        Err(e) => (Default::default(), Default::default(), Some(format!("{} state unavailable ({e}); states from the results directory only", backend.name()))),
    };
    let mut jobs = Vec::new();
    for dir in job_dirs(results)? {
        if !dir.is_dir() {
            continue; // removed since it was listed (set aside by a concurrent `lierl run`)
        }
        // The job file names the job; one that cannot be read leaves the directory's own name and
        // the finished rule's verdict on it (every job directory is listed: none goes missing).
        let text = std::fs::read_to_string(dir.join(store::JOB_FILE));
        let header = text.as_ref().ok().and_then(|t| serde_json::from_str::<crate::job::JobHeader>(t).ok());
        let verdict = match store::misplaced(&dir) {
            Some(problem) => store::Finished::Damaged(problem),
            None => store::finished(&dir),
        };
        let problem = match (&verdict, &header, &text) {
            (store::Finished::Damaged(problem), _, _) => Some(problem.clone()),
            (_, None, Err(e)) => Some(format!("{} cannot be read: {e}", store::JOB_FILE)),
            (_, None, Ok(_)) => Some(format!("{} is not a valid job file", store::JOB_FILE)),
            _ => None,
        };
        let (job_id, key) = match &header {
            Some(h) => (h.job_id.clone(), h.key()),
            None => (
                std::fs::read_to_string(dir.join(store::DONE_FILE)).map(|t| t.trim().to_string()).unwrap_or_else(|_| "?".into()),
                dir.strip_prefix(results).unwrap_or(&dir).display().to_string(),
            ),
        };
        let done = problem.is_none() && verdict == store::Finished::Done(job_id.clone());
        let running = store::read_running(&dir);
        let failure: Option<Failure> =
            std::fs::read_to_string(dir.join(store::FAILED_FILE)).ok().and_then(|t| serde_json::from_str(&t).ok());
        let slurm = queue.get(&job_id).filter(|_| !done).cloned();
        let progress = (!done && problem.is_none()).then(|| Progress::read(&dir));
        let state = if done {
            State::Done
        } else if let Some(task) = &slurm {
            if task.state == "RUNNING" || task.state == "COMPLETING" { State::Running } else { State::Pending }
        } else if running.is_some() && locked_by.is_some() {
            State::Running
        } else if problem.is_some() {
            State::Damaged
        } else if failure.is_some() {
            State::Failed
        } else {
            State::Interrupted
        };
        jobs.push(JobStatus {
            job_id: job_id.clone(),
            key,
            dir: dir.clone(),
            state,
            failure: failure.filter(|_| !done),
            problem: problem.filter(|_| !done),
            running: running.filter(|_| !done && slurm.is_none()),
            slurm_end: ended.get(&job_id).filter(|_| !done && slurm.is_none()).cloned(),
            slurm,
            progress,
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
        pending: count(State::Pending),
        damaged: count(State::Damaged),
        slurm_note,
        jobs,
    })
}

/// What `lierl status` prints for `sweeps`: a line per sweep, then one per job that is not done.
pub fn describe(sweeps: &[SweepStatus]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    for sweep in sweeps {
        let running = match &sweep.locked_by {
            Some(h) => format!("; `lierl run` is running (pid {} on {}, since {})", h.pid, h.host, h.since),
            None => String::new(),
        };
        let pending = if sweep.pending > 0 { format!(", {} pending", sweep.pending) } else { String::new() };
        let damaged = if sweep.damaged > 0 { format!(", {} damaged", sweep.damaged) } else { String::new() };
        writeln!(out,
            "sweep {} in {}: {} done, {} running{pending}, {} failed, {} interrupted{damaged}{running}",
            sweep.name, sweep.results.display(), sweep.done, sweep.running, sweep.failed, sweep.interrupted
        )
        .unwrap();
        if let Some(note) = &sweep.slurm_note {
            writeln!(out, "  ({note})").unwrap();
        }
        // A grid with axes: the counts per variant (its folder), in the grid's order.
        let variants = store::load_sweep(&sweep.results).ok().flatten().map(|r| r.variants).unwrap_or_default();
        let width = variants.iter().map(|v| v.chars().count()).max().unwrap_or(0);
        for v in &variants {
            let of: Vec<&JobStatus> = sweep.jobs.iter().filter(|j| j.key.starts_with(&format!("{v}/"))).collect();
            let count = |s: State| of.iter().filter(|j| j.state == s).count();
            let mut parts = vec![format!("{} done", count(State::Done))];
            for (state, word) in [(State::Running, "running"), (State::Pending, "pending"), (State::Failed, "failed"), (State::Interrupted, "interrupted"), (State::Damaged, "damaged")] {
                if count(state.clone()) > 0 {
                    parts.push(format!("{} {word}", count(state)));
                }
            }
            writeln!(out, "  {v:<width$}  {}", parts.join(", ")).unwrap();
        }
        for job in &sweep.jobs {
            match job.state {
                State::Running | State::Pending if job.slurm.is_some() => {
                    let t = job.slurm.as_ref().expect("slurm");
                    let why = if t.reason != "None" { format!(" ({})", t.reason) } else { String::new() };
                    let word = if job.state == State::Running { "running" } else { "pending" };
                    writeln!(out, "  {word:<12} {} [{}] Slurm task {} {}{why}", job.key, job.job_id, t.slurm_id, t.state).unwrap();
                }
                State::Pending => writeln!(out, "  pending      {} [{}]", job.key, job.job_id).unwrap(),
                State::Running => {
                    let r = job.running.as_ref().expect("running");
                    let at = job.progress.as_ref().map(|p| format!(", {}{}", p.at(), p.left().map(|l| format!(", {l}")).unwrap_or_default())).unwrap_or_default();
                    writeln!(out, "  running      {} [{}] pid {} on cores {:?} since {}{at}", job.key, job.job_id, r.pid, r.cores, r.started).unwrap();
                }
                State::Failed => {
                    let f = job.failure.as_ref().expect("failed");
                    let last = f.stderr_tail.lines().last().unwrap_or("");
                    writeln!(out, "  failed       {} [{}]: {} after {} attempt(s): {last}", job.key, job.job_id, f.exit, f.attempts).unwrap();
                }
                State::Interrupted => match &job.slurm_end {
                    Some(end) => writeln!(out, "  interrupted  {} [{}]: its Slurm task ended {end}; `lierl run` resubmits it", job.key, job.job_id).unwrap(),
                    None => {
                        let how = job.progress.as_ref().map(|p| format!(": {}; {}", p.at(), p.resumes())).unwrap_or_default();
                        writeln!(out, "  interrupted  {} [{}]{how}", job.key, job.job_id).unwrap()
                    }
                },
                State::Damaged => {
                    let problem = job.problem.as_deref().unwrap_or("");
                    writeln!(out, "  damaged      {} [{}]: {problem} (`lierl run` of its grid redoes it, or says why it cannot)", job.key, job.job_id).unwrap();
                }
                State::Done => {}
            }
        }
    }

    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unfinished_jobs_progress_is_read_from_its_files() {
        let dir = tempfile::tempdir().unwrap();
        let job = dir.path();
        std::fs::write(job.join(store::JOB_FILE), r#"{"job_id": "x", "total_steps": 200000}"#).unwrap();
        // Two whole rows and one torn by a kill: the last whole row counts.
        std::fs::write(job.join("eval.csv"), "job_id,env_steps,success_rate,mean_reward\nx,0,0.0,-1.0\nx,6400,0.25,-0.9\nx,12800,0.5").unwrap();
        for name in ["step-6400", "step-3200", "step-12800.tmp"] {
            std::fs::create_dir_all(job.join("checkpoint").join(name)).unwrap();
        }
        let progress = Progress::read(job);
        assert_eq!(
            progress,
            Progress { total_steps: Some(200000), evaluated_steps: Some(6400), success_rate: Some(0.25), checkpoint_steps: Some(6400), seconds_per_step: None }
        );
        assert_eq!(progress.left(), None, "no wall_seconds column: no pace");
        assert_eq!(progress.at(), "evaluated at 6,400 of 200,000 env steps (success rate 0.250)");
        assert_eq!(progress.resumes(), "resumes from its checkpoint at 6,400 env steps", "an unfinished .tmp checkpoint is none");
        // A job that has written nothing yet.
        let empty = tempfile::tempdir().unwrap();
        let none = Progress::read(empty.path());
        assert_eq!((none.at(), none.resumes()), ("no evaluation yet".to_string(), "no checkpoint: it starts over".to_string()));
        assert_eq!(none.left(), None);
    }

    /// The time left is the steps left at the pace between the first and last evaluation: the
    /// start-up before the first is not in it, and a resumed job's carried seconds are.
    #[test]
    fn a_running_jobs_time_left_is_its_steps_left_at_its_pace_so_far() {
        let dir = tempfile::tempdir().unwrap();
        let job = dir.path();
        std::fs::write(job.join(store::JOB_FILE), r#"{"job_id": "x", "total_steps": 20000}"#).unwrap();
        let header = "job_id,env_steps,success_rate,wall_seconds\n";
        // 40 s of start-up, then 2 s per 100 env steps: 0.02 s a step, 14,000 steps left.
        std::fs::write(job.join("eval.csv"), format!("{header}x,0,0.0,40\nx,3000,0.1,100\nx,6000,0.2,160\nx,9000")).unwrap();
        let progress = Progress::read(job);
        assert_eq!(progress.evaluated_steps, Some(6000));
        assert!((progress.seconds_per_step.unwrap() - 0.02).abs() < 1e-12, "{progress:?}");
        assert_eq!(progress.left().as_deref(), Some("~4.7 min left at its pace so far"));
        // One evaluation: no pace yet.
        std::fs::write(job.join("eval.csv"), format!("{header}x,0,0.0,40\n")).unwrap();
        assert_eq!(Progress::read(job).left(), None);
        // Rows that go back in time (a damaged file) give no pace rather than a negative one.
        std::fs::write(job.join("eval.csv"), format!("{header}x,0,0.0,40\nx,3000,0.1,10\n")).unwrap();
        assert_eq!(Progress::read(job).left(), None);
    }
}
