//! `lierl status`: what a sweep's results directory says about its jobs — done, running, failed
//! (with the failure's message), interrupted — read from the files alone, so it works for a sweep
//! running now, one that crashed, and one on another machine's shared filesystem. For a sweep on a
//! backend that holds jobs (a cluster's queue) it adds what the backend says of them
//! ([`Backend::held`](crate::backend::Backend::held): pending with the reason, running) and, where it
//! keeps a record, how those that left it unfinished ended ([`Backend::ended`](crate::backend::Backend::ended)).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::backend::Held;
use crate::store::{self, Failure};
use crate::text::thousands;

#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum State {
    Done,
    Running,
    /// Waiting in its backend's queue (`held.reason` says why).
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
    /// The backend's task running or holding this job, while the backend holds it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held: Option<Held>,
    /// How its last task on the backend ended, for a job that left the backend unfinished.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ended: Option<String>,
    /// `held` and `ended` under lierl 0.1's names, for the Slurm backend (see [`Deprecated`]).
    #[serde(flatten)]
    pub deprecated: Deprecated,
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
    /// The backend it ran on, as in `backend::NAMES`.
    pub backend: &'static str,
    pub done: usize,
    pub running: usize,
    pub failed: usize,
    pub interrupted: usize,
    pub pending: usize,
    pub damaged: usize,
    /// What the backend's part of the status rests on, or why it is missing.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub backend_note: Option<String>,
    /// `backend_note` under its 0.1 name for a Slurm sweep (see [`Deprecated`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slurm_note: Option<String>,
    pub jobs: Vec<JobStatus>,
}

/// The names `lierl status --json` used in 0.1, when Slurm was the only backend that holds jobs:
/// written beside the new ones (`held`, `ended`, `backend_note`) for a Slurm sweep so that scripts
/// keep working while they move; to be removed in 0.3 (docs/usage.md says so).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Deprecated {
    /// `held` as `{slurm_id, state, reason}`, the reason "None" while it runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slurm: Option<serde_json::Value>,
    /// `ended`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slurm_end: Option<String>,
}

const DEPRECATED_FOR: &str = "slurm";

impl Deprecated {
    fn of(held: Option<&Held>, ended: Option<&String>, backend: &str) -> Deprecated {
        if backend != DEPRECATED_FOR {
            return Deprecated::default();
        }
        Deprecated {
            slurm: held.map(|h| serde_json::json!({"slurm_id": h.task, "state": h.state, "reason": h.reason.as_deref().unwrap_or("None")})),
            slurm_end: ended.cloned(),
        }
    }
}

/// Every job directory under `root` (see [`store::job_dirs`]).
pub fn job_dirs(root: &Path) -> std::io::Result<Vec<PathBuf>> {
    store::job_dirs(root).map_err(std::io::Error::other)
}

