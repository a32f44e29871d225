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

/// A grid of `body` (representations, seeds, tasks) run by the fake worker on the test Slurm, with
/// `backend` lines added to its [backend] table; its results in DIR/results.
fn fake_slurm_grid(dir: &Path, name: &str, body: &str, backend: &str) -> (PathBuf, PathBuf) {
    let results = dir.join("results");
    let path = dir.join(format!("{name}.toml"));
    let text = format!(
        "name = \"{name}\"\nresults = \"{}\"\n{body}\n[backend]\nname = \"slurm\"\n{backend}\n[worker]\ncommand = [\"python3\", \"{}\"]\n",
        results.display(),
        repo().join("tests/fake_worker.py").display()
    );
    std::fs::write(&path, text).unwrap();
    (path, results)
}

/// A directory holding an executable `squeue` that runs `script` (sh) before the real squeue: put it
/// first on a command's PATH to count or break its calls.
fn squeue_shim(dir: &Path, script: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let shim = dir.join("shim");
    std::fs::create_dir_all(&shim).unwrap();
    let real = String::from_utf8(std::process::Command::new("sh").args(["-c", "command -v squeue"]).output().unwrap().stdout).unwrap();
    std::fs::write(shim.join("squeue"), format!("#!/bin/sh\n{script}\nexec {} \"$@\"\n", real.trim())).unwrap();
    std::fs::set_permissions(shim.join("squeue"), std::fs::Permissions::from_mode(0o755)).unwrap();
    shim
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
    let body = "state_reprs = \"all\"\naction_reprs = [\"tangent\", \"quat\"]\nseeds = 2\n[eval]\nevery = 64\nepisodes = 8\n\
                [[tasks]]\nname = \"direct\"\ntotal_steps = 128";
    let (grid, results) = fake_slurm_grid(dir.path(), "split", body, "cpus_per_task = 1");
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

/// Seconds of CPU (user + system) of a running process and of its waited-for children, from
/// /proc/PID/stat; None once it has gone.
fn cpu_seconds(pid: u32) -> Option<(f64, f64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let fields: Vec<f64> = stat.rsplit_once(')')?.1.split_whitespace().skip(11).take(4).filter_map(|f| f.parse().ok()).collect();
    // SAFETY: sysconf has no preconditions.
    let tick = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    (fields.len() == 4).then(|| ((fields[0] + fields[1]) / tick, (fields[2] + fields[3]) / tick))
}

/// How a followed `lierl run --wait` went: its exit, wall time, its CPU and squeue's, squeue calls.
struct Followed {
    output: std::process::Output,
    wall: f64,
    cpu: f64,
    children_cpu: f64,
    squeue_calls: usize,
}

/// `lierl run GRID --wait` with `squeue` behind a shim that logs each call; `until` is asked every
/// half second while it runs (true: stop polling it).
fn follow_counting(grid: &Path, results: &Path, shim: &Path, env: &[(&str, &str)], mut until: impl FnMut() -> bool) -> Followed {
    let log = shim.join("calls.log");
    let _ = std::fs::remove_file(&log);
    let path = format!("{}:{}", shim.display(), std::env::var("PATH").unwrap_or_default());
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_lierl"));
    cmd.current_dir(repo()).arg("run").arg(grid).arg("--results").arg(results).arg("--wait").env("PATH", path).envs(env.iter().copied());
    let child = cmd.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    let pid = child.id();
    let start = Instant::now();
    let (mut cpu, mut children_cpu) = (0.0, 0.0);
    let output = std::thread::scope(|s| {
        let waiter = s.spawn(move || child.wait_with_output().unwrap());
        let mut asked = false;
        while !waiter.is_finished() {
            if let Some((own, children)) = cpu_seconds(pid) {
                (cpu, children_cpu) = (own, children);
            }
            if !asked && until() {
                asked = true;
            }
            std::thread::sleep(Duration::from_millis(500));
        }
        waiter.join().unwrap()
    });
    let squeue_calls = std::fs::read_to_string(&log).map(|t| t.lines().count()).unwrap_or(0);
    Followed { output, wall: start.elapsed().as_secs_f64(), cpu, children_cpu, squeue_calls }
}

/// The most jobs whose fake_span intervals overlap at one instant.
fn most_at_once(dirs: &[PathBuf]) -> usize {
    let mut edges: Vec<(f64, i32)> = Vec::new();
    for d in dirs {
        let span = std::fs::read_to_string(d.join("fake_span")).unwrap();
        let (a, b) = span.split_once(' ').unwrap();
        edges.push((a.parse().unwrap(), 1));
        edges.push((b.parse().unwrap(), -1));
    }
    edges.sort_by(|x, y| x.partial_cmp(y).unwrap());
    let (mut now, mut most) = (0, 0);
    for (_, step) in edges {
        now += step;
        most = most.max(now);
    }
    most as usize
}

/// The paper's task-A grid (experiments/paper_direct.toml) through Slurm with a fast fake worker: split
/// into arrays of at most MaxArraySize (read from scontrol) tasks, `max_running` held for the whole sweep,
/// `--wait` following every job with one squeue per poll, then cancelled half-way and resumed with the
/// same command: every job finished exactly once, status and report right. `make test` runs it at 5 seeds
/// (210 jobs, arrays lowered to 50); LIERL_SLURM_SCALE_SEEDS=100 is the paper's 4,200 jobs (its numbers
/// are in python_workers/benchmarks/results/intel-avx512-amx/slurm_scale.md, written where LIERL_SLURM_SCALE_REPORT names).
#[test]
#[ignore = "needs the test Slurm: `make test` brings it up (tests/slurm/up.sh) and runs these"]
fn the_paper_grid_goes_through_slurm_throttled_and_resumes_after_a_cancel() {
    let _slurm = slurm();
    let seeds: usize = std::env::var("LIERL_SLURM_SCALE_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(5);
    let jobs = 42 * seeds;
    let max_running = 16;
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("results");
    let paper = std::fs::read_to_string(repo().join("experiments/paper_direct.toml")).unwrap();
    assert!(paper.contains("seeds = 100\n"), "experiments/paper_direct.toml changed: {paper}");
    let grid = dir.path().join("paper_direct.toml");
    std::fs::write(
        &grid,
        format!(
            "{}\n[backend]\nname = \"slurm\"\npartition = \"scale\"\ncpus_per_task = 1\nmax_running = {max_running}\n\
             [worker]\ncommand = [\"python3\", \"{}\"]\n",
            paper.replace("seeds = 100\n", &format!("seeds = {seeds}\n")),
            repo().join("tests/fake_worker.py").display()
        ),
    )
    .unwrap();
    let shim = squeue_shim(dir.path(), &format!("echo call >> {}", dir.path().join("shim/calls.log").display()));
    // The cluster's MaxArraySize (1001 here: indices 0–1000) splits the paper's grid; a smaller run
    // lowers it to get several arrays all the same.
    let limit = if jobs > 1000 { None } else { Some("50") };
    let mut env = vec![("FAKE_WORKER_SLEEP", "0.3")];
    if let Some(limit) = limit {
        env.push(("LIERL_SLURM_ARRAY_LIMIT", limit));
    }

    // First run: cancelled once half of the jobs are done.
    let mut cancelled_at = None;
    let first = follow_counting(&grid, &results, &shim, &env, || {
        if done_dirs(&results).len() * 2 >= jobs {
            let cancel = lierl().arg("cancel").arg("--results").arg(&results).output().unwrap();
            assert!(cancel.status.success() && stderr(&cancel).contains("cancelled Slurm array(s)"), "{}", stderr(&cancel));
            cancelled_at = Some(done_dirs(&results).len());
            true
        } else {
            false
        }
    });
    assert_eq!(first.output.status.code(), Some(1), "the cancelled tasks did not finish: {}", stderr(&first.output));
    let cancelled_at = cancelled_at.expect("the first run was cancelled half-way");
    let subs = submissions(&results);
    let array_limit = limit.map_or_else(lierl::backend::slurm::array_limit, |l| l.parse().unwrap());
    let expected_arrays = jobs.div_ceil(array_limit);
    assert_eq!(subs.len(), expected_arrays, "{jobs} jobs in arrays of at most the limit");
    for s in &subs {
        wait_until_gone(&s.array_id, Duration::from_secs(120));
    }
    let first_done: Vec<PathBuf> = done_dirs(&results);
    assert!(first_done.len() >= cancelled_at && first_done.len() < jobs, "{} of {jobs} done after the cancel", first_done.len());
    let status = lierl().arg("status").arg(&results).output().unwrap();
    assert!(String::from_utf8_lossy(&status.stdout).contains(&format!("{} done", first_done.len())), "{}", String::from_utf8_lossy(&status.stdout));

    // The same command again: only what did not finish is submitted, and it all finishes.
    let second = follow_counting(&grid, &results, &shim, &env, || false);
    assert!(second.output.status.success(), "{}", stderr(&second.output));
    let resubmitted: usize = submissions(&results)[subs.len()..].iter().map(|s| s.job_ids.len()).sum();
    assert_eq!(resubmitted, jobs - first_done.len(), "only the unfinished jobs are submitted again");
    let done = done_dirs(&results);
    assert_eq!(done.len(), jobs);
    for d in &first_done {
        assert_eq!(std::fs::read_to_string(d.join("fake_attempts")).unwrap().trim(), "1", "{} finished, then ran again", d.display());
    }
    for d in &done {
        let attempts: u32 = std::fs::read_to_string(d.join("fake_attempts")).unwrap().trim().parse().unwrap();
        assert!(attempts <= 2, "{} started {attempts} times", d.display());
    }
    let most = most_at_once(&done);
    assert!(most <= max_running, "{most} jobs ran at once, max_running is {max_running}");
    assert!(most >= 4, "the throttle allows {max_running} at once, only {most} ran together");
    let status = lierl().arg("status").arg(&results).output().unwrap();
    assert!(String::from_utf8_lossy(&status.stdout).contains(&format!("{jobs} done, 0 running")), "{}", String::from_utf8_lossy(&status.stdout));
    let figures = dir.path().join("figures");
    let report = lierl().arg("report").arg(&results).arg("--out").arg(&figures).output().unwrap();
    assert!(report.status.success() && stderr(&report).contains(&format!("read {jobs} finished job(s), skipped 0")), "{}", stderr(&report));
    for sub in submissions(&results) {
        wait_until_gone(&sub.array_id, Duration::from_secs(120));
    }

    // squeue: one call per poll (every 2 s; every 10 s while over 100 jobs are left), and two before
    // the first poll (what the queue holds already; the array to chain the first new one to).
    let per_minute = |f: &Followed| f.squeue_calls as f64 / (f.wall / 60.0);
    for (run, f) in [("first", &first), ("second", &second)] {
        assert!(f.squeue_calls as f64 <= f.wall / 2.0 + 3.0, "{run} run: {} squeue calls in {:.0} s", f.squeue_calls, f.wall);
    }
    let lines = [
        format!("jobs: {jobs} ({seeds} seeds × 42 pairs), arrays: {} of ≤ {} tasks, max_running {max_running} (most at once: {most})", subs.len(), array_limit),
        format!("first run (cancelled once half were done, {cancelled_at} then): {:.0} s, {} squeue calls ({:.1}/min), lierl CPU {:.2} s, squeue CPU {:.2} s", first.wall, first.squeue_calls, per_minute(&first), first.cpu, first.children_cpu),
        format!("second run (the same command: {resubmitted} jobs resubmitted): {:.0} s, {} squeue calls ({:.1}/min), lierl CPU {:.2} s, squeue CPU {:.2} s", second.wall, second.squeue_calls, per_minute(&second), second.cpu, second.children_cpu),
        format!("every job finished once: {} done, {} finished before the cancel and not run again", done.len(), first_done.len()),
    ];
    eprintln!("{}", lines.join("\n"));
    if let Some(path) = std::env::var_os("LIERL_SLURM_SCALE_REPORT") {
        let text = format!(
            "# Slurm at the paper's scale\n\nWritten by `tests/slurm.rs` \
             (the_paper_grid_goes_through_slurm_throttled_and_resumes_after_a_cancel) with \
             LIERL_SLURM_SCALE_SEEDS={seeds}, against the single-node test Slurm of tests/slurm/up.sh \
             (partition `scale`: 16 tasks may share each of the 2 cores) and the fake worker (0.3 s a job), on {}.\n\n- {}\n",
            lierl::store::now(),
            lines.join("\n- ")
        );
        std::fs::write(path, text).unwrap();
    }
}

/// Slurm stops answering while `--wait` follows: lierl says so and exits 2 (bad state, not failed
/// jobs), naming how to follow again, and marks no job failed; the jobs finish in Slurm all the same.
#[test]
#[ignore = "needs the test Slurm: `make test` brings it up (tests/slurm/up.sh) and runs these"]
fn a_queue_that_stops_answering_ends_the_following_not_the_jobs() {
    let _slurm = slurm();
    let dir = tempfile::tempdir().unwrap();
    let body = "state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\", \"quat\"]\n[eval]\nevery = 64\nepisodes = 8\n\
                [[tasks]]\nname = \"direct\"\ntotal_steps = 128";
    let (grid, results) = fake_slurm_grid(dir.path(), "lost", body, "cpus_per_task = 1");
    // squeue answers twice (what is held; the first poll), then fails.
    let count = dir.path().join("count");
    let shim = squeue_shim(
        dir.path(),
        &format!(
            "n=$(cat {0} 2>/dev/null || echo 0); echo $((n + 1)) > {0}\n[ \"$n\" -lt 2 ] || {{ echo 'squeue: error: slurm_load_jobs error: Unable to contact slurm controller' >&2; exit 1; }}",
            count.display()
        ),
    );
    let path = format!("{}:{}", shim.display(), std::env::var("PATH").unwrap_or_default());
    let out = lierl().arg("run").arg(&grid).arg("--wait").env("PATH", path).env("FAKE_WORKER_SLEEP", "20").output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("stopped following: squeue failed 6 times in a row") && err.contains("Unable to contact slurm controller"), "{err}");
    assert!(err.contains("the jobs go on (`lierl status") && !err.contains("FAILED"), "{err}");
    for sub in submissions(&results) {
        wait_until_gone(&sub.array_id, Duration::from_secs(120));
    }
    assert_eq!(done_dirs(&results).len(), 2, "the jobs finished in Slurm without lierl following them");
}

#[test]
#[ignore = "needs the test Slurm: `make test` brings it up (tests/slurm/up.sh) and runs these"]
fn a_queue_of_grids_is_submitted_at_once_or_followed_grid_by_grid() {
    let _slurm = slurm();
    let body = "state_reprs = [\"tangent\"]\naction_reprs = [\"tangent\", \"quat\"]\n[eval]\nevery = 64\nepisodes = 8\n\
                [[tasks]]\nname = \"direct\"\ntotal_steps = 128";
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let (ga, ra) = fake_slurm_grid(&a, "first", body, "cpus_per_task = 1");
    let (gb, rb) = fake_slurm_grid(&b, "second", body, "cpus_per_task = 1");
    // Without --wait: both grids' arrays are handed to Slurm, which schedules them.
    let out = lierl().arg("run").arg(&ga).arg(&gb).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let (sa, sb) = (submissions(&ra), submissions(&rb));
    assert!(!sa.is_empty() && !sb.is_empty(), "{}", stderr(&out));
    for sub in sa.iter().chain(&sb) {
        wait_until_gone(&sub.array_id, Duration::from_secs(120));
    }
    assert_eq!((done_dirs(&ra).len(), done_dirs(&rb).len()), (2, 2));
    // With --wait on two fresh grids: followed one after the other, each to its end.
    let (c, d) = (dir.path().join("c"), dir.path().join("d"));
    std::fs::create_dir_all(&c).unwrap();
    std::fs::create_dir_all(&d).unwrap();
    let (gc, rc) = fake_slurm_grid(&c, "third", body, "cpus_per_task = 1");
    let (gd, rd) = fake_slurm_grid(&d, "fourth", body, "cpus_per_task = 1");
    let out = lierl().arg("run").arg(&gc).arg(&gd).arg("--wait").output().unwrap();
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("sweep third (grid 1 of 2)") && err.contains("sweep fourth (grid 2 of 2)"), "{err}");
    assert_eq!((done_dirs(&rc).len(), done_dirs(&rd).len()), (2, 2), "{err}");
}
