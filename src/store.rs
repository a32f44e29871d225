//! The results store: a directory per job, keyed task/state/action/seed-N under the sweep's results
//! directory, and the state of each job read from it.
//!
//! A job directory holds `job.json` (written before the worker starts), the worker's metrics
//! (`eval.csv`, `summary.csv`, `result.json`), its logs, and `DONE`, which the worker writes last:
//! only a `DONE` holding the job's id counts as finished. Files are written to a temporary name and
//! renamed, so a crash never leaves one half-written.

use std::fs;
use std::io;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::job::Job;

pub use crate::contract::{DONE_FILE, JOB_FILE};
pub const FAILED_FILE: &str = "FAILED.json";
pub const SWEEP_FILE: &str = "sweep.json";
pub const RUNNING_FILE: &str = "RUNNING.json";
pub const LOCK_FILE: &str = "lierl.lock";
/// The metrics a finished job must have; a DONE without them is a corrupt result, run again.
pub const RESULT_FILES: [&str; 3] = [crate::contract::EVAL_FILE, crate::contract::SUMMARY_FILE, crate::contract::RESULT_FILE];

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    // `error`, not `source`: the message holds it already (a chained source would print it twice).
    #[error("{path}: {error}")]
    Io { path: PathBuf, error: io::Error },
    #[error(
        "{dir} holds a job with other settings (id {found}, the grid now gives {expected}){why}; nothing was \
         changed. Keep those results by giving this sweep another name or --results DIR, or delete that \
         directory to run the new settings there"
    )]
    Conflict { dir: PathBuf, found: String, expected: String, why: String },
    #[error("{path} is not a valid job file: {message}")]
    Corrupt { path: PathBuf, message: String },
    #[error("cannot create the results directory {path}: {error}; give --results DIR (or the grid's `results`) where you may write")]
    ResultsDir { path: PathBuf, error: io::Error },
    #[error("{0}")]
    Locked(String),
    /// Jobs whose directories hold other settings or cannot be read, with what would help.
    #[error("{0}")]
    Unrunnable(String),
    #[error("{path} is not a lierl sweep record ({message}); `lierl run` on the sweep's grid rewrites it")]
    SweepRecord { path: PathBuf, message: String },
    #[error("{path}: {error}")]
    SweepName { path: PathBuf, error: BadSweepName },
    /// A results directory that is not this sweep's to use ([`check_results_dir`]), with the fix.
    #[error("{0}")]
    NotItsResults(String),
}

/// A sweep name that cannot name a folder ([`check_sweep_name`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "name: {0:?} is not a sweep name: use letters, digits, '.', '_' and '-', starting with a letter or digit (at most \
     128 characters; it names a folder)"
)]
pub struct BadSweepName(pub String);

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> StoreError + '_ {
    move |error| StoreError::Io { path: path.to_owned(), error }
}

/// Lines of a worker's stderr kept in a failure record and shown with it.
pub const STDERR_TAIL_LINES: usize = 30;
/// What is kept of one line of worker output for parsing and the stderr tail (the log keeps all).
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// The share of its cores a finished job had (`result`: its result.json): its processes' CPU seconds
/// over its wall seconds × torch threads (the worker records `cpu_seconds` since 2026-12-17). About 1
/// for a one-thread run with its core to itself, less where other work shared the core (a run of two
/// threads spends some of its time on one, so it stays below 1 even alone). None without the record.
pub fn cpu_share(result: &serde_json::Value) -> Option<f64> {
    let (cpu, wall, threads) = (result["cpu_seconds"].as_f64()?, result["wall_seconds"].as_f64()?, result["torch_threads"].as_f64()?);
    (wall > 0.0 && threads > 0.0).then(|| cpu / (wall * threads))
}

/// Below this share of its cores ([`cpu_share`]) a run had other work on them: the time table names
/// such runs, and the estimates take a one-thread one at its CPU seconds ([`alone_seconds`]).
pub const BUSY_SHARE: f64 = 0.9;

/// What a finished job's wall seconds would have been with its cores to itself, as far as its record
/// says: a one-thread run that had under [`BUSY_SHARE`] of its core ran its work in its CPU seconds,
/// the rest of its wall time waiting for the core (another process's); any other run, its wall seconds
/// (a run of two threads spends some of its time on one, so its CPU seconds do not give its wall
/// seconds alone). `result`: its result.json. None without wall seconds.
pub fn alone_seconds(result: &serde_json::Value) -> Option<f64> {
    let wall = result["wall_seconds"].as_f64()?;
    let shared = result["torch_threads"].as_u64() == Some(1) && cpu_share(result).is_some_and(|s| s > 0.0 && s < BUSY_SHARE);
    Some(if shared { result["cpu_seconds"].as_f64()? } else { wall })
}

/// The CPU model a finished job (`dir`, its `result`) ran on: its result.json's `machine.cpu_model`
/// (as the worker reads it from /proc/cpuinfo), else, for a job from before the worker recorded it,
/// the model in its provenance.json where the local backend ran it (lierl read it on the host that
/// ran the worker; a Slurm job's provenance is the submitting host's, so it does not count); None
/// where neither says. A run resumed on other CPU models than it began on (result.json's `segments`)
/// is "A + B", the models in the order they ran it: its seconds and its last digits are no one
/// model's.
pub fn recorded_cpu(dir: &Path, result: &serde_json::Value) -> Option<String> {
    let known = |m: &str| !m.is_empty() && m != "unknown" && m != std::env::consts::ARCH;
    let mut models: Vec<&str> = Vec::new();
    for part in result["segments"].as_array().into_iter().flatten() {
        if let Some(model) = part["cpu_model"].as_str().filter(|m| known(m) && !models.contains(m)) {
            models.push(model);
        }
    }
    if models.len() > 1 {
        return Some(models.join(" + "));
    }
    if let Some(model) = result["machine"]["cpu_model"].as_str().filter(|m| known(m)) {
        return Some(model.to_owned());
    }
    let provenance: serde_json::Value = serde_json::from_str(&fs::read_to_string(dir.join("provenance.json")).ok()?).ok()?;
    if provenance["backend"].as_str().unwrap_or("local") != "local" {
        return None;
    }
    // Collapsed as the worker writes it, so that the two sources compare as strings.
    let model = provenance["cpu_model"].as_str()?.split_whitespace().collect::<Vec<_>>().join(" ");
    known(&model).then_some(model)
}