pub fn sweep_status(name: &str, results: &Path) -> std::io::Result<SweepStatus> {
    let locked_by = store::is_locked(results);
    // What the backend the sweep ran on holds (a local sweep: nothing beyond the files).
    let backend = crate::backend::create(crate::backend::of_results(results), &Default::default());
    let (queue, ended, backend_note) = match backend.held(results) {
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
        let held = queue.get(&job_id).filter(|_| !done).cloned();
        let progress = (!done && problem.is_none()).then(|| Progress::read(&dir));
        let state = if done {
            State::Done
        } else if let Some(task) = &held {
            if task.running { State::Running } else { State::Pending }
        } else if running.is_some() && locked_by.is_some() {
            State::Running
        } else if problem.is_some() {
            State::Damaged
        } else if failure.is_some() {
            State::Failed
        } else {
            State::Interrupted
        };
        let ended_here = ended.get(&job_id).filter(|_| !done && held.is_none()).cloned();
        jobs.push(JobStatus {
            job_id: job_id.clone(),
            key,
            dir: dir.clone(),
            state,
            failure: failure.filter(|_| !done),
            problem: problem.filter(|_| !done),
            running: running.filter(|_| !done && held.is_none()),
            deprecated: Deprecated::of(held.as_ref(), ended_here.as_ref(), backend.name()),
            ended: ended_here,
            held,
            progress,
        });
    }
    let count = |s: State| jobs.iter().filter(|j| j.state == s).count();
    Ok(SweepStatus {
        name: name.into(),
        results: results.to_owned(),
        locked_by,
        backend: backend.name(),
        done: count(State::Done),
        running: count(State::Running),
        failed: count(State::Failed),
        interrupted: count(State::Interrupted),
        pending: count(State::Pending),
        damaged: count(State::Damaged),
        slurm_note: backend_note.clone().filter(|_| backend.name() == DEPRECATED_FOR),
        backend_note,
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
        if let Some(note) = &sweep.backend_note {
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
                State::Running | State::Pending if job.held.is_some() => {
                    let t = job.held.as_ref().expect("held");
                    let why = t.reason.as_ref().map(|r| format!(" ({r})")).unwrap_or_default();
                    let word = if job.state == State::Running { "running" } else { "pending" };
                    writeln!(out, "  {word:<12} {} [{}] {} {} {}{why}", job.key, job.job_id, t.noun, t.task, t.state).unwrap();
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
                State::Interrupted => match &job.ended {
                    Some(end) => writeln!(out, "  interrupted  {} [{}]: its task on {} ended {end}; `lierl run` resubmits it", job.key, job.job_id, sweep.backend).unwrap(),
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

    fn sweep_of(backend: &'static str, held: Option<Held>, ended: Option<&str>) -> SweepStatus {
        let deprecated = Deprecated::of(held.as_ref(), ended.map(str::to_string).as_ref(), backend);
        let state = match &held {
            Some(h) if h.running => State::Running,
            Some(_) => State::Pending,
            None => State::Interrupted,
        };
        let job = JobStatus {
            job_id: "0123456789abcdef".into(),
            key: "direct/tangent/tangent/seed-0".into(),
            dir: "r/direct/tangent/tangent/seed-0".into(),
            state,
            failure: None,
            problem: None,
            running: None,
            held,
            ended: ended.map(str::to_string),
            deprecated,
            progress: None,
        };
        SweepStatus {
            name: "s".into(),
            results: "r".into(),
            locked_by: None,
            backend,
            done: 0,
            running: 0,
            failed: 0,
            interrupted: 0,
            pending: 1,
            damaged: 0,
            backend_note: Some("queue states from squeue".into()),
            slurm_note: (backend == DEPRECATED_FOR).then(|| "queue states from squeue".into()),
            jobs: vec![job],
        }
    }

    /// A held job is shown in its backend's words, whatever the backend: status compares no state
    /// words of its own (the backend says whether it runs).
    #[test]
    fn a_held_job_is_shown_in_its_backends_words() {
        let waiting = Held { backend: "slurm", task: "41_3".into(), noun: "Slurm task", state: "PENDING".into(), running: false, reason: Some("Priority".into()) };
        let text = describe(&[sweep_of("slurm", Some(waiting.clone()), None)]);
        assert!(text.contains("  pending      direct/tangent/tangent/seed-0 [0123456789abcdef] Slurm task 41_3 PENDING (Priority)"), "{text}");
        assert!(text.contains("  (queue states from squeue)"), "{text}");
        // Another backend's task, in a state word Slurm does not have, running by the backend's say.
        let other = Held { backend: "ray", task: "a7f".into(), noun: "Ray task", state: "EXECUTING".into(), running: true, reason: None };
        let text = describe(&[sweep_of("ray", Some(other), None)]);
        assert!(text.contains("  running      direct/tangent/tangent/seed-0 [0123456789abcdef] Ray task a7f EXECUTING\n"), "{text}");
        let text = describe(&[sweep_of("slurm", None, Some("CANCELLED (exit 0:15)"))]);
        assert!(text.contains("its task on slurm ended CANCELLED (exit 0:15); `lierl run` resubmits it"), "{text}");
    }

    /// `--json` writes the new names, and for a Slurm sweep the 0.1 names beside them (the reason
    /// "None" while running, as Slurm wrote it); other backends get the new names only.
    #[test]
    fn status_json_keeps_the_old_slurm_names_beside_the_new_ones() {
        let running = Held { backend: "slurm", task: "41_3".into(), noun: "Slurm task", state: "RUNNING".into(), running: true, reason: None };
        let json = serde_json::to_value(sweep_of("slurm", Some(running.clone()), None)).unwrap();
        let job = &json["jobs"][0];
        assert_eq!(job["held"], serde_json::json!({"backend": "slurm", "task": "41_3", "state": "RUNNING", "running": true, "reason": null}));
        assert_eq!(job["slurm"], serde_json::json!({"slurm_id": "41_3", "state": "RUNNING", "reason": "None"}));
        assert_eq!((&json["backend"], &json["backend_note"], &json["slurm_note"]), (&serde_json::json!("slurm"), &json["slurm_note"], &serde_json::json!("queue states from squeue")));
        let json = serde_json::to_value(sweep_of("slurm", None, Some("TIMEOUT (exit 0:0)"))).unwrap();
        assert_eq!((&json["jobs"][0]["ended"], &json["jobs"][0]["slurm_end"]), (&serde_json::json!("TIMEOUT (exit 0:0)"), &serde_json::json!("TIMEOUT (exit 0:0)")));
        let json = serde_json::to_value(sweep_of("ray", Some(Held { backend: "ray", ..running }), Some("x"))).unwrap();
        let job = json["jobs"][0].as_object().unwrap();
        assert!(job.contains_key("held") && job.contains_key("ended") && !job.contains_key("slurm") && !job.contains_key("slurm_end"), "{job:?}");
        assert!(json.get("slurm_note").is_none(), "{json}");
    }
}
