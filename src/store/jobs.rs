//! Job directories: each job's state for a grid (`classify`, `state_of`, with `--set-aside-changed`'s
//! moves and the restoring of a deleted job file), preparing a directory for a run, failure records and
//! the stderr tail, the RUNNING record, and walking a results directory for its jobs (`job_dirs`).

use std::collections::BTreeMap;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::*;
use crate::job::Job;

/// Lines of a worker's stderr kept in a failure record and shown with it.
pub const STDERR_TAIL_LINES: usize = 30;
/// What is kept of one line of worker output for parsing and the stderr tail (the log keeps all).
pub const MAX_LINE_BYTES: usize = 64 * 1024;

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