/// The last `STDERR_TAIL_LINES` lines of a job's `stderr.log`, each cut at `MAX_LINE_BYTES`,
/// decoded lossily; only the file's end is read, so a huge log costs no memory.
pub fn stderr_tail(dir: &Path) -> String {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut file) = fs::File::open(dir.join("stderr.log")) else { return String::new() };
    let keep = (STDERR_TAIL_LINES * (MAX_LINE_BYTES + 1)) as u64;
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    let mut bytes = Vec::new();
    if file.seek(SeekFrom::Start(len.saturating_sub(keep))).is_err() || file.read_to_end(&mut bytes).is_err() {
        return String::new();
    }
    let text = String::from_utf8_lossy(&bytes);
    let lines: Vec<&str> = text.lines().collect();
    let tail = &lines[lines.len().saturating_sub(STDERR_TAIL_LINES)..];
    tail.iter()
        .map(|l| if l.len() > MAX_LINE_BYTES { &l[..l.floor_char_boundary(MAX_LINE_BYTES)] } else { l })
        .collect::<Vec<_>>()
        .join("\n")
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

/// Write `contents` to `path` through a temporary file beside it, renamed over `path` (atomic: a
/// crash leaves the old file or the new one). The temporary has a fresh name and is created
/// exclusively (O_EXCL: an existing file or symlink of that name is never followed or written), and
/// it is removed again if writing fails (a full disk leaves nothing behind).
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), StoreError> {
    use std::io::Write;
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.subsec_nanos()).unwrap_or(0);
    for attempt in 0..16 {
        let unique = format!(".{name}.{}.{}.{nanos}.{attempt}.tmp", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed));
        let tmp = path.with_file_name(unique);
        let mut file = match fs::OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(file) => file,
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(StoreError::Io { path: tmp, error: e }),
        };
        let written = file.write_all(contents).and_then(|_| file.sync_data());
        drop(file);
        if let Err(e) = written.and_then(|_| fs::rename(&tmp, path)) {
            let _ = fs::remove_file(&tmp);
            return Err(StoreError::Io { path: path.to_owned(), error: e });
        }
        return Ok(());
    }
    Err(StoreError::Io { path: path.to_owned(), error: io::Error::new(io::ErrorKind::AlreadyExists, "no free temporary name") })
}

/// The settings a job file on disk holds other than the grid's job now, as ": changed: path old → new,
/// …" (at most six named), for the refusal of a directory with other settings.
fn changed_settings(on_disk: &serde_json::Value, job: &Job) -> String {
    fn leaves(value: &serde_json::Value, prefix: &str, out: &mut BTreeMap<String, String>) {
        match value.as_object() {
            Some(map) => map.iter().for_each(|(k, v)| leaves(v, &if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") }, out)),
            None => {
                out.insert(prefix.to_string(), value.to_string());
            }
        }
    }
    let (mut old, mut new) = (BTreeMap::new(), BTreeMap::new());
    leaves(on_disk, "", &mut old);
    leaves(&serde_json::to_value(job).expect("a job serialises"), "", &mut new);
    let skip = |k: &str| k == "job_id" || k == "sweep" || k.starts_with("checkpoint.");
    let keys: std::collections::BTreeSet<&String> = old.keys().chain(new.keys()).filter(|k| !skip(k)).collect();
    let absent = "(none)".to_string();
    let changed: Vec<String> = keys
        .into_iter()
        .filter_map(|k| {
            let (a, b) = (old.get(k).unwrap_or(&absent), new.get(k).unwrap_or(&absent));
            (a != b).then(|| format!("{k} {a} → {b}"))
        })
        .collect();
    match changed.len() {
        0 => String::new(),
        n if n <= 6 => format!(": changed: {}", changed.join(", ")),
        n => format!(": changed: {}, and {} more", changed[..6].join(", "), n - 6),
    }
}

/// Removes the temporaries `write_atomic` left in `dir` when its process was killed mid-write
/// (`.NAME.PID.….tmp` of a PID that is no longer alive): they are no result, and `git add -f` of a
/// finished job directory would commit them.
pub fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(inner) = name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")) else { continue };
        // NAME may hold dots itself: the PID is the fourth field from the end (PID.COUNTER.NANOS.ATTEMPT).
        let fields: Vec<&str> = inner.rsplitn(5, '.').collect();
        let Some(pid) = fields.get(3).and_then(|p| p.parse::<i32>().ok()) else { continue };
        // SAFETY: kill(2) with signal 0 only asks whether the process exists.
        let alive = pid == std::process::id() as i32 || unsafe { libc::kill(pid, 0) } == 0 || io::Error::last_os_error().raw_os_error() == Some(libc::EPERM);
        if fields.len() == 5 && !alive {
            let _ = fs::remove_file(entry.path());
        }
    }
}

/// The state of every job; a job directory holding other settings (or a damaged job file) is an
/// error, or with `set_aside` is moved under the results' `replaced/` folder (nothing is deleted)
/// and run anew. An error `set_aside` cannot help with (an unreadable file) says what would.
///
/// With `run` (what `lierl run` does, under its lock; `plan` only reads): a finished job whose
/// `job.json` was deleted gets it back from the grid (its DONE and metrics name the job id, the hash
/// of the grid's settings), and a job with no directory whose finished result was set aside under
/// `replaced/` (the grid switched back to settings it ran before) is moved back instead of run again.
pub fn classify(jobs: &[Job], results: &Path, set_aside: bool, run: bool) -> Result<Vec<(Job, JobState)>, StoreError> {
    let mut states = Vec::new();
    let mut movable = Vec::new();
    let mut stuck = Vec::new();
    for job in jobs {
        if run {
            remove_stale_temporaries(&job.dir(results));
        }
        match state_of(job, results, run) {
            Ok(JobState::New) if run => states.push((job.clone(), bring_back(job, results)?)),
            Ok(state) => states.push((job.clone(), state)),
            Err(e @ (StoreError::Conflict { .. } | StoreError::Corrupt { .. })) if set_aside => {
                let dir = job.dir(results);
                let name = match &e {
                    StoreError::Conflict { found, .. } => found.clone(),
                    _ => format!("damaged-{}-{}", job.job_id, now().replace(':', "")),
                };
                let target = free_name(&results.join("replaced").join(&name));
                let parent = target.parent().expect("has a parent");
                fs::create_dir_all(parent).map_err(io_err(parent))?;
                fs::rename(&dir, &target).map_err(|error| StoreError::Io {
                    path: dir.clone(),
                    error: io::Error::new(error.kind(), format!("setting it aside as {}: {error}", target.display())),
                })?;
                crate::errln!("set aside {} ({e}) as {}", dir.display(), target.display());
                states.push((job.clone(), bring_back(job, results)?));
            }
            Err(e @ (StoreError::Conflict { .. } | StoreError::Corrupt { .. })) => movable.push(e.to_string()),
            Err(e) => stuck.push(e.to_string()),
        }
    }
    if movable.is_empty() && stuck.is_empty() {
        return Ok(states);
    }
    let n = movable.len() + stuck.len();
    let shown: Vec<_> = stuck.iter().chain(&movable).take(5).cloned().collect();
    let mut hint = Vec::new();
    if !movable.is_empty() {
        hint.push(format!(
            "`lierl run --set-aside-changed` moves the {} director{} of other settings or with a damaged job file under replaced/ and runs the grid's settings there",
            movable.len(),
            if movable.len() == 1 { "y" } else { "ies" }
        ));
    }
    if !stuck.is_empty() {
        hint.push(format!("{} could not be read: fix its permissions or the filesystem, then run again", stuck.len()));
    }
    Err(StoreError::Unrunnable(format!("{n} job(s) cannot be run:\n  {}\n({})", shown.join("\n  "), hint.join("; "))))
}


