//! The Slurm backend (issue 8): a sweep's unfinished jobs go to Slurm as job arrays (`sbatch`), and
//! their state comes back from `squeue` (and `sacct` where the cluster keeps accounting); `scancel`
//! stops them. Each array task runs one job with the same worker command and the same results layout
//! as the local backend, on a filesystem the cluster shares, so resume, `lierl status` and
//! `lierl report` work unchanged.
//!
//! Everything this backend writes is under RESULTS/slurm/: per submission a batch script
//! (`array-<n>.sbatch`, with the exact sbatch command in its header) and the list of job files its
//! array tasks index (`array-<n>.jobs`, one absolute path per line), Slurm's own output per task in
//! `logs/`, and `submissions.json`, which says which array task runs which job.
//!
//! Nothing goes through a shell unquoted: sbatch gets its options as separate arguments, and the
//! script quotes every path it holds. Time limits and preemption: the array is submitted with
//! `--requeue` and `--signal=B:USR1@<seconds>`; on USR1 the script asks the worker to checkpoint and
//! stop (SIGTERM → exit 75, docs/protocol.md) and requeues its own task, which later continues from
//! the checkpoint. On a plain SIGTERM (scancel, preemption) the worker checkpoints the same way and
//! Slurm decides what follows.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::progress::WorkerEvent;
use super::{Backend, BoxFuture, Capabilities, Event, Events, Held, Outcome, Part, Stopped};
use crate::grid::{BackendSpec, Grid};
use crate::job::Job;
use crate::store;

/// The folder under a sweep's results that holds the backend's files.
pub const DIR: &str = "slurm";
const SUBMISSIONS: &str = "submissions.json";
/// Tasks per array where the cluster does not say (Slurm's default MaxArraySize is 1001: indices
/// 0..=1000); larger sweeps get several arrays.
pub const MAX_ARRAY: usize = 1000;

/// The tasks one array may hold on this cluster: its MaxArraySize from `scontrol show config`
/// (indices 0 … MaxArraySize − 1, so as many tasks); `MAX_ARRAY` where scontrol does not answer.
/// `LIERL_SLURM_ARRAY_LIMIT` lowers it further (smaller arrays, e.g. for a site's fair-share rules).
pub fn array_limit() -> usize {
    let cluster = run_tool("scontrol", &["show".into(), "config".into()]).ok().and_then(|text| parse_max_array_size(&text)).unwrap_or(MAX_ARRAY);
    let asked = std::env::var("LIERL_SLURM_ARRAY_LIMIT").ok().and_then(|v| v.trim().parse::<usize>().ok()).filter(|&n| n >= 1);
    asked.map_or(cluster, |n| n.min(cluster))
}

/// MaxArraySize from `scontrol show config`'s "MaxArraySize            = 1001" line (≥ 1).
pub fn parse_max_array_size(config: &str) -> Option<usize> {
    config.lines().find_map(|line| {
        let (key, value) = line.split_once('=')?;
        (key.trim() == "MaxArraySize").then(|| value.trim().parse::<usize>().ok()).flatten().filter(|&n| n >= 1)
    })
}
pub const DEFAULT_CPUS_PER_TASK: u32 = 2;
pub const DEFAULT_SIGNAL_SECONDS: u32 = 300;

/// One `sbatch` of an array: task i runs `jobs[i]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Submission {
    pub array_id: String,
    pub script: PathBuf,
    pub job_ids: Vec<String>,
    pub submitted: String,
}

/// What Slurm says of one array task that is still in its queue.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub(crate) struct TaskState {
    /// `<array id>_<index>`.
    pub slurm_id: String,
    /// PENDING, RUNNING, REQUEUED, COMPLETING, ...
    pub state: String,
    /// Why it waits (Priority, Resources, JobArrayTaskLimit, ...), "None" when running.
    pub reason: String,
}

impl TaskState {
    /// Whether the task runs now (running, or finishing its run); else it waits in the queue.
    fn running(&self) -> bool {
        self.state == "RUNNING" || self.state == "COMPLETING"
    }

    /// What `lierl status` shows of it.
    fn held(self) -> Held {
        Held {
            backend: super::Kind::Slurm.name(),
            running: self.running(),
            reason: (self.reason != "None" && !self.reason.is_empty()).then_some(self.reason),
            task: self.slurm_id,
            noun: "Slurm task",
            state: self.state,
        }
    }
}

