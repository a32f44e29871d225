//! Stopping and resuming against a fake worker: a second run refused, Ctrl-C (one: the checkpoints
//! are waited for; two: not), SIGTERM, SIGKILL of lierl (no orphan worker) and of a worker (retried
//! without duplicates), each sweep resumed by the same command.

mod common;

use common::*;

#[test]
fn a_second_run_is_refused_and_sigint_stops_cleanly_then_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "sigint", TWO_BY_TWO);
    let results = dir.path().join("results");
    let mut first = start_run(&grid, "sleep");
    let worker = running_worker(&results);

    let second = lierl().arg("run").arg(&grid).output().unwrap();
    assert_eq!(second.status.code(), Some(2));
    assert!(stderr(&second).contains(&format!("another `lierl run` (pid {}", first.id())), "{}", stderr(&second));
    let status = lierl().arg("status").arg(&results).output().unwrap();
    let text = String::from_utf8_lossy(&status.stdout).into_owned();
    assert!(text.contains("1 running") && text.contains(&format!("pid {worker}")), "{text}");

    unsafe { libc::kill(first.id() as i32, libc::SIGINT) };
    let code = first.wait().unwrap();
    assert_eq!(code.code(), Some(130));
    assert!(wait_gone(worker), "the worker was stopped");
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(done_dirs(&results).len(), 4);
}

/// A stop request waits for the workers to write their checkpoints — a paper-scale one takes seconds,
/// more beside other work — saying so, and a second Ctrl-C stops them at once.
#[test]
fn a_stop_waits_for_the_checkpoints_and_a_second_ctrl_c_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "grace", &TWO_BY_TWO.replace(r#"action_reprs = ["tangent", "rm"]"#, r#"action_reprs = ["tangent"]"#));
    let results = dir.path().join("results");
    let waiting = |results: &std::path::Path| {
        (0..200).any(|_| {
            std::thread::sleep(std::time::Duration::from_millis(50));
            lierl::status::job_dirs(results).unwrap_or_default().iter().any(|d| d.join("fake_waiting").exists())
        })
    };
    let checkpoints = |results: &std::path::Path| {
        lierl::status::job_dirs(results).unwrap_or_default().iter().filter(|d| d.join("fake_checkpoint").exists()).count()
    };
    // One Ctrl-C: lierl waits the 7 s the worker takes (past the 5 s it once allowed) and says so.
    let run = start_run(&grid, "slow_checkpoint");
    assert!(waiting(&results), "the worker did not start");
    let start = std::time::Instant::now();
    unsafe { libc::kill(run.id() as i32, libc::SIGINT) };
    let out = run.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    assert!(start.elapsed() >= std::time::Duration::from_secs(6), "{:?}", start.elapsed());
    assert_eq!(checkpoints(&results), 1, "the checkpoint was cut short: {}", stderr(&out));
    assert!(stderr(&out).contains("worker(s) to write their checkpoints (Ctrl-C again stops them now"), "{}", stderr(&out));

    // Two: the second stops the wait, the checkpoint is not waited for.
    let results2 = dir.path().join("results2");
    let text = std::fs::read_to_string(&grid).unwrap().replace(&results.display().to_string(), &results2.display().to_string());
    std::fs::write(&grid, text).unwrap();
    let run = std::process::Command::new(assert_cmd::cargo::cargo_bin("lierl"))
        .current_dir(repo())
        .arg("run")
        .arg(&grid)
        .args(["--workers", "1"])
        .env("FAKE_WORKER_MODE", "slow_checkpoint")
        .env("FAKE_WORKER_CHECKPOINT_SECONDS", "30")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    assert!(waiting(&results2), "the worker did not start");
    let start = std::time::Instant::now();
    unsafe { libc::kill(run.id() as i32, libc::SIGINT) };
    std::thread::sleep(std::time::Duration::from_secs(3));
    unsafe { libc::kill(run.id() as i32, libc::SIGINT) };
    let out = run.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    assert!(start.elapsed() < std::time::Duration::from_secs(15), "the second Ctrl-C was not heeded: {:?}", start.elapsed());
    assert_eq!(checkpoints(&results2), 0);
}

#[test]
fn sigkill_of_lierl_leaves_no_orphan_worker_and_a_rerun_completes() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "sigkill", TWO_BY_TWO);
    let results = dir.path().join("results");
    let mut first = start_run(&grid, "sleep");
    let worker = running_worker(&results);
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(wait_gone(worker), "worker {worker} outlived lierl");
    let status = lierl().arg("status").arg(&results).output().unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(text.contains("1 interrupted"), "{text}");
    // Killed before its first evaluation and checkpoint: status says where it stands and what a rerun does.
    assert!(text.contains("]: no evaluation yet; no checkpoint: it starts over"), "{text}");
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(done_dirs(&results).len(), 4);
}

#[test]
fn a_worker_killed_mid_job_is_retried_without_duplicates() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "kill9", TWO_BY_TWO);
    let results = dir.path().join("results");
    let run = start_run(&grid, "sleep_once");
    let worker = running_worker(&results);
    // Kill it once it is asleep mid-job (it marks that first), not while Python still starts.
    let once = grid.with_extension("once");
    assert!((0..200).any(|_| { std::thread::sleep(std::time::Duration::from_millis(50)); once.exists() }));
    unsafe { libc::kill(worker as i32, libc::SIGKILL) };
    let out = run.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("retry") && err.contains("killed by signal 9"), "{err}");
    assert_eq!(done_dirs(&results).len(), 4);
    let evals = std::fs::read_to_string(results.join("direct/tangent/tangent/seed-0/eval.csv")).unwrap();
    assert_eq!(evals.lines().count(), 3, "a header and 2 evaluations, none twice:\n{evals}");
}

/// A stop request stops: the worker lierl signalled is not retried nor recorded as failed, no other
/// job starts, and lierl exits once the worker has (well before the 5 s grace).
#[test]
fn sigterm_stops_without_retrying_or_starting_another_job() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "sigterm", TWO_BY_TWO);
    let results = dir.path().join("results");
    let mut run = start_run(&grid, "sleep");
    let worker = running_worker(&results);
    let once = grid.with_extension("once"); // written by the fake worker as it falls asleep
    assert!((0..200).any(|_| { std::thread::sleep(std::time::Duration::from_millis(50)); once.exists() }));
    let start = std::time::Instant::now();
    unsafe { libc::kill(run.id() as i32, libc::SIGTERM) };
    let status = run.wait().unwrap();
    let took = start.elapsed();
    let mut err = String::new();
    std::io::Read::read_to_string(run.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(!err.contains("retry"), "a stopped worker is not retried:\n{err}");
    assert!(wait_gone(worker));
    assert!(took < std::time::Duration::from_millis(4500), "waited {took:?}: the worker was gone at once");
    let started: Vec<_> = ["tangent/tangent", "tangent/rm", "quat/tangent", "quat/rm"]
        .iter()
        .map(|pair| results.join(format!("direct/{pair}/seed-0")))
        .filter(|d| d.join("fake_attempts").exists())
        .collect();
    assert_eq!(started.len(), 1, "no job started after the stop request: {started:?} {err}");
    assert_eq!(std::fs::read_to_string(started[0].join("fake_attempts")).unwrap(), "1");
    assert!(!started[0].join("FAILED.json").exists(), "interrupted, not failed");
    let status = lierl().arg("status").arg(&results).output().unwrap();
    assert!(String::from_utf8_lossy(&status.stdout).contains("1 interrupted"), "{}", String::from_utf8_lossy(&status.stdout));
}