/// `path`, or `path-2`, `path-3`, … where an earlier set-aside copy already took the name.
fn free_name(path: &Path) -> PathBuf {
    let mut candidate = path.to_owned();
    let mut k = 2;
    while candidate.symlink_metadata().is_ok() {
        candidate = path.with_file_name(format!("{}-{k}", path.file_name().unwrap_or_default().to_string_lossy()));
        k += 1;
    }
    candidate
}

/// A new job's state after looking under `replaced/` for its finished result: moved back (Done), or New.
fn bring_back(job: &Job, results: &Path) -> Result<JobState, StoreError> {
    let kept = results.join("replaced").join(&job.job_id);
    let dir = job.dir(results);
    if dir.symlink_metadata().is_ok() || finished(&kept) != Finished::Done(job.job_id.clone()) {
        return Ok(JobState::New);
    }
    let parent = dir.parent().expect("a job directory has a parent");
    fs::create_dir_all(parent).map_err(io_err(parent))?;
    fs::rename(&kept, &dir).map_err(io_err(&kept))?;
    crate::errln!("moved {} back to {}: the grid's settings are those it finished with", kept.display(), dir.display());
    Ok(JobState::Done)
}

/// The state of `job` in `results`; with `restore`, a finished job's deleted `job.json` is written
/// back from the grid (see [`classify`]).
pub fn state_of(job: &Job, results: &Path, restore: bool) -> Result<JobState, StoreError> {
    let dir = job.dir(results);
    let job_file = dir.join(JOB_FILE);
    let text = match fs::read_to_string(&job_file) {
        Ok(text) => text,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return without_job_file(job, &dir, restore),
        Err(e) => return Err(StoreError::Io { path: job_file, error: e }),
    };
    let on_disk: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| StoreError::Corrupt { path: job_file.clone(), message: e.to_string() })?;
    let found = on_disk.get("job_id").and_then(|v| v.as_str()).unwrap_or("").to_string();
    if found != job.job_id {
        let why = match on_disk.get("schema_version").and_then(|v| v.as_u64()) {
            Some(v) if v < job.schema_version => format!(
                ": it was made under job schema {v}, this lierl writes schema {} ({})",
                job.schema_version,
                if v == 1 { crate::job::SCHEMA_1_CHANGES } else { "see docs/protocol.md" }
            ),
            _ => changed_settings(&on_disk, job),
        };
        return Err(StoreError::Conflict { dir, found, expected: job.job_id.clone(), why });
    }
    // The id matches; the settings must too: a job file edited by hand (its id kept) would run, or
    // stand as the result of, settings the grid does not give.
    let edited = |message: String| StoreError::Corrupt { path: job_file.clone(), message };
    let written: Job = serde_json::from_value(on_disk).map_err(|e| edited(e.to_string()))?;
    let hashed = written.identity();
    if hashed != job.job_id {
        return Err(edited(format!(
            "its settings were changed after lierl wrote it (they hash to {hashed}, not to its job_id {})",
            job.job_id
        )));
    }
    match finished(&dir) {
        Finished::Done(id) if id == job.job_id => return Ok(JobState::Done),
        Finished::Damaged(problem) => {
            // A DONE without sound metrics is not a result: it runs again (`prepare` clears the
            // marker when it starts; reading the state changes nothing).
            let failure = Failure {
                job_id: job.job_id.clone(),
                attempts: 0,
                exit: format!("corrupt result ({problem}); it runs again"),
                stderr_tail: String::new(),
            };
            return Ok(JobState::Partial { failure: Some(failure) });
        }
        _ => {}
    }
    let failure = fs::read_to_string(dir.join(FAILED_FILE)).ok().and_then(|t| serde_json::from_str(&t).ok());
    Ok(JobState::Partial { failure })
}

/// A job directory without its `job.json`: nothing there (New); a finished result of this very job
/// (DONE and metrics of its id: Done, the job file written back with `restore`); or files lierl
/// cannot attribute to settings, which are not overwritten (Corrupt: `--set-aside-changed` moves them).
fn without_job_file(job: &Job, dir: &Path, restore: bool) -> Result<JobState, StoreError> {
    let held: Vec<&str> = std::iter::once(DONE_FILE).chain(RESULT_FILES).filter(|f| dir.join(f).exists()).collect();
    if held.is_empty() {
        return Ok(JobState::New);
    }
    let done = fs::read_to_string(dir.join(DONE_FILE)).map(|t| t.trim() == job.job_id).unwrap_or(false);
    if done && metrics_problem(dir, &job.job_id).is_none() {
        if restore {
            write_atomic(&dir.join(JOB_FILE), job_text(job).as_bytes())?;
            crate::errln!("restored {} of a finished job from the grid (its DONE and metrics are of job {})", dir.join(JOB_FILE).display(), job.job_id);
        }
        return Ok(JobState::Done);
    }
    Err(StoreError::Corrupt {
        path: dir.join(JOB_FILE),
        message: format!("it is missing, and the directory holds {} of no job lierl can name; nothing was overwritten", held.join(", ")),
    })
}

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

fn metrics_problem(dir: &Path, id: &str) -> Option<String> {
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

/// Create the job's directory and write its job file (unchanged if it is already there).
pub fn prepare(job: &Job, results: &Path) -> Result<PathBuf, StoreError> {
    let dir = job.dir(results);
    fs::create_dir_all(&dir).map_err(io_err(&dir))?;
    // The job is about to (re)run: a marker of a damaged result goes now, not when it is read.
    if matches!(finished(&dir), Finished::Damaged(_)) {
        let _ = fs::remove_file(dir.join(DONE_FILE));
    }
    // Written, or written again where it says other than the grid does now in what does not change
    // the job's identity (the sweep's name, the checkpoint interval; classify has refused any other
    // difference): the worker reads these from it.
    let path = dir.join(JOB_FILE);
    let text = job_text(job);
    if fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
        write_atomic(&path, text.as_bytes())?;
    }
    Ok(path)
}

/// A job file's text, as lierl writes it.
fn job_text(job: &Job) -> String {
    serde_json::to_string_pretty(job).expect("a job serialises") + "\n"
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
    /// Where and from what the last `lierl run` ran (absent in records of older versions).
    #[serde(default)]
    pub provenance: Option<Provenance>,
    /// The grid's variants, each a folder of the sweep's directory, in the grid's order (absent for a
    /// grid without axes).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub variants: Vec<String>,
    /// The variant the report compares the others with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<String>,
    /// The last `lierl run`'s `--set` overrides, "PATH=VALUE" each.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub overrides: Vec<String>,
}

