//! The results store: a directory per job, keyed task/state/action/seed-N under the sweep's results
//! directory, and the state of each job read from it.
//!
//! A job directory holds `job.json` (written before the worker starts), the worker's metrics
//! (`eval.csv`, `summary.csv`, `result.json`), its logs, and `DONE`, which the worker writes last:
//! only a `DONE` holding the job's id counts as finished. Files are written to a temporary name and
//! renamed, so a crash never leaves one half-written.
//!
//! The parts: `jobs` (job directories and their states), `finished` (the finished rule and the metrics
//! reader), `sweep` (the sweep record and results-directory checks), `provenance` (what ran, where),
//! `lock` (one lierl per results directory). Everything is reached as `store::…`.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};



pub use crate::contract::{DONE_FILE, JOB_FILE};

mod finished;
mod jobs;
mod lock;
mod provenance;
mod sweep;

pub use finished::*;
pub use jobs::*;
pub use lock::*;
pub use provenance::*;
pub use sweep::*;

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

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> StoreError + '_ {
    move |error| StoreError::Io { path: path.to_owned(), error }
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
