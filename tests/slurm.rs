//! The Slurm backend against a real single-node Slurm and the real worker (issue 8).
//!
//! They are `#[ignore]`d for a plain `cargo test` (which lists them as ignored, with the reason).
//! `make test` brings the cluster up with tests/slurm/up.sh (installing Slurm with apt where it is
//! missing and the machine allows it), exports SLURM_CONF and LIERL_SLURM_DIR and runs them with
//! `--include-ignored`; where Slurm cannot be started here (not root, no apt) it prints that they are
//! skipped and why instead. Run explicitly, they fail without a working test Slurm. The scenarios
//! share one node, so they run one at a time.

mod common;

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use common::*;

static SERIAL: Mutex<()> = Mutex::new(());

/// The cluster (these tests run one at a time); panics where there is none, since they only run when asked for.
fn slurm() -> MutexGuard<'static, ()> {
    let guard = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = std::env::var_os("LIERL_SLURM_DIR").unwrap_or_else(|| {
        panic!("LIERL_SLURM_DIR is not set: run tests/slurm/up.sh DIR, then export SLURM_CONF=DIR/slurm.conf LIERL_SLURM_DIR=DIR (`make test` does)")
    });
    let status = std::fs::read_to_string(Path::new(&dir).join("status")).unwrap_or_default();
    assert_eq!(status.trim(), "ready", "the test Slurm in {dir:?} is not ready: {status:?}");
    let sinfo = std::process::Command::new("sinfo").arg("--noheader").output().expect("sinfo runs");
    assert!(sinfo.status.success(), "the test Slurm does not answer: {}", String::from_utf8_lossy(&sinfo.stderr));
    guard
}

fn venv_python() -> PathBuf {
    let python = repo().join(".venv/bin/python");
    assert!(python.exists(), "{} is missing: run `make setup` first", python.display());
    python
}