/// What a sweep's record says of its grid beyond its name: variants, baseline, overrides.
#[derive(Debug, Clone, Default)]
pub struct SweepLayout {
    pub variants: Vec<String>,
    pub baseline: Option<String>,
    pub overrides: Vec<String>,
}

/// The commit this lierl binary was built from, whether its sources (src, build.rs, Cargo.*)
/// differed from it, and the git tree hash of `src` at that commit (build.rs embeds them).
pub const BUILD_COMMIT: &str = env!("LIERL_BUILD_COMMIT");
pub const BUILD_DIRTY: bool = const_str_eq(env!("LIERL_BUILD_DIRTY"), "true");
pub const BUILD_SOURCE_TREE: &str = env!("LIERL_BUILD_SOURCE_TREE");

const fn const_str_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// The environment a worker gets so that it can record (and check) the lierl build that launched it.
pub fn build_env() -> [(&'static str, String); 3] {
    [
        ("LIERL_BUILD_COMMIT", BUILD_COMMIT.to_string()),
        ("LIERL_BUILD_DIRTY", BUILD_DIRTY.to_string()),
        ("LIERL_BUILD_SOURCE_TREE", BUILD_SOURCE_TREE.to_string()),
    ]
}

/// Where this binary's build and its checkout disagree: None when they agree or cannot be compared
/// (no git, or the binary runs away from its source checkout).
pub fn build_mismatch() -> Option<String> {
    let source = Path::new(env!("CARGO_MANIFEST_DIR"));
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .arg("-C")
            .arg(source)
            .args(args)
            .stderr(std::process::Stdio::null())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    if BUILD_DIRTY {
        let mut problem = format!("lierl was built from uncommitted changes to its sources (at commit {BUILD_COMMIT})");
        // Built, then committed (the commit itself does not rebuild the binary): say how to name it.
        if let Some(head) = git(&["rev-parse", "HEAD"]).filter(|h| h != BUILD_COMMIT) {
            let _ = std::fmt::Write::write_fmt(&mut problem, format_args!("; the checkout is at commit {head} since: rebuild it (make build) so that results name that commit"));
        }
        return Some(problem);
    }
    let tree = git(&["rev-parse", "HEAD:src"])?;
    if BUILD_SOURCE_TREE != "unknown" && tree != BUILD_SOURCE_TREE {
        let head = git(&["rev-parse", "HEAD"]).unwrap_or_default();
        return Some(format!(
            "lierl was built at commit {BUILD_COMMIT}, but its checkout {} is at {head} with other sources: \
             rebuild it (make setup) so that results name the code that ran",
            source.display()
        ));
    }
    None
}

/// What produced a result: the code (the commit lierl was built from and whether its sources had
/// changes then; `code_mismatch` where the checkout has moved on since), lierl's version, the
/// machine, and when.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Provenance {
    pub lierl_version: String,
    pub git_commit: Option<String>,
    pub git_dirty: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code_mismatch: Option<String>,
    pub host: String,
    pub cpu_model: String,
    /// When that `lierl run` started (`started` in records of older versions, where a job's
    /// provenance.json then held two "started" keys).
    #[serde(rename = "run_started", alias = "started")]
    pub started: String,
}

impl Provenance {
    /// This binary's build and this machine.
    pub fn here() -> Provenance {
        let known = BUILD_COMMIT != "unknown";
        let git_commit = known.then(|| BUILD_COMMIT.to_string());
        let git_dirty = known.then_some(BUILD_DIRTY);
        let cpu_model = fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| t.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split(':').nth(1)).map(|m| m.trim().to_string()))
            .unwrap_or_else(|| std::env::consts::ARCH.to_string());
        Provenance {
            lierl_version: env!("CARGO_PKG_VERSION").into(),
            git_commit,
            git_dirty,
            code_mismatch: build_mismatch(),
            host: hostname(),
            cpu_model,
            started: now(),
        }
    }
}

/// One job's provenance, kept beside its results: the `lierl run` that ran it (code, machine), and
/// its attempt. The local backend writes it when the job ends (its cores, attempts, start and end);
/// the Slurm backend when it submits the job (its array task and how many times it was submitted;
/// the compute node and its cores are in the worker's result.json).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobProvenance {
    pub job_id: String,
    #[serde(flatten)]
    pub sweep: Provenance,
    /// "local" or "slurm" (absent in records of older versions: local).
    #[serde(default = "local_backend")]
    pub backend: String,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cores: Vec<usize>,
    pub attempts: u32,
    /// Local: when the job started; Slurm: when it was submitted.
    pub started: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finished: Option<String>,
    /// `<array id>_<index>` of the Slurm array task that runs the job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slurm_task: Option<String>,
}

fn local_backend() -> String {
    "local".into()
}

impl JobProvenance {
    /// The record of `job`, run by `sweep`'s lierl on `backend`, in its `attempts`-th attempt since
    /// `started`; cores, end and Slurm task are filled in by the backend that knows them.
    pub fn new(job: &Job, sweep: &Provenance, backend: &str, attempts: u32, started: String) -> JobProvenance {
        JobProvenance {
            job_id: job.job_id.clone(),
            sweep: sweep.clone(),
            backend: backend.into(),
            cores: Vec::new(),
            attempts,
            started,
            finished: None,
            slurm_task: None,
        }
    }
}

pub fn write_job_provenance(job: &Job, results: &Path, record: &JobProvenance) -> Result<(), StoreError> {
    let text = serde_json::to_string_pretty(record).expect("a record serialises") + "\n";
    write_atomic(&job.dir(results).join("provenance.json"), text.as_bytes())
}

/// The sweep's record in `results` (its name, grid file, provenance) and a copy of the grid's text.
pub fn write_sweep(
    results: &Path, name: &str, grid_path: &Path, grid_source: &str, provenance: &Provenance, layout: &SweepLayout,
) -> Result<(), StoreError> {
    fs::create_dir_all(results).map_err(io_err(results))?;
    let record = SweepRecord {
        name: name.to_string(),
        grid: grid_path.to_path_buf(),
        lierl_version: env!("CARGO_PKG_VERSION").into(),
        provenance: Some(provenance.clone()),
        variants: layout.variants.clone(),
        baseline: layout.baseline.clone(),
        overrides: layout.overrides.clone(),
    };
    let text = serde_json::to_string_pretty(&record).expect("a record serialises") + "\n";
    write_atomic(&results.join(SWEEP_FILE), text.as_bytes())?;
    write_atomic(&results.join("grid.toml"), grid_source.as_bytes())
}