/// `s` as one shell word, single-quoted (a quote inside becomes '\'').
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty() && s.bytes().all(|b| b.is_ascii_alphanumeric() || b"-_./=:,@%+".contains(&b)) {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', "'\\''"))
}

fn absolute(path: &Path) -> Result<PathBuf> {
    Ok(if path.is_absolute() { path.to_owned() } else { std::env::current_dir()?.join(path) })
}

/// A command's program as an absolute path when it names a file relative to here (".venv/bin/python"),
/// so the batch script finds it whatever directory Slurm starts it in.
fn absolute_program(command: &[String]) -> Result<Vec<String>> {
    let mut command = command.to_vec();
    if let Some(program) = command.first_mut() {
        if program.contains('/') && !program.starts_with('/') {
            *program = absolute(Path::new(program.as_str()))?.to_string_lossy().into_owned();
        }
    }
    Ok(command)
}

/// The batch script of one array: pick this task's job file from `list`, run the worker on it with
/// its output in the job's directory, and handle the time-limit signal.
pub fn batch_script(worker: &[String], list: &Path, sbatch_command: &str) -> String {
    let worker = worker.iter().map(|w| shell_quote(w)).collect::<Vec<_>>().join(" ");
    format!(
        r#"#!/usr/bin/env bash
# Written by lierl (the Slurm backend). Submitted with:
#   {sbatch_command}
# Array task i runs the job file on line i + 1 of the list below, with the same worker and results
# layout as `lierl run` on one machine; its output goes to stdout.log and stderr.log in the job's
# directory. USR1 (sent --signal seconds before the time limit) makes the worker checkpoint and stop,
# then this task is requeued and continues from the checkpoint.
set -u
list={list}
job_file=$(sed -n "$((SLURM_ARRAY_TASK_ID + 1))p" "$list")
if [ -z "$job_file" ] || [ ! -f "$job_file" ]; then
    echo "lierl: no job file for array task $SLURM_ARRAY_TASK_ID in $list" >&2
    exit 2
fi
dir=$(dirname "$job_file")
threads=${{SLURM_CPUS_PER_TASK:-1}}
export OMP_NUM_THREADS=$threads MKL_NUM_THREADS=$threads OPENBLAS_NUM_THREADS=$threads PYTHONUNBUFFERED=1
export LIERL_SLURM_TASK="${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}"
{build_env}
requeue=0
trap 'requeue=1; kill -TERM "$worker" 2>/dev/null' USR1
trap 'kill -TERM "$worker" 2>/dev/null' TERM
echo "lierl: task $LIERL_SLURM_TASK runs $job_file on $(hostname), cpus $(grep Cpus_allowed_list /proc/self/status | cut -f2)"
{worker} --job "$job_file" >> "$dir/stdout.log" 2>> "$dir/stderr.log" &
worker=$!
while kill -0 "$worker" 2>/dev/null; do
    wait "$worker"
done
wait "$worker"
status=$?
echo "lierl: worker exited with $status"
if [ "$status" -eq {interrupted} ] && [ "$requeue" -eq 1 ]; then
    echo "lierl: checkpointed before the time limit; requeueing $SLURM_JOB_ID"
    scontrol requeue "$SLURM_JOB_ID"
fi
exit "$status"
"#,
        list = shell_quote(&list.to_string_lossy()),
        interrupted = crate::contract::EXIT_INTERRUPTED,
        build_env = store::build_env().iter().map(|(k, v)| format!("export {k}={}", shell_quote(v))).collect::<Vec<_>>().join("\n"),
    )
}

/// sbatch's arguments for an array of `tasks` tasks (everything but the script).
pub fn sbatch_args(spec: &BackendSpec, sweep: &str, tasks: usize, logs: &Path, workdir: &Path) -> Vec<String> {
    let name: String = sweep.chars().map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect();
    let mut array = format!("0-{}", tasks - 1);
    if let Some(n) = spec.max_running {
        array.push_str(&format!("%{n}"));
    }
    let mut args = vec![
        "--parsable".to_string(),
        format!("--job-name=lierl-{name}"),
        format!("--array={array}"),
        format!("--cpus-per-task={}", spec.cpus_per_task.unwrap_or(DEFAULT_CPUS_PER_TASK)),
        "--ntasks=1".into(),
        "--requeue".into(),
        format!("--signal=B:USR1@{}", spec.checkpoint_signal_seconds.unwrap_or(DEFAULT_SIGNAL_SECONDS)),
        format!("--chdir={}", workdir.display()),
        format!("--output={}", logs.join("%A_%a.out").display()),
        "--open-mode=append".into(),
    ];
    for (flag, value) in [("partition", &spec.partition), ("account", &spec.account), ("time", &spec.time_limit), ("mem", &spec.memory)] {
        if let Some(v) = value {
            args.push(format!("--{flag}={v}"));
        }
    }
    args.extend(spec.sbatch_options.clone().unwrap_or_default());
    args
}

