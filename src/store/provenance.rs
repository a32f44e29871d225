//! What ran, and where: lierl's build (commit, dirty, source tree), each job's provenance record, the
//! machine facts a job's seconds are read with (the CPU, its share of its cores, the boot time), and
//! timestamps.

use std::fs;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::*;
use crate::job::Job;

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

pub fn hostname() -> String {
    fs::read_to_string("/proc/sys/kernel/hostname").map(|h| h.trim().to_string()).unwrap_or_else(|_| "unknown".into())
}