/// The sweeps at `dir`: itself if it is a sweep's results directory, and the sweeps directly inside
/// it (a folder of sweeps, or a sweep with another's results in a subfolder), by name and directory,
/// sorted. Never deeper: a folder of other data is not walked.
pub fn sweeps_in(dir: &Path) -> Result<Vec<(String, PathBuf)>, StoreError> {
    let mut sweeps = Vec::new();
    if let Some(record) = load_sweep(dir)? {
        sweeps.push((record.name, dir.to_owned()));
    }
    for entry in fs::read_dir(dir).map_err(io_err(dir))? {
        let path = entry.map_err(io_err(dir))?.path();
        if let Some(record) = load_sweep(&path)? {
            sweeps.push((record.name, path));
        }
    }
    sweeps.sort();
    Ok(sweeps)
}

/// The sweep record of `dir`: None where there is none, an error naming the file where one is
/// there but is not a sweep record (so a damaged file is not mistaken for "no sweep here").
pub fn load_sweep(dir: &Path) -> Result<Option<SweepRecord>, StoreError> {
    let path = dir.join(SWEEP_FILE);
    let Ok(text) = fs::read_to_string(&path) else { return Ok(None) };
    let record: SweepRecord = serde_json::from_str(&text).map_err(|e| StoreError::SweepRecord { path: path.clone(), message: e.to_string() })?;
    // The name becomes a folder of the report's output: checked where it is read, too.
    check_sweep_name(&record.name).map_err(|error| StoreError::SweepName { path: path.clone(), error })?;
    Ok(Some(record))
}

/// Whether `results` can be the results directory of sweep `name`: a directory or nothing yet (it is
/// created), and not a folder of other sweeps (`lierl status DIR` would count their jobs in this
/// sweep). The error names the fix.
pub fn check_results_dir(results: &Path, name: &str) -> Result<(), StoreError> {
    results_dir_problem(results, name)?.map_or(Ok(()), |problem| Err(StoreError::NotItsResults(problem)))
}

/// Why `results` cannot be sweep `name`'s results directory, if it cannot ([`check_results_dir`]).
fn results_dir_problem(results: &Path, name: &str) -> Result<Option<String>, StoreError> {
    if results.exists() && !results.is_dir() {
        return Ok(Some(format!("the results directory {} is a file, not a directory: give the sweep another `results` (or --results DIR)", results.display())));
    }
    if results.join(SWEEP_FILE).is_file() {
        // The sweep's own directory, or another sweep's: its record names which.
        return match load_sweep(results)? {
            Some(record) if record.name != name => Ok(Some(format!(
                "{} holds the results of sweep {:?} (its {SWEEP_FILE}), not of {name:?}: a sweep's results directory is \
                 its own; give this grid another `results` (or --results {}), or, if it is that sweep renamed, put the new \
                 name into {} too",
                results.display(),
                record.name,
                results.with_file_name(name).display(),
                results.join(SWEEP_FILE).display()
            ))),
            _ => Ok(None),
        };
    }
    // Inside another sweep's directory a sweep of its own is kept apart (its sweep.json), but one
    // whose directory already holds that sweep's jobs (its task folder, say) would count them as its own.
    let holds_jobs = results.is_dir() && job_dirs(results).is_ok_and(|dirs| !dirs.is_empty());
    if let (true, Ok(absolute)) = (holds_jobs, std::path::absolute(results)) {
        if let Some(outer) = absolute.ancestors().skip(1).find(|a| a.join(SWEEP_FILE).is_file()) {
            let other = load_sweep(outer).ok().flatten().map_or_else(|| "another sweep".to_string(), |r| format!("sweep {:?}", r.name));
            return Ok(Some(format!(
                "{} is inside the results directory of {other} ({}) and holds that sweep's jobs, which this sweep would \
                 count as its own; give this grid a `results` of its own (e.g. {})",
                results.display(),
                outer.display(),
                outer.with_file_name(name).display()
            )));
        }
    }
    let mut others: Vec<String> = fs::read_dir(results)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().join(SWEEP_FILE).is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    if !others.is_empty() {
        others.sort();
        return Ok(Some(format!(
            "{} is a folder of other sweeps' results ({}): a sweep's results directory is its own; use --results {}",
            results.display(),
            others.join(", "),
            results.join(name).display()
        )));
    }
    Ok(None)
}

/// A sweep's name is one path component of a safe character set: letters, digits, `.`, `_` and
/// `-`, starting with a letter or digit, at most 128 characters (so never `..`, never a path).
pub fn check_sweep_name(name: &str) -> Result<(), BadSweepName> {
    let ok = !name.is_empty()
        && name.len() <= 128
        && name.chars().next().is_some_and(|c| c.is_ascii_alphanumeric())
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(BadSweepName(name.to_string()))
    }
}

/// Folders under a results directory that never hold jobs of the sweep: jobs whose settings changed
/// (set aside by `lierl run --set-aside-changed`), the workers' checkpoints, saved policies and
/// TensorBoard files, the Slurm backend's files.
pub const NOT_JOBS: [&str; 5] = ["replaced", "checkpoint", "policy", "tensorboard", "slurm"];