/// A grid of task-A jobs small enough for seconds per job, its results in a folder whose name has
/// a space and a quote (nothing may pass through a shell unquoted).
fn grid(dir: &Path, name: &str, actions: &[&str], steps: u64, checkpoint_every: u64, backend: &str) -> (PathBuf, PathBuf) {
    let results = dir.join("it's a sweep").join("results");
    let text = format!(
        r#"name = "{name}"
results = "{results}"
state_reprs = ["tangent"]
action_reprs = [{actions}]
seeds = 1
[algorithm]
batch_size = 128
net_arch = [32, 32]
[eval]
every = 1600
episodes = 16
[checkpoint]
every = {checkpoint_every}
[[tasks]]
name = "direct"
total_steps = {steps}
[backend]
name = "slurm"
{backend}
"#,
        results = results.display(),
        actions = actions.iter().map(|a| format!("\"{a}\"")).collect::<Vec<_>>().join(", "),
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    (path, results)
}

fn lierl_run(grid: &Path, extra: &[&str]) -> std::process::Output {
    lierl().arg("run").arg(grid).arg("--python").arg(venv_python()).args(extra).output().unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

/// The one job directory of a single-job sweep.
fn only_job(results: &Path) -> PathBuf {
    let dirs = lierl::store::job_dirs(results).unwrap();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    dirs[0].clone()
}

/// Wait until `stdout.log` in `dir` holds a protocol line with `event` (the worker is that far).
fn wait_for_event(dir: &Path, event: &str, limit: Duration) {
    let start = Instant::now();
    let needle = format!("\"event\":\"{event}\"");
    while start.elapsed() < limit {
        if std::fs::read_to_string(dir.join("stdout.log")).is_ok_and(|t| t.contains(&needle)) {
            return;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    panic!("no {event} event in {} after {limit:?}; slurm logs: {}", dir.display(), slurm_logs(dir));
}

fn slurm_logs(job_dir: &Path) -> String {
    let mut out = String::new();
    for ancestor in job_dir.ancestors() {
        let logs = ancestor.join("slurm/logs");
        if let Ok(entries) = std::fs::read_dir(&logs) {
            for e in entries.flatten() {
                out.push_str(&std::fs::read_to_string(e.path()).unwrap_or_default());
            }
            break;
        }
    }
    out
}

fn squeue_ids(array: &str) -> Vec<String> {
    let out = std::process::Command::new("squeue").args(["--noheader", "--array", "--format=%i|%T", "--jobs", array]).output().unwrap();
    String::from_utf8_lossy(&out.stdout).lines().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect()
}

fn wait_until_gone(array: &str, limit: Duration) {
    let start = Instant::now();
    while start.elapsed() < limit {
        if squeue_ids(array).iter().all(|l| l.contains("COMPLETED") || l.contains("CANCELLED") || l.contains("FAILED")) {
            return;
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    panic!("array {array} still queued after {limit:?}: {:?}", squeue_ids(array));
}

fn submissions(results: &Path) -> Vec<lierl::backend::slurm::Submission> {
    lierl::backend::slurm::submissions(results).unwrap()
}

fn eval_steps(dir: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
    text.lines().skip(1).map(|l| l.split(',').nth(5).unwrap().parse().unwrap()).collect()
}

#[test]
#[ignore = "needs the test Slurm: `make test` brings it up (tests/slurm/up.sh) and runs these"]
fn a_grid_runs_through_slurm_on_pinned_cores_and_reports() {
    let _slurm = slurm();
    let dir = tempfile::tempdir().unwrap();
    let (grid, results) = grid(dir.path(), "slurm-basic", &["tangent", "quat"], 3200, 1600, "cpus_per_task = 2");
    let out = lierl_run(&grid, &["--wait"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains("submitted Slurm array") && err.contains("(2 task(s))"), "{err}");
    assert!(err.contains("[2/2] done"), "the same progress lines as the local backend: {err}");

    let done = done_dirs(&results);
    assert_eq!(done.len(), 2, "{err}");
    for job in &done {
        let result = json(&job.join("result.json"));
        // Slurm's task/affinity pinned the array task to its 2 cores; the worker used as many threads.
        assert_eq!(result["machine"]["cpu_affinity"].as_array().unwrap().len(), 2, "{result}");
        assert_eq!(result["torch_threads"], 2);
        assert_eq!(eval_steps(job), vec![0, 1600, 3200], "the untrained policy, then after each training call");
    }
    // The batch script is there to read, with the sbatch command that submitted it.
    let sub = &submissions(&results)[0];
    // Each job's provenance names the submitting run's code and its array task.
    for (index, job) in sub.job_ids.iter().enumerate() {
        let dir = done.iter().find(|d| json(&d.join("job.json"))["job_id"] == job.as_str()).unwrap();
        let provenance = json(&dir.join("provenance.json"));
        assert_eq!(provenance["backend"], "slurm", "{provenance}");
        assert_eq!(provenance["slurm_task"], format!("{}_{index}", sub.array_id).as_str(), "{provenance}");
        assert_eq!(provenance["attempts"], 1);
        assert!(provenance["git_commit"].as_str().is_some_and(|c| c.len() == 40), "{provenance}");
    }
    let script = std::fs::read_to_string(&sub.script).unwrap();
    assert!(script.contains("sbatch --parsable") && script.contains("--cpus-per-task=2") && script.contains("--requeue"), "{script}");
    assert_eq!(sub.job_ids.len(), 2);

    // Same status, resume and report as the local backend.
    let status = lierl().arg("status").arg(&results).output().unwrap();
    assert!(String::from_utf8_lossy(&status.stdout).contains("2 done, 0 running"), "{}", String::from_utf8_lossy(&status.stdout));
    let again = lierl_run(&grid, &[]);
    assert!(again.status.success() && stderr(&again).contains("nothing to run"), "{}", stderr(&again));
    assert_eq!(submissions(&results).len(), 1, "nothing resubmitted");
    let figures = dir.path().join("figures");
    let report = lierl().arg("report").arg(&results).arg("--out").arg(&figures).output().unwrap();
    assert!(report.status.success(), "{}", stderr(&report));
    let jobs = std::fs::read_to_string(figures.join("slurm-basic/jobs.csv")).unwrap();
    assert_eq!(jobs.lines().count(), 3, "{jobs}");
}

#[test]
#[ignore = "needs the test Slurm: `make test` brings it up (tests/slurm/up.sh) and runs these"]
fn a_killed_array_task_resumes_from_its_checkpoint() {
    let _slurm = slurm();
    let dir = tempfile::tempdir().unwrap();
    let (grid, results) = grid(dir.path(), "slurm-kill", &["tangent"], 9600, 1600, "cpus_per_task = 1");
    let out = lierl_run(&grid, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let array = submissions(&results)[0].array_id.clone();
    let job = only_job(&results);
    wait_for_event(&job, "checkpoint", Duration::from_secs(180));
    // SIGKILL to every process of the task: no chance to checkpoint again on the way out.
    let kill = std::process::Command::new("scancel").args(["--signal=KILL", "--full", &format!("{array}_0")]).output().unwrap();
    assert!(kill.status.success(), "{}", String::from_utf8_lossy(&kill.stderr));
    wait_until_gone(&array, Duration::from_secs(60));
    assert!(!job.join("DONE").exists(), "killed before the end");
    let status = lierl().arg("status").arg(&results).output().unwrap();
    assert!(String::from_utf8_lossy(&status.stdout).contains("1 interrupted"), "{}", String::from_utf8_lossy(&status.stdout));

    let out = lierl_run(&grid, &["--wait"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(submissions(&results).len(), 2, "the unfinished job was submitted again");
    let provenance = json(&job.join("provenance.json"));
    assert_eq!(provenance["attempts"], 2, "{provenance}");
    assert_eq!(provenance["slurm_task"], format!("{}_0", submissions(&results)[1].array_id).as_str());
    let result = json(&job.join("result.json"));
    let resumed = result["resumed_from"].as_array().unwrap();
    assert_eq!(resumed.len(), 1, "continued from its checkpoint: {result}");
    assert!(resumed[0].as_u64().unwrap() >= 1600);
    assert_eq!(eval_steps(&job), (0..=6).map(|k| 1600 * k).collect::<Vec<u64>>(), "no row lost or duplicated");
    assert_eq!(result["total_steps"], 9600);
}

#[test]
#[ignore = "needs the test Slurm: `make test` brings it up (tests/slurm/up.sh) and runs these"]
fn the_time_limit_signal_checkpoints_and_requeues_the_task() {
    let _slurm = slurm();
    let dir = tempfile::tempdir().unwrap();
    // No regular checkpoint in this run: the only one is the stop's.
    let (grid, results) = grid(dir.path(), "slurm-requeue", &["tangent"], 9600, 1_000_000, "cpus_per_task = 1\ntime_limit = \"10:00\"");
    let out = lierl_run(&grid, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let array = submissions(&results)[0].array_id.clone();
    let job = only_job(&results);
    wait_for_event(&job, "eval", Duration::from_secs(180));
    // What Slurm sends --signal seconds before the time limit, sent now to the batch script.
    let signal = std::process::Command::new("scancel").args(["--batch", "--signal=USR1", &format!("{array}_0")]).output().unwrap();
    assert!(signal.status.success(), "{}", String::from_utf8_lossy(&signal.stderr));
    // `lierl run --wait` follows the requeued task (already in the queue: not submitted again).
    let out = lierl_run(&grid, &["--wait"]);
    assert!(out.status.success(), "{}\n{}", stderr(&out), slurm_logs(&job));
    assert_eq!(submissions(&results).len(), 1, "the requeued task was not submitted again");
    let logs = slurm_logs(&job);
    assert!(logs.contains("worker exited with 75") && logs.contains("requeueing"), "{logs}");
    let result = json(&job.join("result.json"));
    assert_eq!(result["resumed_from"].as_array().unwrap().len(), 1, "{result}");
    assert_eq!(eval_steps(&job), (0..=6).map(|k| 1600 * k).collect::<Vec<u64>>());
    assert!(std::fs::read_to_string(job.join("stdout.log")).unwrap().contains("\"event\":\"interrupted\""));
}

#[test]
#[ignore = "needs the test Slurm: `make test` brings it up (tests/slurm/up.sh) and runs these"]
fn a_cancelled_sweep_completes_when_run_again() {
    let _slurm = slurm();
    let dir = tempfile::tempdir().unwrap();
    let (grid, results) = grid(dir.path(), "slurm-cancel", &["tangent", "quat"], 6400, 1600, "cpus_per_task = 2\nmax_running = 1");
    let out = lierl_run(&grid, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let array = submissions(&results)[0].array_id.clone();
    // Array task 0 starts first (max_running = 1).
    let first_id = submissions(&results)[0].job_ids[0].clone();
    let first = lierl::store::job_dirs(&results).unwrap().into_iter().find(|d| json(&d.join("job.json"))["job_id"] == first_id.as_str()).unwrap();
    wait_for_event(&first, "start", Duration::from_secs(180));
    let status = lierl().arg("status").arg(&results).output().unwrap();
    let text = String::from_utf8_lossy(&status.stdout).into_owned();
    assert!(text.contains("Slurm task") && (text.contains("pending") || text.contains("running")), "{text}");

    let cancel = lierl().arg("cancel").arg(&grid).output().unwrap();
    assert!(cancel.status.success() && stderr(&cancel).contains(&format!("cancelled Slurm array(s) {array}")), "array {array}, status {:?}: {}", cancel.status, stderr(&cancel));
    wait_until_gone(&array, Duration::from_secs(60));
    assert!(done_dirs(&results).len() < 2, "cancelled before the sweep finished");

    let out = lierl_run(&grid, &["--wait"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(done_dirs(&results).len(), 2);
    wait_until_gone(&submissions(&results)[1].array_id, Duration::from_secs(60)); // past COMPLETING
    let nothing = lierl().arg("cancel").arg(&grid).output().unwrap();
    assert!(stderr(&nothing).contains("nothing to cancel"), "{}", stderr(&nothing));
}

/// A sweep larger than one array: split into arrays of at most the cluster's MaxArraySize (here lowered
/// with LIERL_SLURM_ARRAY_LIMIT), every job run exactly once, `--wait` following all arrays, and status
/// and report right. The fake worker keeps it fast.
#[test]
#[ignore = "needs the test Slurm: `make test` brings it up (tests/slurm/up.sh) and runs these"]
fn a_sweep_larger_than_an_array_is_split_and_every_job_runs_once() {
    let _slurm = slurm();
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("results");
    let grid = dir.path().join("split.toml");
    std::fs::write(
        &grid,
        format!(
            "name = \"split\"\nresults = \"{}\"\nstate_reprs = \"all\"\naction_reprs = [\"tangent\", \"quat\"]\nseeds = 2\n\
             [eval]\nevery = 64\nepisodes = 8\n[[tasks]]\nname = \"direct\"\ntotal_steps = 128\n\
             [backend]\nname = \"slurm\"\ncpus_per_task = 1\n[worker]\ncommand = [\"python3\", \"{}\"]\n",
            results.display(),
            repo().join("tests/fake_worker.py").display()
        ),
    )
    .unwrap();
    let out = lierl().arg("run").arg(&grid).arg("--wait").env("LIERL_SLURM_ARRAY_LIMIT", "10").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let subs = submissions(&results);
    assert_eq!(subs.iter().map(|s| s.job_ids.len()).collect::<Vec<_>>(), vec![10, 10, 4], "24 jobs in arrays of ≤ 10");
    let done = done_dirs(&results);
    assert_eq!(done.len(), 24);
    for d in &done {
        assert_eq!(std::fs::read_to_string(d.join("fake_attempts")).unwrap().trim(), "1", "{} ran more than once", d.display());
    }
    let status = lierl().arg("status").arg(&results).output().unwrap();
    assert!(String::from_utf8_lossy(&status.stdout).contains("24 done"), "{}", String::from_utf8_lossy(&status.stdout));
    let figures = dir.path().join("figures");
    let report = lierl().arg("report").arg(&results).arg("--out").arg(&figures).output().unwrap();
    assert!(report.status.success() && stderr(&report).contains("read 24 finished job(s), skipped 0"), "{}", stderr(&report));
    for sub in &subs {
        wait_until_gone(&sub.array_id, Duration::from_secs(60));
    }
}