/// The sbatch command as the batch script's comment line shows it. Every option goes into that line:
/// one with a control character (a newline in the working directory's path, which `--chdir` names)
/// would end the comment and run the rest as shell code, so it is refused.
fn sbatch_command_line(args: &[String], script: &Path) -> Result<String> {
    if let Some(arg) = args.iter().find(|a| a.chars().any(char::is_control)) {
        bail!("the sbatch option {arg:?} holds a control character (from the working directory or the results path); \
               run lierl from a directory whose path has none");
    }
    let script = script.to_string_lossy();
    if script.chars().any(char::is_control) {
        bail!("the batch script's path {script:?} holds a control character; give the sweep a results path without one");
    }
    Ok(std::iter::once("sbatch".to_string())
        .chain(args.iter().map(|a| shell_quote(a)))
        .chain(std::iter::once(shell_quote(&script)))
        .collect::<Vec<_>>()
        .join(" "))
}

fn slurm_dir(results: &Path) -> PathBuf {
    results.join(DIR)
}

pub fn submissions(results: &Path) -> Result<Vec<Submission>> {
    let path = slurm_dir(results).join(SUBMISSIONS);
    match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str(&text).with_context(|| format!("{} is damaged", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

fn save_submissions(results: &Path, all: &[Submission]) -> Result<()> {
    let path = slurm_dir(results).join(SUBMISSIONS);
    let text = serde_json::to_string_pretty(all).expect("serialises") + "\n";
    store::write_atomic(&path, text.as_bytes()).map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))
}

/// Run one of Slurm's client commands; its failure is the environment's (exit 4), not the input's.
fn run_tool(program: &str, args: &[String]) -> Result<String> {
    use crate::exit::EnvironmentError;
    let out = Command::new(program).args(args).output().map_err(|e| {
        EnvironmentError(if e.kind() == std::io::ErrorKind::NotFound {
            format!("`{program}` was not found: the Slurm backend needs Slurm's client commands on PATH (run lierl on a login node of the cluster)")
        } else {
            format!("running {program}: {e}")
        })
    })?;
    if !out.status.success() {
        return Err(EnvironmentError(format!(
            "{program} {} failed ({}): {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ))
        .into());
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Submit `jobs` (their job files already written) as arrays of at most the cluster's MaxArraySize
/// tasks (`array_limit`).
pub fn submit(grid: &Grid, jobs: &[Job], worker: &[String]) -> Result<Vec<Submission>> {
    submit_in_arrays(grid, jobs, worker, array_limit())
}

/// `submit` with arrays of at most `limit` tasks.
pub fn submit_in_arrays(grid: &Grid, jobs: &[Job], worker: &[String], limit: usize) -> Result<Vec<Submission>> {
    let results = absolute(&grid.results)?;
    let dir = slurm_dir(&results);
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let worker = absolute_program(worker)?;
    let workdir = std::env::current_dir()?;
    let mut all = submissions(&results)?;
    let mut made = Vec::new();
    // `max_running` is the sweep's limit, but a `%N` throttle holds within one array: with several
    // arrays, each starts when the one before has ended (`afterany`), the first after the sweep's
    // newest array still in the queue. Without a limit the arrays run as the cluster allows.
    let mut after: Option<String> = match grid.backend.max_running {
        Some(_) => latest_active_array(&results, &all)?,
        None => None,
    };
    for chunk in jobs.chunks(limit.max(1)) {
        let n = all.len();
        let list = dir.join(format!("array-{n}.jobs"));
        let mut text = String::new();
        for job in chunk {
            let file = job.dir(&results).join(store::JOB_FILE);
            let line = file.to_string_lossy();
            if line.contains('\n') {
                bail!("{}: a path with a newline cannot go into a Slurm job list", file.display());
            }
            text.push_str(&line);
            text.push('\n');
        }
        store::write_atomic(&list, text.as_bytes()).map_err(|e| anyhow::anyhow!("{e}"))?;
        let script = dir.join(format!("array-{n}.sbatch"));
        let mut args = sbatch_args(&grid.backend, &grid.name, chunk.len(), &logs, &workdir);
        if let Some(previous) = &after {
            args.insert(1, format!("--dependency=afterany:{previous}"));
        }
        let shown = sbatch_command_line(&args, &script)?;
        store::write_atomic(&script, batch_script(&worker, &list, &shown).as_bytes()).map_err(|e| anyhow::anyhow!("{e}"))?;
        let mut full = args.clone();
        full.push(script.to_string_lossy().into_owned());
        let out = run_tool("sbatch", &full)?;
        // --parsable prints "<id>" or "<id>;<cluster>".
        let array_id = out.trim().split(';').next().unwrap_or_default().to_string();
        if array_id.is_empty() || !array_id.bytes().all(|b| b.is_ascii_digit()) {
            bail!("sbatch printed {out:?}, not a job id");
        }
        let submission = Submission {
            array_id,
            script,
            job_ids: chunk.iter().map(|j| j.job_id.clone()).collect(),
            submitted: store::now(),
        };
        if grid.backend.max_running.is_some() {
            after = Some(submission.array_id.clone());
        }
        all.push(submission.clone());
        save_submissions(&results, &all)?;
        made.push(submission);
    }
    Ok(made)
}

/// Each of `jobs` (just submitted) gets its provenance.json: the submitting `lierl run`'s code and
/// machine, its array task, and how many times the sweep has submitted it.
/// The newest of `all`'s arrays that still has a task in Slurm's queue.
fn latest_active_array(results: &Path, all: &[Submission]) -> Result<Option<String>> {
    if all.is_empty() {
        return Ok(None);
    }
    let queued: std::collections::BTreeSet<String> =
        active(results)?.values().map(|t| t.slurm_id.split('_').next().unwrap_or_default().to_string()).collect();
    Ok(all.iter().rev().find(|s| queued.contains(&s.array_id)).map(|s| s.array_id.clone()))
}

pub fn record_provenance(grid: &Grid, jobs: &[Job], provenance: &store::Provenance) -> Result<()> {
    let results = absolute(&grid.results)?;
    let all = submissions(&results)?;
    // job id → (times submitted, its latest submission and array index)
    let mut seen: BTreeMap<&str, (u32, &Submission, usize)> = BTreeMap::new();
    for s in &all {
        for (index, id) in s.job_ids.iter().enumerate() {
            let entry = seen.entry(id.as_str()).or_insert((0, s, index));
            *entry = (entry.0 + 1, s, index);
        }
    }
    for job in jobs {
        let Some(&(attempts, submission, index)) = seen.get(job.job_id.as_str()) else { continue };
        let record = store::JobProvenance {
            slurm_task: Some(format!("{}_{index}", submission.array_id)),
            ..store::JobProvenance::new(job, provenance, "slurm", attempts, submission.submitted.clone())
        };
        store::write_job_provenance(job, &results, &record).map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    Ok(())
}

/// The sweep's array tasks still in Slurm's queue, by job id (the newest submission wins).
pub(crate) fn active(results: &Path) -> Result<BTreeMap<String, TaskState>> {
    let all = submissions(results)?;
    if all.is_empty() {
        return Ok(BTreeMap::new());
    }
    let ids: Vec<&str> = all.iter().map(|s| s.array_id.as_str()).collect();
    // %F array job id, %K array index, %T state, %r reason; --array: one line per task.
    let out = run_tool("squeue", &["--noheader".into(), "--array".into(), "--format=%F|%K|%T|%r".into(), "--states=all".into()])?;
    let by_array: BTreeMap<&str, &Submission> = all.iter().map(|s| (s.array_id.as_str(), s)).collect();
    let mut tasks = BTreeMap::new();
    for line in out.lines() {
        let fields: Vec<&str> = line.trim().splitn(4, '|').collect();
        let [array, index, state, reason] = fields[..] else { continue };
        if !ids.contains(&array) {
            continue;
        }
        let Some(submission) = by_array.get(array) else { continue };
        let finished = ["COMPLETED", "FAILED", "CANCELLED", "TIMEOUT", "OUT_OF_MEMORY", "NODE_FAIL", "BOOT_FAIL", "DEADLINE", "PREEMPTED"];
        if finished.contains(&state) {
            continue;
        }
        // A pending array's not-yet-split tasks can show as one line "0-9%2"; expand it.
        for i in expand_indices(index) {
            if let Some(job_id) = submission.job_ids.get(i) {
                tasks.insert(
                    job_id.clone(),
                    TaskState { slurm_id: format!("{array}_{i}"), state: state.to_string(), reason: reason.to_string() },
                );
            }
        }
    }
    Ok(tasks)
}

/// "3" → [3]; "0-9%2" or "[4-6,8]" → every index in it.
fn expand_indices(spec: &str) -> Vec<usize> {
    let spec = spec.trim_matches(|c| c == '[' || c == ']');
    let spec = spec.split('%').next().unwrap_or_default();
    let mut out = Vec::new();
    for part in spec.split(',') {
        match part.split_once('-') {
            Some((a, b)) => {
                if let (Ok(a), Ok(b)) = (a.parse::<usize>(), b.parse::<usize>()) {
                    out.extend(a..=b);
                }
            }
            None => out.extend(part.parse::<usize>().ok()),
        }
    }
    out
}

/// How finished array tasks ended, from `sacct` (None where the cluster keeps no accounting).
pub fn ended(results: &Path) -> Option<BTreeMap<String, String>> {
    let all = submissions(results).ok()?;
    if all.is_empty() {
        return Some(BTreeMap::new());
    }
    let ids = all.iter().map(|s| s.array_id.clone()).collect::<Vec<_>>().join(",");
    let out = run_tool("sacct", &["--noheader".into(), "--parsable2".into(), "--format=JobID,State,ExitCode".into(), format!("--jobs={ids}")]).ok()?;
    let mut states = BTreeMap::new();
    for line in out.lines() {
        let fields: Vec<&str> = line.split('|').collect();
        let [id, state, exit] = fields[..] else { continue };
        let Some((array, index)) = id.split_once('_') else { continue };
        let Some(submission) = all.iter().find(|s| s.array_id == array) else { continue };
        if let Some(job_id) = index.parse::<usize>().ok().and_then(|i| submission.job_ids.get(i)) {
            states.insert(job_id.clone(), format!("{state} (exit {exit})"));
        }
    }
    Some(states)
}

/// Cancel every array task of the sweep still in the queue; returns the arrays cancelled.
pub fn cancel(results: &Path) -> Result<Vec<String>> {
    let live: std::collections::BTreeSet<String> =
        active(results)?.values().map(|t| t.slurm_id.split('_').next().unwrap_or_default().to_string()).collect();
    if live.is_empty() {
        return Ok(Vec::new());
    }
    let ids: Vec<String> = live.into_iter().collect();
    run_tool("scancel", &ids)?;
    Ok(ids)
}

/// The Slurm backend (see the module's header).
#[derive(Default)]
pub struct Slurm {
    /// One poller per part followed, and the parts' results directories.
    pollers: Vec<tokio::task::JoinHandle<()>>,
    results: Vec<PathBuf>,
}

impl Backend for Slurm {
    fn kind(&self) -> super::Kind {
        super::Kind::Slurm
    }

    fn held(&self, results: &Path) -> Result<BTreeMap<String, Held>> {
        Ok(active(results)?.into_iter().map(|(job_id, task)| (job_id, task.held())).collect())
    }

    /// Each part's jobs as arrays of their own; the cluster schedules them.
    fn submit(&mut self, parts: &[Part], _events: &Events) -> Result<Vec<String>> {
        let mut lines = Vec::new();
        for part in parts.iter().filter(|p| !p.jobs.is_empty()) {
            let (grid, jobs) = (&part.grid, &part.jobs);
            for job in jobs {
                store::prepare(job, &grid.results)?;
                store::clear_failure(job, &grid.results);
            }
            let made = submit(grid, jobs, &part.launch.command)?;
            record_provenance(grid, jobs, &part.launch.provenance)?;
            lines.extend(
                made.iter().map(|s| format!("submitted Slurm array {} ({} task(s)); script {}", s.array_id, s.job_ids.len(), s.script.display())),
            );
        }
        Ok(lines)
    }

    fn ended(&self, results: &Path) -> Option<BTreeMap<String, String>> {
        ended(results)
    }

    fn status_note(&self, ended_known: bool) -> Option<String> {
        Some(if ended_known {
            "Slurm: squeue and sacct".to_string()
        } else {
            "Slurm: squeue (sacct has no accounting here; ended tasks are read from the results directory)".to_string()
        })
    }

    fn follows_by_default(&self) -> bool {
        false
    }

    /// The cluster schedules the workers on its nodes, each array by itself, within the grid's
    /// time limit; this machine's rates and CPU say nothing about them.
    fn capabilities(&self) -> Capabilities {
        Capabilities { time_budget: false, workers_here: false, estimates: false, joins_grids: false, time_limit: "the grid's [backend] time_limit" }
    }

    fn follow(&mut self, parts: &[Part], events: Events) {
        for (k, part) in parts.iter().enumerate() {
            self.results.push(part.grid.results.clone());
            self.pollers.push(tokio::spawn(follow(k, part.grid.results.clone(), part.followed(), events.clone())));
        }
    }

    fn stop(&mut self) -> BoxFuture<'_, Stopped> {
        Box::pin(async move {
            for poller in self.pollers.drain(..) {
                poller.abort();
            }
            let places: Vec<String> = self.results.iter().map(|r| format!("`lierl status {0}`, `lierl cancel {0}`", r.display())).collect();
            Stopped { code: 130, message: format!("stopped following; the jobs go on in Slurm ({})", places.join("; ")) }
        })
    }

    fn cancel(&self, results: &Path) -> Result<Option<String>> {
        let arrays = cancel(results)?;
        Ok((!arrays.is_empty()).then(|| format!("Slurm array(s) {}", arrays.join(", "))))
    }

    fn again(&self) -> &'static str {
        "run the same command again to resubmit what did not finish; finished jobs and checkpoints are kept"
    }

    /// A line for each task running at once, at most 16 (8 where the array is not throttled).
    fn display_lines(&self, parts: &[Part]) -> usize {
        let lines = |p: &Part| (p.jobs.len() + p.held.len()).clamp(1, p.grid.backend.max_running.map_or(8, |n| n as usize).clamp(1, 16));
        parts.iter().map(lines).sum::<usize>().clamp(1, 16)
    }
}

/// Follow array tasks until every one of `jobs` is done or has left Slurm's queue unfinished:
/// one `squeue` per poll whatever the sweep's size, every 2 s (every 10 s while over 100 jobs are
/// left: a big sweep's jobs take minutes, and squeue loads the controller); the workers' progress
/// lines are read from their stdout.log, and only for tasks that are running.
async fn follow(part: usize, results: PathBuf, jobs: Vec<Job>, events: Events) {
    use std::collections::{HashMap, HashSet};
    use std::io::{Read, Seek, SeekFrom};
    use std::time::{Duration, Instant};
    let mut offsets: HashMap<String, u64> = HashMap::new();
    let mut started: HashMap<String, Instant> = HashMap::new();
    let mut shown: HashSet<String> = HashSet::new();
    let mut remaining = jobs;
    let mut squeue_errors = 0;
    while !remaining.is_empty() {
        let queue = match active(&results) {
            Ok(q) => {
                squeue_errors = 0;
                q
            }
            Err(e) if squeue_errors < 5 => {
                squeue_errors += 1;
                crate::errln!("warning: {e} (trying again)");
                tokio::time::sleep(Duration::from_secs(2)).await;
                continue;
            }
            Err(e) => {
                let _ = events.send(Event::Lost(format!("squeue failed {} times in a row: {e}", squeue_errors + 1)));
                return;
            }
        };
        let mut still = Vec::new();
        for job in remaining {
            let dir = job.dir(&results);
            let task = queue.get(&job.job_id);
            let running = task.is_some_and(TaskState::running);
            if running && shown.insert(job.job_id.clone()) {
                started.entry(job.job_id.clone()).or_insert_with(Instant::now);
                let _ = events.send(Event::Started { part, job: job.clone() });
            }
            if shown.contains(&job.job_id) {
                // New whole lines of the worker's stdout since the last look.
                let offset = offsets.entry(job.job_id.clone()).or_insert(0);
                if let Ok(mut f) = std::fs::File::open(dir.join("stdout.log")) {
                    let mut bytes = Vec::new();
                    if f.seek(SeekFrom::Start(*offset)).is_ok() && f.read_to_end(&mut bytes).is_ok() {
                        let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
                        for line in String::from_utf8_lossy(&bytes[..complete]).lines() {
                            if let Some(event) = WorkerEvent::parse(line, &job.job_id) {
                                let _ = events.send(Event::Worker { part, job_id: job.job_id.clone(), event });
                            }
                        }
                        *offset += complete as u64;
                    }
                }
            }
            // A task still pending has not run: its files are not read (thousands of queued jobs
            // would be thousands of reads per poll).
            let pending = task.is_some_and(|t| t.state == "PENDING");
            let done = !pending && store::finished(&dir) == store::Finished::Done(job.job_id.clone());
            if done || task.is_none() {
                let seconds = started.get(&job.job_id).map_or(0.0, |t| t.elapsed().as_secs_f64());
                let failure = (!done).then(|| store::Failure {
                    job_id: job.job_id.clone(),
                    attempts: 1,
                    exit: "left Slurm's queue without finishing (cancelled, failed or timed out)".into(),
                    stderr_tail: store::stderr_tail(&dir),
                });
                let _ = events.send(Event::Finished(Outcome { part, job, failure, seconds }));
            } else {
                still.push(job);
            }
        }
        remaining = still;
        if !remaining.is_empty() {
            let every = if remaining.len() > 100 { 10 } else { 2 };
            tokio::time::sleep(Duration::from_secs(every)).await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max_array_size_is_read_from_scontrols_config() {
        let config = "Configuration data as of 2026-12-15T12:00:00\nMaxArraySize            = 40\nMaxJobCount             = 10000\n";
        assert_eq!(parse_max_array_size(config), Some(40));
        assert_eq!(parse_max_array_size("MaxArraySizeX = 3\nMaxJobCount = 5\n"), None);
        assert_eq!(parse_max_array_size("MaxArraySize = 0\n"), None);
        assert_eq!(parse_max_array_size("MaxArraySize = lots\n"), None);
    }

    #[test]
    fn quoting_survives_spaces_quotes_and_dollars() {
        assert_eq!(shell_quote("/plain/path.toml"), "/plain/path.toml");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's $HOME"), "'it'\\''s $HOME'");
        assert_eq!(shell_quote(""), "''");
    }

    #[test]
    fn array_indices_expand() {
        assert_eq!(expand_indices("3"), vec![3]);
        assert_eq!(expand_indices("0-3%2"), vec![0, 1, 2, 3]);
        assert_eq!(expand_indices("[4-6,8]"), vec![4, 5, 6, 8]);
        assert_eq!(expand_indices("N/A"), Vec::<usize>::new());
    }

    #[test]
    fn sbatch_arguments_follow_the_backend_table() {
        let spec = BackendSpec {
            partition: Some("cpu".into()),
            time_limit: Some("4:00:00".into()),
            max_running: Some(8),
            cpus_per_task: Some(4),
            sbatch_options: Some(vec!["--qos=long".into()]),
            ..Default::default()
        };
        let args = sbatch_args(&spec, "my sweep", 10, Path::new("/r/slurm/logs"), Path::new("/w"));
        for expected in ["--job-name=lierl-my_sweep", "--array=0-9%8", "--cpus-per-task=4", "--partition=cpu", "--time=4:00:00", "--requeue", "--signal=B:USR1@300", "--qos=long", "--output=/r/slurm/logs/%A_%a.out"] {
            assert!(args.contains(&expected.to_string()), "{expected} in {args:?}");
        }
        assert!(!args.iter().any(|a| a.starts_with("--account")));
    }

    #[test]
    fn a_newline_in_the_working_directory_never_reaches_the_batch_script() {
        let args = sbatch_args(&BackendSpec::default(), "s", 2, Path::new("/r/slurm/logs"), Path::new("/tmp/a\nrm -rf ~"));
        let err = sbatch_command_line(&args, Path::new("/r/slurm/array-0.sbatch")).unwrap_err().to_string();
        assert!(err.contains("holds a control character"), "{err}");
        let args = sbatch_args(&BackendSpec::default(), "s", 2, Path::new("/r/slurm/logs"), Path::new("/w"));
        let line = sbatch_command_line(&args, Path::new("/r/slurm/array-0.sbatch")).unwrap();
        assert!(line.starts_with("sbatch --parsable") && line.contains("--chdir=/w") && !line.contains('\n'), "{line}");
    }
}