/// The files that make a finished job's result (its job file, metrics, logs, records), sorted: every
/// plain file of its folder and no folder (`checkpoint/` while it runs, `policy/` with its saved
/// policies, megabytes a job, which `lierl eval` reads and git does not keep), nor a temporary `*.tmp`.
pub fn result_files(dir: &Path) -> Result<Vec<PathBuf>, StoreError> {
    let mut files = Vec::new();
    for entry in fs::read_dir(dir).map_err(io_err(dir))? {
        let entry = entry.map_err(io_err(dir))?;
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if path.is_file() && !name.ends_with(".tmp") {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// Every job directory (one holding a job file or a DONE marker) under `root`, at any depth, sorted;
/// where `root` is a sweep's directory, one inside it holding its own `sweep.json` (another sweep)
/// is not entered.
pub fn job_dirs(root: &Path) -> Result<Vec<PathBuf>, StoreError> {
    let mut seen = std::collections::HashSet::new();
    seen.insert(fs::canonicalize(root).unwrap_or_else(|_| root.to_owned()));
    let mut found = Vec::new();
    let mut stack = vec![root.to_owned()];
    let in_a_sweep = root.join(SWEEP_FILE).is_file();
    // A folder that disappears while it is walked (another lierl setting jobs aside, a user's
    // `rm -r`) is skipped: it holds no job any more. Only the root itself must be there.
    let gone = |e: &io::Error| e.kind() == io::ErrorKind::NotFound;
    while let Some(dir) = stack.pop() {
        let mut is_job = false;
        let entries = match fs::read_dir(&dir) {
            Err(e) if gone(&e) && dir != root => continue,
            other => other.map_err(io_err(&dir))?,
        };
        for entry in entries {
            let entry = match entry {
                Err(e) if gone(&e) => continue,
                other => other.map_err(io_err(&dir))?,
            };
            let path = entry.path();
            // Symlinked directories are followed (as `run` and `plan` do, reaching a job by its
            // path), once each: a link back up the tree is not walked twice.
            let is_dir = match entry.file_type() {
                Err(e) if gone(&e) => continue,
                Err(e) => return Err(io_err(&path)(e)),
                Ok(t) if t.is_symlink() => fs::metadata(&path).is_ok_and(|m| m.is_dir()),
                Ok(t) => t.is_dir(),
            };
            if is_dir {
                let canonical = fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
                // Another sweep's results directory inside this sweep's holds its jobs, not this
                // sweep's (a folder of sweeps is walked into all of them).
                let other_sweep = in_a_sweep && path.join(SWEEP_FILE).is_file();
                if !entry.file_name().to_str().is_some_and(|n| NOT_JOBS.contains(&n)) && !other_sweep && seen.insert(canonical) {
                    stack.push(path);
                }
            } else if entry.file_name() == JOB_FILE || entry.file_name() == DONE_FILE {
                is_job = true;
            }
        }
        if is_job {
            found.push(dir);
        }
    }
    found.sort();
    Ok(found)
}

/// What is wrong with a job directory found in a sweep's tree that is not where its job lives
/// (task/state/action/seed-N, its key): a copy (`cp -r seed-0 seed-0.bak`) is not a second run of
/// the job, and would count as an extra seed. None for a job in its place (or no readable job file).
pub fn misplaced(dir: &Path) -> Option<String> {
    let text = fs::read_to_string(dir.join(JOB_FILE)).ok()?;
    let header: crate::job::JobHeader = serde_json::from_str(&text).ok()?;
    let depth = header.key().split('/').count();
    let tail: Vec<String> = dir.components().rev().take(depth).map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
    let here = tail.into_iter().rev().collect::<Vec<_>>().join("/");
    (here != header.key()).then(|| {
        format!("a copy of job {} ({}), whose place is its key: not counted; delete it or move it out of the results", header.job_id, header.key())
    })
}

/// The env steps a job that has not finished has behind it: the last evaluation in its eval.csv
/// (0 where it has none; a partial job resumes from its checkpoint, at or a little before it).
pub fn steps_done(job: &Job, results: &Path) -> u64 {
    let Ok(text) = std::fs::read_to_string(job.dir(results).join("eval.csv")) else { return 0 };
    let mut lines = text.lines();
    let Some(column) = lines.next().and_then(|header| header.split(',').position(|c| c == "env_steps")) else { return 0 };
    lines.filter_map(|line| line.split(',').nth(column)?.parse::<u64>().ok()).max().unwrap_or(0).min(job.total_steps)
}

/// Every finished job directory under `root` (the `finished` rule), in its place, sorted.
pub fn finished_job_dirs(root: &Path) -> Result<Vec<PathBuf>, StoreError> {
    Ok(job_dirs(root)?.into_iter().filter(|d| matches!(finished(d), Finished::Done(_)) && misplaced(d).is_none()).collect())
}

/// Seconds since the Unix epoch as an RFC 3339 UTC timestamp ("2026-12-12T19:03:46Z").
pub fn timestamp(t: std::time::SystemTime) -> String {
    let secs = t.duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs() as i64).unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

pub fn now() -> String {
    timestamp(std::time::SystemTime::now())
}

/// A [`timestamp`] back to seconds since the Unix epoch; None for any other text.
pub fn epoch_seconds(text: &str) -> Option<i64> {
    let b = text.as_bytes();
    if b.len() != 20 || b[4] != b'-' || b[7] != b'-' || b[10] != b'T' || b[13] != b':' || b[16] != b':' || b[19] != b'Z' {
        return None;
    }
    let num = |r: std::ops::Range<usize>| text.get(r)?.parse::<i64>().ok();
    let (year, month, day) = (num(0..4)?, num(5..7)?, num(8..10)?);
    let (h, m, sec) = (num(11..13)?, num(14..16)?, num(17..19)?);
    if !(1..=12).contains(&month) || !(1..=31).contains(&day) || h > 23 || m > 59 || sec > 60 {
        return None;
    }
    // Days since 1970-01-01 from the civil date (Howard Hinnant's algorithm, the inverse of `timestamp`'s).
    let y = year - i64::from(month <= 2);
    let era = y.div_euclid(400);
    let yoe = y.rem_euclid(400);
    let mp = (month + 9) % 12;
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    Some(days * 86_400 + h * 3600 + m * 60 + sec)
}

/// A finished job's start-up: the seconds its one attempt took outside the worker's own wall clock
/// (provenance's `started` to `finished`, less result.json's `wall_seconds`: the interpreter, torch's
/// import, the environments' construction). None for a job resumed or retried (its wall clock spans
/// attempts), or without the records.
pub fn startup_seconds(dir: &Path) -> Option<f64> {
    let read = |name: &str| -> Option<serde_json::Value> { serde_json::from_str(&std::fs::read_to_string(dir.join(name)).ok()?).ok() };
    let (provenance, result) = (read("provenance.json")?, read("result.json")?);
    if provenance.get("attempts").and_then(|a| a.as_u64()) != Some(1) || result.get("resumed_from").is_some_and(|r| !(r.is_null() || r.as_array().is_some_and(|a| a.is_empty()))) {
        return None;
    }
    let span = epoch_seconds(provenance.get("finished")?.as_str()?)? - epoch_seconds(provenance.get("started")?.as_str()?)?;
    let outside = span as f64 - result.get("wall_seconds")?.as_f64()?;
    // Whole seconds against a float: a start-up of under a second reads as up to one below zero.
    (-1.0..600.0).contains(&outside).then_some(outside.max(0.0))
}

/// When this machine last booted, as a [`timestamp`] (/proc/stat's `btime`; `LIERL_BOOT_TIME`, a
/// timestamp, stands in for it in tests); None where it cannot be read.
pub fn boot_time() -> Option<String> {
    if let Ok(given) = std::env::var("LIERL_BOOT_TIME") {
        return Some(given);
    }
    let stat = fs::read_to_string("/proc/stat").ok()?;
    let seconds: u64 = stat.lines().find_map(|l| l.strip_prefix("btime "))?.trim().parse().ok()?;
    Some(timestamp(std::time::UNIX_EPOCH + std::time::Duration::from_secs(seconds)))
}

/// Whether the finished job in `dir` ran on this machine since it booted (`boot`, [`boot_time`]):
/// its provenance.json says the local backend on this host started its last attempt after the boot.
/// Machines of one CPU model differ in speed (two AMD EPYC VMs of this project's: ~1.7×), and the
/// model is all a result records of the machine; a job run here since the boot is this machine's
/// own measure. (A checkpoint its last attempt resumed from lives in the results, never committed,
/// so it was made here too, unless results were copied in from elsewhere.)
pub fn ran_here_since(dir: &Path, boot: &str) -> bool {
    let Ok(text) = fs::read_to_string(dir.join("provenance.json")) else { return false };
    let Ok(record) = serde_json::from_str::<serde_json::Value>(&text) else { return false };
    // Timestamps are `timestamp`'s fixed-width UTC form: they compare as strings.
    let started = record["started"].as_str().unwrap_or("");
    record["backend"].as_str().unwrap_or("local") == "local" && record["host"].as_str() == Some(hostname().as_str()) && started.len() == boot.len() && started >= boot
}

/// A running job's marker: which worker process, on which cores, since when.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Running {
    pub job_id: String,
    pub pid: u32,
    pub cores: Vec<usize>,
    pub started: String,
}

pub fn write_running(job: &Job, dir: &Path, pid: u32, cores: &[usize]) -> Result<(), StoreError> {
    let record = Running { job_id: job.job_id.clone(), pid, cores: cores.to_vec(), started: now() };
    let text = serde_json::to_string_pretty(&record).expect("a record serialises") + "\n";
    write_atomic(&dir.join(RUNNING_FILE), text.as_bytes())
}

pub fn read_running(dir: &Path) -> Option<Running> {
    serde_json::from_str(&fs::read_to_string(dir.join(RUNNING_FILE)).ok()?).ok()
}

/// An exclusive lock on a results directory, held while `lierl run` runs there (released when
/// dropped or when the process dies, as flock(2) locks are).
pub struct SweepLock {
    _file: fs::File,
}

/// Who holds a sweep's lock, as written into the lock file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LockHolder {
    pub pid: u32,
    pub host: String,
    pub since: String,
}

pub fn hostname() -> String {
    fs::read_to_string("/proc/sys/kernel/hostname").map(|h| h.trim().to_string()).unwrap_or_else(|_| "unknown".into())
}

/// Take the results directory's lock, or say who holds it.
pub fn lock(results: &Path) -> Result<SweepLock, StoreError> {
    use std::io::{Seek, Write};
    use std::os::fd::AsRawFd;
    fs::create_dir_all(results).map_err(|error| StoreError::ResultsDir { path: results.to_owned(), error })?;
    let path = results.join(LOCK_FILE);
    let mut file = fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|e| {
            StoreError::Unrunnable(format!(
                "cannot write the lock file {}: {e} (lierl writes every job's files under the results directory: make it writable, or give another --results)",
                path.display()
            ))
        })?;
    // SAFETY: flock on a file descriptor we own.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let holder: Option<LockHolder> = fs::read_to_string(&path).ok().and_then(|t| serde_json::from_str(&t).ok());
        return Err(StoreError::Locked(match holder {
            Some(h) => format!(
                "another `lierl run` (pid {} on {}, since {}) is running this sweep in {}; wait for it, or stop it and run again",
                h.pid, h.host, h.since, results.display()
            ),
            None => format!("another `lierl run` is running this sweep in {}", results.display()),
        }));
    }
    let holder = LockHolder { pid: std::process::id(), host: hostname(), since: now() };
    let _ = file.set_len(0);
    let _ = file.seek(std::io::SeekFrom::Start(0));
    let _ = file.write_all((serde_json::to_string(&holder).expect("serialises") + "\n").as_bytes());
    Ok(SweepLock { _file: file })
}

/// Whether some process holds the results directory's lock (a sweep is running there).
pub fn is_locked(results: &Path) -> Option<LockHolder> {
    use std::os::fd::AsRawFd;
    let path = results.join(LOCK_FILE);
    let file = fs::File::open(&path).ok()?;
    // SAFETY: flock on a file descriptor we own; a shared probe released at once.
    let free = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) } == 0;
    if free {
        unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_UN) };
        return None;
    }
    serde_json::from_str(&fs::read_to_string(&path).ok()?).ok()
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_jobs_startup_is_its_attempt_less_the_workers_wall_clock() {
        let dir = tempfile::tempdir().unwrap();
        let write = |attempts: u64, resumed: &str| {
            std::fs::write(dir.path().join("provenance.json"), format!(r#"{{"attempts": {attempts}, "started": "2026-12-24T14:06:06Z", "finished": "2026-12-24T14:21:42Z"}}"#)).unwrap();
            std::fs::write(dir.path().join("result.json"), format!(r#"{{"wall_seconds": 931.8, "resumed_from": {resumed}}}"#)).unwrap();
        };
        write(1, "[]");
        let startup = startup_seconds(dir.path()).unwrap();
        assert!((startup - (936.0 - 931.8)).abs() < 1e-9, "{startup}");
        write(2, "[]");
        assert_eq!(startup_seconds(dir.path()), None, "a retried job's wall clock spans attempts");
        write(1, "[32000]");
        assert_eq!(startup_seconds(dir.path()), None, "so does a resumed one's");
    }

    #[test]
    fn timestamps_read_back_to_their_seconds() {
        for secs in [0u64, 86_399, 951_782_400, 1_798_099_566, 4_102_444_800] {
            let t = std::time::UNIX_EPOCH + std::time::Duration::from_secs(secs);
            assert_eq!(epoch_seconds(&timestamp(t)), Some(secs as i64), "{}", timestamp(t));
        }
        assert_eq!(epoch_seconds("2026-12-24T14:06:06"), None);
        assert_eq!(epoch_seconds("2026-13-24T14:06:06Z"), None);
    }

    use super::*;

    /// A job ran here since the boot only where this host's local backend started its last attempt
    /// after the boot; a missing or torn record, a Slurm submission, another host or an earlier start
    /// is not this machine's.
    #[test]
    fn a_job_ran_here_since_the_boot_only_by_its_local_provenance() {
        let dir = tempfile::tempdir().unwrap();
        let boot = "2026-12-17T12:30:00Z";
        let record = |backend: &str, host: &str, started: &str| {
            let text = serde_json::json!({"backend": backend, "host": host, "started": started, "run_started": "2000-01-01T00:00:00Z"});
            fs::write(dir.path().join("provenance.json"), text.to_string()).unwrap();
        };
        assert!(!ran_here_since(dir.path(), boot), "no provenance.json");
        fs::write(dir.path().join("provenance.json"), "{\"backend\": \"lo").unwrap();
        assert!(!ran_here_since(dir.path(), boot), "a torn record");
        let here = hostname();
        record("local", &here, "2026-12-17T12:51:45Z");
        assert!(ran_here_since(dir.path(), boot), "the job's own start counts, not its run's");
        record("local", &here, "2026-12-17T12:30:00Z");
        assert!(ran_here_since(dir.path(), boot), "started in the boot's second");
        record("local", &here, "2026-12-17T12:29:59Z");
        assert!(!ran_here_since(dir.path(), boot), "before the boot");
        record("slurm", &here, "2026-12-17T12:51:45Z");
        assert!(!ran_here_since(dir.path(), boot), "submitted to Slurm: the node ran it");
        record("local", &format!("{here}-elsewhere"), "2026-12-17T12:51:45Z");
        assert!(!ran_here_since(dir.path(), boot), "another host");
        record("local", &here, "yesterday");
        assert!(!ran_here_since(dir.path(), boot), "not a timestamp");
        let booted = boot_time().expect("Linux has /proc/stat's btime, or LIERL_BOOT_TIME");
        assert!(booted.len() == boot.len() && booted.ends_with('Z') && booted <= now(), "{booted}");
    }

    /// A job's CPU is its result's record, else (a job from before the worker recorded it) what lierl
    /// recorded where it ran the worker itself, never a Slurm submitter's, never the bare architecture.
    #[test]
    fn a_jobs_cpu_is_its_results_record_else_its_local_provenance() {
        let dir = tempfile::tempdir().unwrap();
        let result = |model: Option<&str>| match model {
            Some(m) => serde_json::json!({"machine": {"cpu_model": m}}),
            None => serde_json::json!({"machine": {"hostname": "vm"}}),
        };
        let provenance = |text: &str| fs::write(dir.path().join("provenance.json"), text).unwrap();
        assert_eq!(recorded_cpu(dir.path(), &result(Some("AMD EPYC"))).as_deref(), Some("AMD EPYC"));
        assert_eq!(recorded_cpu(dir.path(), &result(None)), None, "no record anywhere");
        provenance(r#"{"cpu_model": "Intel(R) Xeon(R)  Processor ", "backend": "local"}"#);
        assert_eq!(recorded_cpu(dir.path(), &result(None)).as_deref(), Some("Intel(R) Xeon(R) Processor"));
        assert_eq!(recorded_cpu(dir.path(), &result(Some("unknown"))).as_deref(), Some("Intel(R) Xeon(R) Processor"));
        assert_eq!(recorded_cpu(dir.path(), &result(Some("AMD EPYC"))).as_deref(), Some("AMD EPYC"), "the worker's record first");
        provenance(r#"{"cpu_model": "Intel(R) Xeon(R) Processor"}"#);
        assert_eq!(recorded_cpu(dir.path(), &result(None)).as_deref(), Some("Intel(R) Xeon(R) Processor"), "older records: local");
        provenance(r#"{"cpu_model": "Intel(R) Xeon(R) Processor", "backend": "slurm"}"#);
        assert_eq!(recorded_cpu(dir.path(), &result(None)), None, "a Slurm job's provenance is the submitting host's");
        provenance(&format!(r#"{{"cpu_model": "{}", "backend": "local"}}"#, std::env::consts::ARCH));
        assert_eq!(recorded_cpu(dir.path(), &result(None)), None, "the architecture is no model");
        // A run resumed on another model: both, in order; parts on one model (or unknown ones) are that model.
        let parts = |models: &[Option<&str>]| {
            let segments: Vec<serde_json::Value> = models.iter().map(|m| serde_json::json!({"from_env_steps": 0, "cpu_model": m})).collect();
            serde_json::json!({"machine": {"cpu_model": models.last().copied().flatten()}, "segments": segments})
        };
        let xeon = Some("Intel(R) Xeon(R) Processor");
        assert_eq!(recorded_cpu(dir.path(), &parts(&[xeon, Some("AMD EPYC"), xeon])).as_deref(), Some("Intel(R) Xeon(R) Processor + AMD EPYC"));
        assert_eq!(recorded_cpu(dir.path(), &parts(&[Some("AMD EPYC"), Some("AMD EPYC")])).as_deref(), Some("AMD EPYC"));
        assert_eq!(recorded_cpu(dir.path(), &parts(&[None, Some("AMD EPYC")])).as_deref(), Some("AMD EPYC"), "a part from before the record");
    }

    /// A results directory that cannot be made is named as such, with the fix, not as a bare OS error.
    #[test]
    fn a_results_directory_that_cannot_be_made_says_so() {
        let dir = tempfile::tempdir().unwrap();
        fs::write(dir.path().join("file"), "").unwrap();
        let err = lock(&dir.path().join("file/results")).err().expect("a directory under a file cannot be made").to_string();
        assert!(err.starts_with("cannot create the results directory "), "{err}");
        assert!(err.contains("file/results") && err.contains("give --results DIR"), "{err}");
    }

    #[test]
    fn a_set_aside_copy_never_takes_the_name_of_an_earlier_one() {
        let dir = tempfile::tempdir().unwrap();
        let name = dir.path().join("replaced/abc");
        assert_eq!(free_name(&name), name);
        fs::create_dir_all(&name).unwrap();
        assert_eq!(free_name(&name), dir.path().join("replaced/abc-2"));
        fs::create_dir_all(dir.path().join("replaced/abc-2")).unwrap();
        assert_eq!(free_name(&name), dir.path().join("replaced/abc-3"));
    }

    #[test]
    fn the_stderr_tail_is_the_last_lines_each_capped_read_from_the_end() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(stderr_tail(dir.path()), "", "no log: no tail");
        let mut log = Vec::new();
        for i in 0..100 {
            log.extend_from_slice(format!("line {i}\n").as_bytes());
        }
        log.extend_from_slice(&vec![b'z'; 5 * MAX_LINE_BYTES]);
        log.extend_from_slice(b"\n\xff last\n");
        fs::write(dir.path().join("stderr.log"), &log).unwrap();
        let tail = stderr_tail(dir.path());
        let lines: Vec<&str> = tail.lines().collect();
        assert_eq!(lines.len(), STDERR_TAIL_LINES);
        assert_eq!(lines[0], "line 72");
        assert_eq!(lines[STDERR_TAIL_LINES - 2].len(), MAX_LINE_BYTES, "a long line is cut");
        assert_eq!(lines[STDERR_TAIL_LINES - 1], "\u{fffd} last", "decoded lossily");
    }

    #[test]
    fn atomic_writes_never_follow_a_planted_symlink_and_leave_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim");
        fs::write(&victim, "keep").unwrap();
        // The fixed temporary names of before, planted as symlinks to another file.
        for planted in ["job.tmp", "job.json.tmp", "FAILED.tmp", "sweep.tmp"] {
            std::os::unix::fs::symlink(&victim, dir.path().join(planted)).unwrap();
        }
        for target in ["job.json", "FAILED.json", "sweep.json"] {
            write_atomic(&dir.path().join(target), b"new").unwrap();
            assert_eq!(fs::read_to_string(dir.path().join(target)).unwrap(), "new");
        }
        assert_eq!(fs::read_to_string(&victim).unwrap(), "keep");
        let left: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.') && n.ends_with(".tmp"))
            .collect();
        assert!(left.is_empty(), "temporaries left: {left:?}");
        // A write that cannot complete (the target is a directory) removes its temporary.
        fs::create_dir(dir.path().join("adir")).unwrap();
        assert!(write_atomic(&dir.path().join("adir"), b"x").is_err());
        assert!(fs::read_dir(dir.path()).unwrap().all(|e| {
            let name = e.unwrap().file_name().to_string_lossy().into_owned();
            !(name.starts_with(".adir.") && name.ends_with(".tmp"))
        }));
    }
}
