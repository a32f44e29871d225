//! The command line against a fake worker: grid errors, crash handling, retries, resume, pinning.

mod common;

use std::time::Duration;

use common::*;


#[test]
fn unknown_representation_is_named_with_the_valid_ones() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "bad", &TWO_BY_TWO.replace("\"quat\"", "\"quaternion\""));
    let out = lierl().args(["run"]).arg(&grid).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(err.contains("unknown representation \"quaternion\""), "{err}");
    assert!(err.contains("tangent, matrix, r6, quat, quat_plus, euler"), "{err}");
    assert!(!dir.path().join("results").exists(), "nothing is written for a bad grid");
}

#[test]
fn unknown_key_in_grid_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "typo", &TWO_BY_TWO.replace("[eval]", "[eval]\nevery_steps = 3"));
    let out = lierl().arg("plan").arg(&grid).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    // The file, the line and column, the unknown key and the keys that are allowed there.
    assert!(err.contains("typo.toml") && err.contains("line 8, column "), "{err}");
    assert!(err.contains("eval.every_steps: unknown setting (known: after_training, at_start, episodes, every)"), "{err}");
}

#[test]
fn a_crashing_worker_fails_the_run_with_job_id_and_stderr_tail() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "crash", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).env("FAKE_WORKER_MODE", "crash").output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("fake worker: boom in tangent rm"), "{err}");
    assert!(err.contains("exit code 3 after 2 attempt(s)"), "retried once by default: {err}");
    let job_file = dir.path().join("results/direct/tangent/rm/seed-0/job.json");
    let job: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&job_file).unwrap()).unwrap();
    let id = job["job_id"].as_str().unwrap();
    assert!(err.contains(&format!("job {id} (direct/tangent/rm/seed-0) failed")), "{err}");
    assert!(dir.path().join("results/direct/tangent/rm/seed-0/FAILED.json").exists());
    assert!(done_dirs(&dir.path().join("results")).is_empty());
}

#[test]
fn a_crash_once_is_retried_and_a_bad_job_is_not() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "flaky", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).env("FAKE_WORKER_MODE", "crash_once").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(done_dirs(&dir.path().join("results")).len(), 4);

    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "bad_job", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).env("FAKE_WORKER_MODE", "bad_job").output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("exit code 2 after 1 attempt(s)"), "{}", stderr(&out));
}

#[test]
fn second_run_reruns_nothing_and_failed_jobs_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "resume", TWO_BY_TWO);
    let results = dir.path().join("results");
    let out = lierl().arg("run").arg(&grid).env("FAKE_WORKER_MODE", "crash").output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("4 partial"), "{}", stderr(&out));
    assert_eq!(done_dirs(&results).len(), 4);
    assert!(!results.join("direct/tangent/rm/seed-0/FAILED.json").exists());
    let attempts = std::fs::read_to_string(results.join("direct/quat/tangent/seed-0/fake_attempts")).unwrap();

    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success());
    assert!(stderr(&out).contains("4 done, 0 partial, 0 new"), "{}", stderr(&out));
    assert!(stderr(&out).contains("nothing to run"));
    let again = std::fs::read_to_string(results.join("direct/quat/tangent/seed-0/fake_attempts")).unwrap();
    assert_eq!(attempts, again, "no worker started on the second run");
}

#[test]
fn changed_settings_in_the_same_results_dir_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "conflict", TWO_BY_TWO);
    assert!(lierl().arg("run").arg(&grid).output().unwrap().status.success());
    let grid = fake_grid(dir.path(), "conflict", &TWO_BY_TWO.replace("total_steps = 128", "total_steps = 192"));
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("holds a job with other settings"), "{}", stderr(&out));
    // Asked for explicitly, the old results are moved aside (kept) and the new settings run.
    let out = lierl().arg("run").arg(&grid).arg("--set-aside-changed").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let replaced = std::fs::read_dir(dir.path().join("results/replaced")).unwrap().count();
    assert_eq!(replaced, 4);
    assert_eq!(done_dirs(&dir.path().join("results/direct")).len(), 4);
}

/// A damaged job file names its directory and is set aside by --set-aside-changed (the suggestion
/// made); one that cannot be read at all is named with what would help, and set-aside is not offered.
#[test]
fn damaged_job_files_are_set_aside_only_where_that_helps() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "damaged", TWO_BY_TWO);
    assert!(lierl().arg("run").arg(&grid).output().unwrap().status.success());
    let results = dir.path().join("results");
    let garbled = results.join("direct/tangent/rm/seed-0/job.json");
    std::fs::write(&garbled, "{\"job_id\": \"trunc").unwrap();
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("direct/tangent/rm/seed-0/job.json is not a valid job file"), "{}", stderr(&out));
    assert!(stderr(&out).contains("--set-aside-changed` moves the 1 directory"), "{}", stderr(&out));
    let out = lierl().arg("run").arg(&grid).arg("--set-aside-changed").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let aside: Vec<String> = std::fs::read_dir(results.join("replaced")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(aside.len() == 1 && aside[0].starts_with("damaged-"), "{aside:?}");
    assert_eq!(done_dirs(&results.join("direct")).len(), 4, "the damaged job ran again, the others are kept");

    // A job file that cannot be read (here a directory): set-aside cannot help and is not offered.
    let unreadable = results.join("direct/quat/rm/seed-0/job.json");
    std::fs::remove_file(&unreadable).unwrap();
    std::fs::create_dir(&unreadable).unwrap();
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("could not be read: fix its permissions") && !stderr(&out).contains("--set-aside-changed"), "{}", stderr(&out));
    let out = lierl().arg("run").arg(&grid).arg("--set-aside-changed").output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
}

/// A job file edited by hand with its id kept (here a finished job's total_steps) is not taken for
/// the grid's job, finished or not: its settings no longer hash to its id, and it is named and set
/// aside like a damaged one. Every committed job file hashes to its id (read back to the bit).
#[test]
fn an_edited_job_file_is_caught_by_its_hash() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "edited", TWO_BY_TWO);
    assert!(lierl().arg("run").arg(&grid).output().unwrap().status.success());
    let results = dir.path().join("results");
    let file = results.join("direct/tangent/rm/seed-0/job.json");
    let text = std::fs::read_to_string(&file).unwrap();
    let mut job: serde_json::Value = serde_json::from_str(&text).unwrap();
    job["env"]["max_angle"] = serde_json::json!(0.5);
    std::fs::write(&file, serde_json::to_string_pretty(&job).unwrap()).unwrap();
    let out = lierl().arg("plan").arg(&grid).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("direct/tangent/rm/seed-0/job.json is not a valid job file: its settings were changed after lierl wrote it"), "{}", stderr(&out));
    let out = lierl().arg("run").arg(&grid).arg("--set-aside-changed").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(done_dirs(&results.join("direct")).len(), 4, "the edited job ran again with the grid's settings");
    for sweep in ["study_direct", "precision_direct", "quick_direct"] {
        let out = lierl().args(["plan", &format!("experiments/{sweep}.toml")]).output().unwrap();
        assert!(out.status.success(), "{sweep}: {}", stderr(&out));
    }
}

#[test]
fn workers_are_pinned_to_their_own_cores_with_thread_variables() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "pin", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).args(["--cores-per-worker", "1", "--workers", "1"]).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let cores = lierl::backend::local::available_cores();
    let seen = std::fs::read_to_string(dir.path().join("results/direct/tangent/tangent/seed-0/affinity")).unwrap();
    assert_eq!(seen.trim(), format!("{} 1", cores[0]));
}

#[test]
fn report_writes_heatmaps_from_finished_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "figs", TWO_BY_TWO);
    assert!(lierl().arg("run").arg(&grid).output().unwrap().status.success());
    let figures = dir.path().join("figures");
    let out = lierl().arg("report").arg(dir.path().join("results")).arg("--out").arg(&figures).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let png = std::fs::read(figures.join("figs/heatmap_direct_final_success_rate.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let jobs = std::fs::read_to_string(figures.join("figs/jobs.csv")).unwrap();
    assert_eq!(jobs.lines().count(), 5, "a header and 4 jobs:\n{jobs}");
    // The fake worker's evaluations are 0.1 and 0.2: the average success during training is their mean.
    assert!(jobs.lines().nth(1).unwrap().contains("0.15"), "{jobs}");
}

#[test]
fn plan_counts_jobs_and_estimates_from_measured_rates() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "plan", TWO_BY_TWO);
    let out = lierl().arg("plan").arg(&grid).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(text.contains("4 jobs, 0 done, 0 partial, 4 new"), "{text}");
    // No rate of its own yet (at most the prior from the committed sweeps, as `lierl run` would).
    assert!(text.contains("direct: 4 job(s) left") && !text.contains("median measured rate"), "{text}");

    // Finish two jobs (the fake worker records 2 s for 128 steps), then plan the rest.
    let two = fake_grid(dir.path(), "plan_two", &TWO_BY_TWO.replace("action_reprs = [\"tangent\", \"rm\"]", "action_reprs = [\"tangent\"]"));
    assert!(lierl().arg("run").arg(&two).output().unwrap().status.success());
    let out = lierl().arg("plan").arg(&grid).args(["--workers", "1"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(text.contains("4 jobs, 2 done, 0 partial, 2 new"), "{text}");
    assert!(text.contains("direct: 2 job(s) left, 4 s of worker time"), "{text}");
}

/// `lierl plan A B` previews the queue `lierl run A B` runs: each grid's plan in order, then what is
/// left of the whole queue; `--results` and `--json` take one grid.
#[test]
fn plan_takes_the_grids_of_a_queue() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let first = fake_grid(&a, "first", TWO_BY_TWO);
    let second = fake_grid(&b, "second", &TWO_BY_TWO.replace("action_reprs = [\"tangent\", \"rm\"]", "action_reprs = [\"tangent\"]"));
    assert!(lierl().arg("run").arg(&second).output().unwrap().status.success());
    let out = lierl().arg("plan").arg(&first).arg(&second).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let (one, two) = (text.find("== grid 1 of 2: ").expect(&text), text.find("== grid 2 of 2: ").expect(&text));
    assert!(one < two && text[one..two].contains("sweep first: 4 jobs, 0 done, 0 partial, 4 new"), "{text}");
    assert!(text[two..].contains("sweep second: 2 jobs, 2 done, 0 partial, 0 new"), "{text}");
    assert!(text.contains("queue: 4 job(s) left in 2 grids"), "{text}");
    for flag in [&["--json"][..], &["--results", "elsewhere"][..]] {
        let out = lierl().arg("plan").arg(&first).arg(&second).args(flag).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{flag:?}");
        assert!(stderr(&out).contains(&format!("{} takes one grid, and 2 were given", flag[0])), "{}", stderr(&out));
    }
    // A mistake in the last grid is found before anything is planned.
    let broken = fake_grid(&b, "broken", &TWO_BY_TWO.replace("\"quat\"", "\"quaternion\""));
    let out = lierl().arg("plan").arg(&first).arg(&broken).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty() && stderr(&out).contains("lierl calls it \"quat\""), "{}", stderr(&out));
}

fn start_run(grid: &std::path::Path, mode: &str) -> std::process::Child {
    let once = grid.with_extension("once");
    std::process::Command::new(assert_cmd::cargo::cargo_bin("lierl"))
        .current_dir(repo())
        .env("FAKE_WORKER_ONCE_FILE", once)
        .arg("run")
        .arg(grid)
        .args(["--workers", "1"])
        .env("FAKE_WORKER_MODE", mode)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Wait until some job of `results` has a running worker; return its pid.
fn running_worker(results: &std::path::Path) -> u32 {
    for _ in 0..200 {
        for dir in lierl::status::job_dirs(results).unwrap_or_default() {
            if let Some(r) = lierl::store::read_running(&dir) {
                return r.pid;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    panic!("no worker started under {}", results.display());
}

fn alive(pid: u32) -> bool {
    // A zombie still answers kill(0): read its state instead.
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| !s.contains(") Z "))
}

fn wait_gone(pid: u32) -> bool {
    (0..100).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(50));
        !alive(pid)
    })
}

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

#[test]
fn a_corrupt_result_is_detected_and_only_that_job_reruns() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "corrupt", TWO_BY_TWO);
    let results = dir.path().join("results");
    assert!(lierl().arg("run").arg(&grid).output().unwrap().status.success());
    let broken = results.join("direct/quat/rm/seed-0");
    std::fs::write(broken.join("summary.csv"), "").unwrap();
    let plan = lierl().arg("plan").arg(&grid).output().unwrap();
    let text = String::from_utf8_lossy(&plan.stdout).into_owned();
    assert!(text.contains("corrupt result (summary.csv is empty)"), "{text}");
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(stderr(&out).contains("3 done, 1 partial, 0 new"), "{}", stderr(&out));
    assert_eq!(std::fs::read_to_string(broken.join("fake_attempts")).unwrap(), "2");
    assert_eq!(std::fs::read_to_string(results.join("direct/quat/tangent/seed-0/fake_attempts")).unwrap(), "1");
}

#[test]
fn plan_and_status_speak_json_and_runs_record_provenance() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "json", TWO_BY_TWO);
    assert!(lierl().arg("run").arg(&grid).output().unwrap().status.success());
    let plan = lierl().arg("plan").arg(&grid).arg("--json").output().unwrap();
    let value: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    assert_eq!(value["done"], 4);
    assert_eq!(value["jobs"][0]["job"]["task"], "direct");
    let status = lierl().arg("status").arg(dir.path().join("results")).arg("--json").output().unwrap();
    let value: serde_json::Value = serde_json::from_slice(&status.stdout).unwrap();
    assert_eq!(value[0]["done"], 4);
    let provenance: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("results/direct/tangent/rm/seed-0/provenance.json")).unwrap(),
    )
    .unwrap();
    // The commit lierl was built from (build.rs), not whatever the checkout's HEAD says at run time.
    assert_eq!(provenance["git_commit"], env!("LIERL_BUILD_COMMIT"), "{provenance}");
    assert!(provenance["git_commit"].as_str().is_some_and(|c| c.len() == 40), "{provenance}");
    assert_eq!(provenance["git_dirty"], env!("LIERL_BUILD_DIRTY") == "true", "{provenance}");
    assert!(provenance["started"].as_str().unwrap().ends_with('Z'));
    assert!(provenance["finished"].as_str().unwrap().ends_with('Z'));
    assert!(provenance["run_started"].as_str().unwrap().ends_with('Z'), "the run's start, its own key: {provenance}");
    assert_eq!(provenance["backend"], "local");
    let text = std::fs::read_to_string(dir.path().join("results/direct/tangent/rm/seed-0/provenance.json")).unwrap();
    assert_eq!(text.matches("\"started\"").count(), 1, "one \"started\" key: {text}");
    let completions = lierl().args(["completions", "bash"]).output().unwrap();
    assert!(String::from_utf8_lossy(&completions.stdout).contains("complete -F"));
}

/// A results directory holding jobs of job schema 1 (the committed reduced reproduction) is never
/// taken for today's jobs: `plan` and `run` say which schema made them and what changed, and touch nothing.
#[test]
fn schema_1_results_are_named_and_never_mixed_with_todays() {
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("results");
    let job = "direct/tangent/tangent/seed-0";
    let from = repo().join("experiments/results/quick_direct").join(job);
    let to = results.join(job);
    std::fs::create_dir_all(&to).unwrap();
    for entry in std::fs::read_dir(&from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
    let before = std::fs::read_to_string(to.join("job.json")).unwrap();
    for command in ["plan", "run"] {
        let out = lierl().arg(command).arg("experiments/quick_direct.toml").arg("--results").arg(&results).output().unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), stderr(&out));
        assert!(text.contains("id fd1822f5720f9a66"), "{command}: {text}");
        assert!(text.contains("made under job schema 1, this lierl writes schema 2"), "{command}: {text}");
        assert!(text.contains("networks saw achieved_goal too"), "{command}: {text}");
    }
    assert_eq!(std::fs::read_to_string(to.join("job.json")).unwrap(), before, "nothing was changed");
    assert!(to.join("DONE").exists());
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

/// Output that is not UTF-8, and a 3 MB line, neither stop lierl reading the worker: the job
/// finishes, the log keeps every byte, and a crash's stderr tail is kept, decoded lossily and capped.
#[test]
fn worker_output_that_is_not_utf8_is_kept_and_read_on() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "bytes", TWO_BY_TWO);
    let results = dir.path().join("results");
    let out = lierl().arg("run").arg(&grid).env("FAKE_WORKER_MODE", "binary").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(done_dirs(&results).len(), 4);
    let log = std::fs::read(results.join("direct/tangent/rm/seed-0/stderr.log")).unwrap();
    assert!(log.windows(5).any(|w| w == b"caf\xe9 "), "the log keeps the raw bytes");
    assert!(log.len() > 3_000_000);

    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "bytes_crash", TWO_BY_TWO);
    let results = dir.path().join("results");
    let out = lierl().arg("run").arg(&grid).args(["--retries", "0"]).env("FAKE_WORKER_MODE", "binary_crash").output().unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let failure: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(results.join("direct/tangent/rm/seed-0/FAILED.json")).unwrap()).unwrap();
    let tail = failure["stderr_tail"].as_str().unwrap();
    assert!(tail.contains("fatal: \u{fffd} boom") && tail.contains("caf\u{fffd}"), "{}", &tail[tail.len().saturating_sub(300)..]);
    assert!(tail.len() <= 30 * (lierl::store::MAX_LINE_BYTES + 1), "the tail is capped: {} bytes", tail.len());
}

/// A 400 MB line of worker output costs lierl no more memory than a short one: what is kept of a
/// line is capped (the log file keeps every byte), and the failure's tail is the capped line.
#[test]
fn a_400_mb_output_line_is_logged_without_being_held_in_memory() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "huge", &TWO_BY_TWO.replace("action_reprs = [\"tangent\", \"rm\"]", "action_reprs = [\"tangent\"]").replace("state_reprs = [\"tangent\", \"quat\"]", "state_reprs = [\"tangent\"]"));
    let results = dir.path().join("results");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_lierl"))
        .current_dir(repo())
        .arg("run")
        .arg(&grid)
        .args(["--retries", "0"])
        .env("FAKE_WORKER_MODE", "huge_line")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let status_file = format!("/proc/{}/status", child.id());
    let mut peak_kib = 0u64;
    let status = loop {
        if let Ok(text) = std::fs::read_to_string(&status_file) {
            if let Some(kib) = text.lines().find_map(|l| l.strip_prefix("VmHWM:")).and_then(|v| v.trim().trim_end_matches(" kB").trim().parse().ok()) {
                peak_kib = peak_kib.max(kib);
            }
        }
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(1));
    let log = std::fs::metadata(results.join("direct/tangent/tangent/seed-0/stderr.log")).unwrap().len();
    assert!(log > 400 << 20, "the log keeps every byte: {log}");
    eprintln!("lierl peak memory with a 400 MB line: {} MiB", peak_kib / 1024);
    assert!(peak_kib > 0 && peak_kib < 100 * 1024, "lierl's peak memory was {} MiB with a 400 MB line", peak_kib / 1024);
    let failure: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(results.join("direct/tangent/tangent/seed-0/FAILED.json")).unwrap()).unwrap();
    let tail = failure["stderr_tail"].as_str().unwrap();
    assert!(tail.ends_with("fatal: after the huge line") && tail.len() <= lierl::store::MAX_LINE_BYTES + 100, "{}", tail.len());
}

/// Every subcommand names the results the same way (`--results DIR`), and nonsense flags are
/// refused before anything is written.
#[test]
fn results_flag_everywhere_and_flag_ranges() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "flags", TWO_BY_TWO);
    let results = dir.path().join("elsewhere");
    assert!(lierl().arg("run").arg(&grid).arg("--results").arg(&results).output().unwrap().status.success());
    let status = lierl().arg("status").arg("--results").arg(&results).output().unwrap();
    assert!(status.status.success(), "{}", stderr(&status));
    assert!(String::from_utf8_lossy(&status.stdout).contains("4 done"), "{}", String::from_utf8_lossy(&status.stdout));
    let figures = dir.path().join("figures");
    let report = lierl().arg("report").arg("--results").arg(&results).arg("--out").arg(&figures).output().unwrap();
    assert!(report.status.success(), "{}", stderr(&report));
    assert!(figures.join("flags/cells.csv").exists());
    let plan = lierl().arg("plan").arg(&grid).arg("--results").arg(&results).output().unwrap();
    assert!(stderr(&plan).contains("4 done") || String::from_utf8_lossy(&plan.stdout).contains("4 done"));
    let finished = lierl().arg("status").arg("--results").arg(&results).arg("--finished").output().unwrap();
    let listed: Vec<String> = String::from_utf8_lossy(&finished.stdout).lines().map(str::to_string).collect();
    // The sweep's record and grid, then each finished job's files (not its folder, which may hold
    // what stays out of git: checkpoints, saved policies).
    let jobs = |listed: &[String]| listed.iter().skip(2).map(|l| std::path::Path::new(l).parent().unwrap().to_path_buf()).collect::<std::collections::BTreeSet<_>>();
    assert!(listed[0].ends_with("sweep.json") && listed[1].ends_with("grid.toml"), "{listed:?}");
    assert_eq!(jobs(&listed).len(), 4, "the 4 finished jobs: {listed:?}");
    assert!(listed.iter().any(|l| l.ends_with("direct/quat/rm/seed-0/job.json")) && listed.iter().any(|l| l.ends_with("direct/quat/rm/seed-0/DONE")), "{listed:?}");
    assert!(listed.iter().skip(2).all(|l| std::path::Path::new(l).is_file()), "{listed:?}");
    std::fs::remove_file(results.join("direct/quat/rm/seed-0/DONE")).unwrap();
    let finished = lierl().arg("status").arg("--results").arg(&results).arg("--finished").output().unwrap();
    let listed: Vec<String> = String::from_utf8_lossy(&finished.stdout).lines().map(str::to_string).collect();
    assert_eq!(jobs(&listed).len(), 3, "an unfinished job is not listed: {listed:?}");
    let cancel = lierl().arg("cancel").arg("--results").arg(&results).output().unwrap();
    assert!(!stderr(&cancel).contains("unexpected argument"), "{}", stderr(&cancel));

    let fresh = dir.path().join("never");
    for flags in [&["--cores-per-worker", "0"][..], &["--timeout", "0"], &["--workers", "0"], &["--wait"]] {
        let out = lierl().arg("run").arg(&grid).arg("--results").arg(&fresh).args(flags).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {}", stderr(&out));
        assert!(!fresh.exists(), "{flags:?} wrote {}", fresh.display());
    }
}

/// Before a sweep has finished a job, `plan` scales the finished jobs of other sweeps beside it to
/// the new settings (a prior estimate), and compares the two once the sweep's own jobs finish.
#[test]
fn plan_estimates_a_new_sweep_from_other_sweeps_before_its_first_job() {
    let dir = tempfile::tempdir().unwrap();
    // Settings under which the jobs train (train_freq ≤ total_steps, one-env-step episodes done by then).
    let trained = TWO_BY_TWO.replace("[eval]", "[algorithm]\ntrain_freq = 64\n[env]\nepisode_steps = 2\n[eval]");
    // The fake worker's jobs: 2 s of wall time, 1 s of it in updates, per job.
    let first = fake_grid_beside(dir.path(), "first", &trained);
    assert!(lierl().arg("run").arg(&first).output().unwrap().status.success());
    // Finished job folders beside the sweeps that belong to no sweep (a copy among other data) are
    // not walked into: the references are the sweeps' own jobs.
    std::fs::create_dir_all(dir.path().join("results/stray/deep")).unwrap();
    let copied = std::process::Command::new("cp").arg("-r").arg(dir.path().join("results/first/direct")).arg(dir.path().join("results/stray/deep/")).status().unwrap();
    assert!(copied.success() && !done_dirs(&dir.path().join("results/stray")).is_empty());
    let second = fake_grid_beside(dir.path(), "second", &trained.replace("seeds = 1", "seeds = 2"));
    let plan = lierl().arg("plan").arg(&second).output().unwrap();
    let text = String::from_utf8_lossy(&plan.stdout).into_owned();
    // 8 jobs of the same settings: 8 × 2 s, from the 4 jobs of sweep "first" — the estimate `lierl
    // run` starts them by, and the prior's own line with where it comes from.
    assert!(text.contains("direct: 8 job(s) left, 16 s of worker time at the prior from other sweeps' finished jobs (below)"), "{text}");
    assert!(text.contains("prior estimate: 16 s of worker time") && text.contains("from 4 finished job(s) of other sweeps"), "{text}");
    // Double the batch: the update work doubles, the rest does not (8 × (2 × 1 + 1) s).
    let bigger = fake_grid_beside(dir.path(), "bigger", &trained.replace("seeds = 1", "seeds = 2").replace("train_freq = 64", "train_freq = 64\nbatch_size = 8192"));
    let text = String::from_utf8_lossy(&lierl().arg("plan").arg(&bigger).output().unwrap().stdout).into_owned();
    assert!(text.contains("prior estimate: 24 s of worker time"), "{text}");
    // A precision no reference ran with: said, since bfloat16 runs ~3× faster than float32.
    let bf16 = fake_grid_beside(dir.path(), "bf16", &trained.replace("train_freq = 64", "train_freq = 64\nupdate_precision = \"bfloat16\""));
    let text = String::from_utf8_lossy(&lierl().arg("plan").arg(&bf16).output().unwrap().stdout).into_owned();
    assert!(text.contains("(no reference job ran with bfloat16 updates"), "{text}");
    // Another task than any reference job's: no estimate, said so (not "0 s of worker time").
    let arm = fake_grid_beside(dir.path(), "arm", &trained.replace("name = \"direct\"", "name = \"arm\""));
    let text = String::from_utf8_lossy(&lierl().arg("plan").arg(&arm).output().unwrap().stdout).into_owned();
    assert!(text.contains("prior estimate: none — the 4 finished job(s) of other sweeps") && text.contains("other tasks than this grid's arm"), "{text}");
    assert!(!text.contains("0 s of worker time"), "{text}");
    // Once the sweep's jobs finish, plan checks the prior against what they took (the fake's 2 s each).
    assert!(lierl().arg("run").arg(&second).output().unwrap().status.success());
    let text = String::from_utf8_lossy(&lierl().arg("plan").arg(&second).output().unwrap().stdout).into_owned();
    assert!(
        text.contains("prior check: for the 8 finished job(s) (on this machine since it booted, as the prior's) the prior estimate (from other sweeps) said 16 s, they took 16 s (1.00×"),
        "{text}"
    );
}

/// A task that only another CPU model ran (tasks B and C of the reduced reproduction, run on the
/// Xeon, planned on the EPYC): `plan`'s prior takes its time outside the updates from that CPU's
/// jobs, scaled by this CPU's time over theirs on a task both ran, and says so.
#[test]
fn plan_scales_a_task_only_another_cpu_ran_through_a_task_both_ran() {
    let dir = tempfile::tempdir().unwrap();
    let trained = TWO_BY_TWO.replace("[eval]", "[algorithm]\ntrain_freq = 64\n[env]\nepisode_steps = 2\n[eval]");
    let sweep = |name: &str, body: &str| fake_grid_beside(dir.path(), name, body);
    let arm = trained.replace("name = \"direct\"", "name = \"arm\"");
    // The fake's jobs spend 1 s in updates. On the other CPU a task-A job takes 2 s and a task-B job
    // 5 s; here a task-A job takes 3 s: twice the other CPU's 1 s outside the updates.
    for (name, body, cpu, wall) in [("there_a", &trained, "Other CPU 9000", "2.0"), ("there_b", &arm, "Other CPU 9000", "5.0"), ("here_a", &trained, "", "3.0")] {
        let mut run = lierl();
        run.arg("run").arg(sweep(name, body)).env("FAKE_WORKER_WALL", wall);
        if !cpu.is_empty() {
            run.env("FAKE_WORKER_CPU_MODEL", cpu);
        }
        let out = run.output().unwrap();
        assert!(out.status.success(), "{name}: {}", stderr(&out));
    }
    let new_b = sweep("new_b", &arm.replace("seeds = 1", "seeds = 2"));
    let out = lierl().arg("plan").arg(&new_b).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{}", stderr(&out));
    // 8 jobs × (1 s of updates at this CPU's rate + 4 s outside them on the other CPU × 2).
    assert!(text.contains("prior estimate: 72 s of worker time"), "{text}");
    assert!(
        text.contains("(arm: no reference job of this CPU ran it; its time outside the updates is from 4 job(s) on Other CPU 9000, scaled by 2.00×"),
        "{text}"
    );
    // Task A, which this CPU ran, is this CPU's own (8 × 3 s), and says nothing of another CPU.
    let new_a = sweep("new_a", &trained.replace("seeds = 1", "seeds = 2"));
    let text = String::from_utf8_lossy(&lierl().arg("plan").arg(&new_a).output().unwrap().stdout).into_owned();
    assert!(text.contains("prior estimate: 24 s of worker time") && !text.contains("Other CPU"), "{text}");
}

/// A worker's `warning` line (a run resumed on another kind of CPU) is shown by `lierl run` with the
/// job it is about, and the run goes on.
#[test]
fn a_workers_warning_is_shown_with_its_job() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "warned", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).env("FAKE_WORKER_WARNING", "resumes on another kind of CPU").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert_eq!(err.matches(": resumes on another kind of CPU").count(), 4, "{err}");
    assert!(err.lines().any(|l| l.starts_with("warning direct tangent→tangent s0 [") && l.ends_with("]: resumes on another kind of CPU")), "{err}");
}

/// An OS error is said once, with the path it is about; a device is not read as a grid.
#[test]
fn os_errors_are_printed_once_and_devices_are_refused() {
    let out = lierl().args(["run", "no/such/grid.toml"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
    assert!(err.contains("cannot read grid file no/such/grid.toml"), "{err}");
    let out = lierl().args(["plan", "/dev/zero"]).timeout(std::time::Duration::from_secs(20)).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("not a regular file"), "{}", stderr(&out));
}

/// `plan --calibrate` runs one short job per kind (task, action, algorithm, precision, batch) with the
/// worker, scales its measured rates to the jobs left, and writes nothing into the sweep's results.
#[test]
fn plan_calibrate_measures_each_kind_of_job_and_leaves_the_results_alone() {
    let dir = tempfile::tempdir().unwrap();
    let body = TWO_BY_TWO
        .replace("every = 64", "every = 640")
        .replace("total_steps = 128", "total_steps = 6400")
        .replace("[eval]", "[algorithm]\ntrain_freq = 64\n[eval]");
    let grid = fake_grid(dir.path(), "calib", &body);
    let out = lierl().args(["plan", "--calibrate", "--cores-per-worker", "1", "--workers", "2"]).arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    // The fake worker: 1 s of updates, 0.5 s of rollout, 0.1 s per evaluation, whatever the length.
    // learning_starts is 1,536 here (the first call after every env's first episode). Calibration
    // runs: 1,536 + 3 · 64 = 1,728 steps, 120 updates; a real job: (6,400 − 1,536)/64 · 40 = 3,040
    // updates, 6,400 steps, 11 evaluations: 3040/120 · 1 + 6400/1728 · 0.5 + 11 · 0.1 = 28.3 s; 4 jobs 113 s.
    assert!(
        text.contains("calibrated estimate: 113 s of worker time, 57 s on 2 worker(s) of 1 core(s) — from 2 short run(s)"),
        "{text}\n{}",
        stderr(&out)
    );
    assert!(!dir.path().join("results").exists(), "plan --calibrate wrote into the sweep's results");
}

/// The job schema has one owner (src/schema.rs): the worker's copy and the docs' table are what
/// `lierl schema` writes now (regenerate them with `lierl schema > python_workers/lierl_worker/job_schema.json`
/// and `lierl schema --markdown` between docs/protocol.md's markers).
#[test]
fn the_worker_and_the_docs_hold_the_schema_lierl_writes() {
    let json = lierl().arg("schema").output().unwrap();
    assert!(json.status.success());
    let committed = std::fs::read_to_string(repo().join("python_workers/lierl_worker/job_schema.json")).unwrap();
    assert_eq!(String::from_utf8(json.stdout).unwrap(), committed, "run `lierl schema > python_workers/lierl_worker/job_schema.json`");
    let md = lierl().args(["schema", "--markdown"]).output().unwrap();
    let docs = std::fs::read_to_string(repo().join("docs/protocol.md")).unwrap();
    let between = docs.split("<!-- schema:begin -->\n").nth(1).and_then(|rest| rest.split("<!-- schema:end -->").next()).unwrap();
    assert_eq!(between, String::from_utf8(md.stdout).unwrap(), "docs/protocol.md's Allowed values table is stale");
}

/// Many failed jobs (a broken environment): the first ten are printed with their stderr tails, then
/// a count and where to see them all.
#[test]
fn many_failures_are_summarised_after_the_first_ten() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "broken", &TWO_BY_TWO.replace("seeds = 1", "seeds = 3"));
    let out = lierl().arg("run").arg(&grid).args(["--retries", "0"]).env("FAKE_WORKER_MODE", "crash").output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("sweep broken: 0 finished, 12 failed"), "{err}");
    assert_eq!(err.matches("--- stderr tail ---").count(), 10, "{err}");
    assert!(err.contains("… and 2 more failed job(s): `lierl status"), "{err}");
}

#[test]
fn the_time_table_grid_re_runs_the_studys_first_jobs_with_their_ids() {
    // experiments/study_direct_time.toml says its 21 jobs are study_direct's diagonal and quat→rm
    // seeds 0–2 (same ids, so the same numbers): hold it to that.
    let plan = |grid: &str| -> serde_json::Value {
        let out = lierl().args(["plan", grid, "--json"]).output().unwrap();
        assert!(out.status.success(), "{grid}: {}", stderr(&out));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let ids = |value: &serde_json::Value| -> Vec<String> {
        value["jobs"].as_array().unwrap().iter().map(|j| j["job"]["job_id"].as_str().unwrap().to_string()).collect()
    };
    let time = plan("experiments/study_direct_time.toml");
    let study: Vec<String> = ids(&plan("experiments/study_direct.toml"));
    let time_ids = ids(&time);
    assert_eq!(time_ids.len(), 21);
    assert_eq!(time_ids[..], study[..21], "the study's first part, in its order");
    for job in time["jobs"].as_array().unwrap() {
        let (s, a) = (job["job"]["state_repr"].as_str().unwrap(), job["job"]["action_repr"].as_str().unwrap());
        assert!(s == a || (s == "quat" && a == "rm"), "{s}→{a}");
    }
}

/// Two fake grids with their own results directories: (tempdir, grid paths, results paths).
fn two_grids() -> (tempfile::TempDir, [std::path::PathBuf; 2], [std::path::PathBuf; 2]) {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let grids = [fake_grid(&a, "first", TWO_BY_TWO), fake_grid(&b, "second", TWO_BY_TWO)];
    (dir, grids, [a.join("results"), b.join("results")])
}

/// Job directories (finished or not) under a results directory.
fn job_dirs(results: &std::path::Path) -> usize {
    walk(results).into_iter().filter(|d| d.file_name().is_some_and(|n| n.to_string_lossy().starts_with("seed-"))).count()
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        if entry.path().is_dir() {
            out.push(entry.path());
            out.extend(walk(&entry.path()));
        }
    }
    out
}

/// When each finished job of `results` started and ended (the fake worker's `fake_span`).
fn spans(results: &std::path::Path) -> Vec<(f64, f64)> {
    done_dirs(results)
        .iter()
        .map(|d| {
            let text = std::fs::read_to_string(d.join("fake_span")).unwrap();
            let v: Vec<f64> = text.split_whitespace().map(|x| x.parse().unwrap()).collect();
            (v[0], v[1])
        })
        .collect()
}

#[test]
fn a_queue_of_grids_runs_them_in_order_and_is_checked_before_it_starts() {
    let (dir, [a, b], [ra, rb]) = two_grids();
    let out = lierl().arg("run").arg(&a).arg(&b).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains("sweep first (grid 1 of 2): 4 jobs") && err.contains("sweep second (grid 2 of 2): 4 jobs"), "{err}");
    assert!(err.contains("running 8 job(s) of 2 grids, one after the other on"), "{err}");
    assert!(err.contains("sweep first: 4 finished, 0 failed") && err.contains("sweep second: 4 finished, 0 failed"), "{err}");
    assert_eq!((done_dirs(&ra).len(), done_dirs(&rb).len()), (4, 4));
    // Again: nothing to do in either.
    let again = lierl().arg("run").arg(&a).arg(&b).output().unwrap();
    assert!(again.status.success() && stderr(&again).contains("4 jobs, 4 done, 0 partial, 0 new"), "{}", stderr(&again));

    // A mistake anywhere in the queue is found before anything runs or is written.
    let fresh = dir.path().join("c");
    std::fs::create_dir_all(&fresh).unwrap();
    let c = fake_grid(&fresh, "third", TWO_BY_TWO);
    let bad = fresh.join("bad.toml");
    std::fs::write(&bad, "name = \"bad\"\nstate_reprs = [\"quaternion\"]\naction_reprs = [\"tangent\"]\n[[tasks]]\nname = \"direct\"\n").unwrap();
    let out = lierl().arg("run").arg(&c).arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("quaternion"), "{}", stderr(&out));
    assert!(!fresh.join("results").exists(), "the first grid ran although the second is invalid");
    let twice = lierl().arg("run").arg(&c).arg(&c).output().unwrap();
    assert_eq!(twice.status.code(), Some(2));
    assert!(stderr(&twice).contains("is given twice"), "{}", stderr(&twice));
    let copy = fresh.join("copy.toml");
    std::fs::copy(&c, &copy).unwrap();
    let same = lierl().arg("run").arg(&c).arg(&copy).output().unwrap();
    assert_eq!(same.status.code(), Some(2));
    assert!(stderr(&same).contains("the same results directory"), "{}", stderr(&same));
    // Also where two spellings name one directory: through a symlink, before it exists.
    std::fs::create_dir_all(dir.path().join("real")).unwrap();
    std::os::unix::fs::symlink(dir.path().join("real"), dir.path().join("link")).unwrap();
    let spelled = |name: &str, via: &str| {
        let text = std::fs::read_to_string(&c).unwrap().replace(&fresh.join("results").display().to_string(), &dir.path().join(via).join("r").display().to_string());
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, text.replace("name = \"third\"", &format!("name = \"{name}\""))).unwrap();
        path
    };
    let (real, link) = (spelled("viareal", "real"), spelled("vialink", "link"));
    let aliased = lierl().arg("run").arg(&real).arg(&link).output().unwrap();
    assert_eq!(aliased.status.code(), Some(2), "{}", stderr(&aliased));
    assert!(stderr(&aliased).contains("the same results directory"), "{}", stderr(&aliased));
    assert!(!dir.path().join("real/r").exists());
    let results = lierl().arg("run").arg(&c).arg(&a).arg("--results").arg(dir.path().join("x")).output().unwrap();
    assert_eq!(results.status.code(), Some(2));
    assert!(stderr(&results).contains("--results names one sweep's directory"), "{}", stderr(&results));
    assert!(!fresh.join("results").exists() && !dir.path().join("x").exists());
}

/// A local queue is one stream of jobs: the next grid's jobs start in order, after every job of the
/// grid before has started, and a worker that is free at a grid's end goes on to the next grid
/// instead of waiting for the grid's last job; on one worker that is strictly one grid after the other.
#[test]
fn a_local_queue_streams_its_grids_in_order_without_idle_workers() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    // Three jobs on two workers: the third runs alone unless the second grid fills the other worker.
    let three = TWO_BY_TWO.replace(r#"state_reprs = ["tangent", "quat"]"#, r#"state_reprs = ["tangent"]"#).replace(
        r#"action_reprs = ["tangent", "rm"]"#,
        r#"action_reprs = ["tangent", "rm", "quat"]"#,
    );
    let (first, second) = (fake_grid(&a, "first", &three), fake_grid(&b, "second", TWO_BY_TWO));
    let (ra, rb) = (a.join("results"), b.join("results"));
    // Jobs of 3 s, so that the interpreters' start-up jitter on a loaded machine (up to a second or
    // so) stays well inside the tolerances below, and a second grid started too early (3 s early)
    // stays outside them.
    let out = lierl().arg("run").arg(&first).arg(&second).args(["--workers", "2"]).env("FAKE_WORKER_SLEEP", "3").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!((done_dirs(&ra).len(), done_dirs(&rb).len()), (3, 4));
    let (sa, sb) = (spans(&ra), spans(&rb));
    let last_end_of_first = sa.iter().map(|s| s.1).fold(f64::MIN, f64::max);
    let last_start_of_first = sa.iter().map(|s| s.0).fold(f64::MIN, f64::max);
    let first_start_of_second = sb.iter().map(|s| s.0).fold(f64::MAX, f64::min);
    assert!(first_start_of_second < last_end_of_first - 1.0, "a worker waited for the first grid's last job: {sa:?} {sb:?}");
    // Started together (two free workers), the two workers' interpreters may come up in either order.
    assert!(first_start_of_second >= last_start_of_first - 1.5, "the second grid started before the first's jobs had: {sa:?} {sb:?}");
    // Each grid's provenance is its own: its sweep.json names its grid.
    for (results, name) in [(&ra, "first"), (&rb, "second")] {
        let sweep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(results.join("sweep.json")).unwrap()).unwrap();
        assert_eq!(sweep["name"], name, "{sweep}");
    }

    // One worker: strictly one grid after the other.
    let (_dir, [a, b], [ra, rb]) = two_grids();
    let out = lierl().arg("run").arg(&a).arg(&b).args(["--workers", "1"]).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let last_of_first = spans(&ra).iter().map(|s| s.1).fold(f64::MIN, f64::max);
    let first_of_second = spans(&rb).iter().map(|s| s.0).fold(f64::MAX, f64::min);
    assert!(last_of_first <= first_of_second, "on one worker the second grid started before the first had ended");
}

#[test]
fn a_queue_goes_on_after_a_failure_stops_on_fail_fast_and_on_sigint() {
    let (_dir, [a, b], [ra, rb]) = two_grids();
    let fail_fast = lierl().arg("run").arg(&a).arg(&b).args(["--fail-fast", "--retries", "0"]).env("FAKE_WORKER_MODE", "crash").output().unwrap();
    assert_eq!(fail_fast.status.code(), Some(1), "{}", stderr(&fail_fast));
    assert!(stderr(&fail_fast).contains("later grid(s) are not started"), "{}", stderr(&fail_fast));
    assert_eq!(job_dirs(&rb), 0, "the second grid was started after --fail-fast stopped the first");
    let keep_going = lierl().arg("run").arg(&a).arg(&b).args(["--retries", "0"]).env("FAKE_WORKER_MODE", "crash").output().unwrap();
    assert_eq!(keep_going.status.code(), Some(1), "{}", stderr(&keep_going));
    assert_eq!(job_dirs(&rb), 4, "the second grid's jobs ran although the first had failures");
    assert_eq!(done_dirs(&ra).len() + done_dirs(&rb).len(), 0);

    // Interrupted in the first grid: the queue ends there (130), and the same command resumes it.
    let (_dir, [a, b], [ra, rb]) = two_grids();
    let mut first = std::process::Command::new(assert_cmd::cargo::cargo_bin("lierl"))
        .current_dir(repo())
        .env("FAKE_WORKER_ONCE_FILE", a.with_extension("once"))
        .env("FAKE_WORKER_MODE", "sleep_once")
        .arg("run")
        .arg(&a)
        .arg(&b)
        .args(["--workers", "1"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let worker = running_worker(&ra);
    unsafe { libc::kill(first.id() as i32, libc::SIGINT) };
    assert_eq!(first.wait().unwrap().code(), Some(130));
    assert!(wait_gone(worker));
    assert_eq!(job_dirs(&rb), 0, "the queue went on to the second grid after the interrupt");
    let out = lierl().arg("run").arg(&a).arg(&b).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!((done_dirs(&ra).len(), done_dirs(&rb).len()), (4, 4));
}

#[test]
fn seeds_select_the_jobs_run_and_plan_see() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "seeds", &TWO_BY_TWO.replace("seeds = 1", "seeds = 3"));
    let results = dir.path().join("results");
    let plan = lierl().arg("plan").arg(&grid).args(["--seeds", "0,2", "--json"]).output().unwrap();
    assert!(plan.status.success(), "{}", stderr(&plan));
    let value: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let seeds: std::collections::BTreeSet<u64> = value["jobs"].as_array().unwrap().iter().map(|j| j["job"]["seed"].as_u64().unwrap()).collect();
    assert_eq!((value["jobs"].as_array().unwrap().len(), seeds.into_iter().collect::<Vec<_>>()), (8, vec![0, 2]));
    let out = lierl().arg("run").arg(&grid).args(["--seeds", "1-2"]).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("8 jobs of seeds 1-2, 0 done"), "{}", stderr(&out));
    let done: Vec<String> = done_dirs(&results).iter().map(|d| d.file_name().unwrap().to_string_lossy().into_owned()).collect();
    assert_eq!(done.len(), 8);
    assert!(done.iter().all(|d| d != "seed-0"), "{done:?}");
    // The rest of the grid is still there to run.
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success() && stderr(&out).contains("12 jobs, 8 done, 0 partial, 4 new"), "{}", stderr(&out));
    for (bad, says) in [("7", "no job has seed 7 (its seeds: 0, 1, 2)"), ("2-0", "write 0-2"), ("x", "\"x\" is not a seed")] {
        let out = lierl().arg("run").arg(&grid).args(["--seeds", bad]).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{bad}");
        assert!(stderr(&out).contains(says), "{bad}: {}", stderr(&out));
    }
}

#[test]
fn the_demos_float32_twin_is_the_demo_but_its_precision() {
    // `make run` runs experiments/quick_float32.toml on CPUs without bfloat16 units: it must be
    // quick.toml's jobs (pairs, seed, steps, every setting) in float32, and float32 the study's.
    let jobs = |grid: &str| -> Vec<serde_json::Value> {
        let out = lierl().args(["plan", grid, "--json"]).output().unwrap();
        assert!(out.status.success(), "{grid}: {}", stderr(&out));
        let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        value["jobs"].as_array().unwrap().iter().map(|j| j["job"].clone()).collect()
    };
    let (bf16, f32) = (jobs("experiments/quick.toml"), jobs("experiments/quick_float32.toml"));
    assert_eq!(bf16.len(), 4);
    assert_eq!(bf16.len(), f32.len());
    let study = jobs("experiments/study_direct.toml");
    for (mut a, mut b) in bf16.into_iter().zip(f32) {
        assert_eq!(a["algorithm"]["update_precision"], "bfloat16");
        assert_eq!(b["algorithm"]["update_precision"], "float32");
        // The study's settings but the buffer's size (each grid's total_steps: never full in either, so
        // the first 160,000 steps run alike).
        let in_study = study.iter().find(|s| s["state_repr"] == b["state_repr"] && s["action_repr"] == b["action_repr"] && s["seed"] == b["seed"]);
        let without_buffer = |j: &serde_json::Value| {
            let mut a = j["algorithm"].clone();
            a.as_object_mut().unwrap().remove("buffer_size");
            a
        };
        assert_eq!(in_study.map(without_buffer), Some(without_buffer(&b)), "the study's float32 settings");
        assert!(b["algorithm"]["buffer_size"].as_u64() >= b["total_steps"].as_u64(), "a buffer that fills would forget");
        for j in [&mut a, &mut b] {
            let o = j.as_object_mut().unwrap();
            for k in ["job_id", "sweep"] {
                o.remove(k);
            }
            o["algorithm"].as_object_mut().unwrap().remove("update_precision");
        }
        assert_eq!(a, b, "quick_float32.toml differs from quick.toml in more than its name and precision");
    }
}

/// `--time-budget`: at its end the running workers are stopped like on Ctrl-C (checkpoints kept,
/// nothing recorded as failed, nothing started after), lierl exits 3, and the same command
/// continues; bad durations and other backends are refused before anything runs.
#[test]
fn a_time_budget_stops_the_workers_at_its_end_and_the_same_command_continues() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "budget", TWO_BY_TWO);
    let results = dir.path().join("results");
    let start = std::time::Instant::now();
    // Run where no other sweep's finished jobs lie (the prior looks in ./experiments/results too, and
    // its start-up of a few seconds a job would not fit 3 s): no estimate, so the first job starts.
    let out = lierl()
        .arg("run")
        .arg(&grid)
        .args(["--workers", "1", "--time-budget", "3s"])
        .current_dir(dir.path())
        .env("FAKE_WORKER_MODE", "sleep")
        .env("FAKE_WORKER_ONCE_FILE", dir.path().join("once"))
        .output()
        .unwrap();
    let took = start.elapsed();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("time budget used up: the running workers were stopped"), "{err}");
    assert!(err.contains("run the same command again to continue"), "{err}");
    assert!(took >= Duration::from_secs(3) && took < Duration::from_secs(12), "the budget was 3 s, the run took {took:?}");
    let started: Vec<_> = lierl::status::job_dirs(&results).unwrap().into_iter().filter(|d| d.join("fake_attempts").exists()).collect();
    assert_eq!(started.len(), 1, "the sleeping job only, nothing after the deadline: {started:?}");
    assert!(!started[0].join("FAILED.json").exists(), "stopped by the budget, not failed");
    let status = lierl().arg("status").arg(&results).output().unwrap();
    assert!(String::from_utf8_lossy(&status.stdout).contains("1 interrupted"), "{}", String::from_utf8_lossy(&status.stdout));

    let again = lierl().arg("run").arg(&grid).args(["--time-budget", "10m"]).output().unwrap();
    assert!(again.status.success(), "{}", stderr(&again));
    assert_eq!(done_dirs(&results).len(), 4);

    for (budget, says) in [("0", "shorter than a second"), ("2x", "unknown unit \"x\""), ("h", "not a duration"), ("", "empty"), ("1h30", "30 has no unit")] {
        let out = lierl().arg("run").arg(&grid).args(["--time-budget", budget]).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{budget:?}");
        assert!(stderr(&out).contains(says), "{budget:?}: {}", stderr(&out));
    }
    let slurm = lierl().arg("run").arg(&grid).args(["--backend", "slurm", "--time-budget", "1h"]).output().unwrap();
    assert_eq!(slurm.status.code(), Some(2));
    assert!(stderr(&slurm).contains("--time-budget is for the local backend"), "{}", stderr(&slurm));
}

/// Under a time budget a job starts only if its estimate (the rate its task's finished jobs measured
/// on this CPU) fits what is left: jobs that cannot finish are left for later instead of being cut at
/// the end, and lierl says so and exits 3 at once, not after waiting out the budget.
#[test]
fn a_time_budget_starts_only_the_jobs_whose_estimate_fits() {
    let dir = tempfile::tempdir().unwrap();
    let body = TWO_BY_TWO.replace("action_reprs = [\"tangent\", \"rm\"]", "action_reprs = [\"tangent\"]").replace("seeds = 1", "seeds = 2");
    let grid = fake_grid(dir.path(), "fits", &body);
    let results = dir.path().join("results");
    // Seed 0's two jobs record 100 s each for their 128 steps (on this CPU, as the fake reads it).
    // (Run where no other sweep's finished jobs lie: the prior looks in ./experiments/results too.)
    let first = lierl().arg("run").arg(&grid).args(["--seeds", "0", "--time-budget", "1h"]).current_dir(dir.path()).env("FAKE_WORKER_WALL", "100").output().unwrap();
    assert!(first.status.success(), "{}", stderr(&first));
    // Nothing finished anywhere yet: no estimate, said so (not "-0 s of worker time"), and the jobs start.
    assert!(
        stderr(&first).contains("no estimate yet for the 2 job(s) left: no finished job of their kind to measure a rate from; under the time budget they start"),
        "{}",
        stderr(&first)
    );

    let start = std::time::Instant::now();
    let out = lierl().arg("run").arg(&grid).args(["--time-budget", "60s", "--workers", "2"]).output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(start.elapsed() < Duration::from_secs(30), "nothing fitted, so nothing was waited for: {err}");
    assert!(err.contains("estimate for the 2 job(s) left: 3.3 min of worker time, 100 s on 2 worker(s) (2 from this sweep's measured rates)") && err.contains("0 of them fit"), "{err}");
    assert!(err.contains("sweep fits: none of its 2 job(s) left is started (their estimates exceed what is left of the time budget)"), "{err}");
    assert!(!err.contains("running 2 job(s)"), "nothing is said to run: {err}");
    assert_eq!(done_dirs(&results).len(), 2, "no job started");
    assert!(!lierl::status::job_dirs(&results).unwrap().iter().any(|d| d.to_string_lossy().contains("seed-1") && d.join("fake_attempts").exists()));

    let out = lierl().arg("run").arg(&grid).args(["--time-budget", "1h"]).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("2 of them fit"), "{}", stderr(&out));
    assert_eq!(done_dirs(&results).len(), 4);
}

/// A queue's budget line for a later grid counts its jobs after the earlier grids' (they hold the
/// workers first), and a later grid's jobs that fit run where an earlier grid's do not.
#[test]
fn a_queue_under_a_time_budget_is_packed_in_its_order() {
    let dir = tempfile::tempdir().unwrap();
    let one = TWO_BY_TWO.replace(r#"state_reprs = ["tangent", "quat"]"#, r#"state_reprs = ["tangent"]"#).replace(r#"action_reprs = ["tangent", "rm"]"#, r#"action_reprs = ["tangent"]"#).replace("seeds = 1", "seeds = 3");
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let (first, second) = (fake_grid(&a, "first", &one), fake_grid(&b, "second", &one));
    // Seed 0 of each records its rate: the first grid's jobs take 40 s, the second's 1,000 s.
    for (grid, wall) in [(&first, "40"), (&second, "1000")] {
        let out = lierl().arg("run").arg(grid).args(["--seeds", "0"]).env("FAKE_WORKER_WALL", wall).output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    }
    // 100 s on one worker: the first grid's two jobs fit (40 + 40 s), then nothing of the second.
    let out = lierl().arg("run").arg(&second).arg(&first).args(["--workers", "1", "--time-budget", "100s"]).env("FAKE_WORKER_WALL", "40").output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("sweep second: none of its 2 job(s) left is started"), "{err}");
    assert!(err.contains("2 of them fit the"), "{err}");
    assert!(err.contains("sweep first: 2 finished, 0 failed"), "{err}");
    assert_eq!((done_dirs(&a.join("results")).len(), done_dirs(&b.join("results")).len()), (3, 1));

    // Both grids 40 s a job, 100 s on one worker: the first grid's two fit, the second's none after them.
    let (c, d) = (dir.path().join("c"), dir.path().join("d"));
    std::fs::create_dir_all(&c).unwrap();
    std::fs::create_dir_all(&d).unwrap();
    let (third, fourth) = (fake_grid(&c, "third", &one), fake_grid(&d, "fourth", &one));
    for grid in [&third, &fourth] {
        let out = lierl().arg("run").arg(grid).args(["--seeds", "0"]).env("FAKE_WORKER_WALL", "40").output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let out = lierl().arg("run").arg(&third).arg(&fourth).args(["--workers", "1", "--time-budget", "100s"]).env("FAKE_WORKER_WALL", "40").output().unwrap();
    let err = stderr(&out);
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("of them fit the")).collect();
    assert_eq!(lines.len(), 2, "{err}");
    assert!(lines[0].contains("; 2 of them fit") && lines[1].contains("; 0 of them fit"), "{err}");
}

/// A rate measured on another CPU model does not stand for this machine's once a job has run here:
/// `plan` estimates from this CPU's finished jobs, and says so where it has only other CPUs' rates.
#[test]
fn plan_prefers_the_rates_measured_on_this_cpu() {
    let Some(here) = lierl::backend::local::cpu_model() else {
        eprintln!("skipped: this machine's /proc/cpuinfo has no model name, so no job can be matched to it");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let body = TWO_BY_TWO.replace("seeds = 1", "seeds = 3");
    let grid = fake_grid(dir.path(), "cpus", &body);
    let run = |seeds: &str, wall: &str, cpu: &str| {
        let out = lierl().arg("run").arg(&grid).args(["--seeds", seeds]).env("FAKE_WORKER_WALL", wall).env("FAKE_WORKER_CPU_MODEL", cpu).output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    };
    // Run from the temporary folder: no committed sweep (experiments/results) makes a prior that
    // would take the place of another CPU's rate.
    let plan = || String::from_utf8_lossy(&lierl().current_dir(dir.path()).arg("plan").arg(&grid).args(["--workers", "1"]).output().unwrap().stdout).into_owned();
    run("0", "1280", "Another CPU Model @ 1.0GHz"); // 10 s per env step there
    let text = plan();
    assert!(text.contains("direct: 8 job(s) left, 2.8 h of worker time at the median measured rate of 4 finished job(s)"), "{text}");
    assert!(text.contains(&format!("measured on Another CPU Model @ 1.0GHz, not on this machine's {here}")), "{text}");
    run("1", "128", &here); // 1 s per env step here
    let text = plan();
    assert!(text.contains("direct: 4 job(s) left, 8.5 min of worker time at the median measured rate of 4 finished job(s); each job at its own kind's rate"), "{text}");
    assert!(!text.contains("measured on Another CPU"), "{text}");
}

/// Machines of one CPU model differ in speed (two AMD EPYC VMs of this project's: ~1.7×): a sweep's
/// rates measured before this machine booted give way, in `run --time-budget`, to a prior from other
/// sweeps' jobs that ran here since the boot, and once jobs finish here their rate alone counts.
#[test]
fn estimates_prefer_the_jobs_that_ran_on_this_machine_since_it_booted() {
    let dir = tempfile::tempdir().unwrap();
    let trained = TWO_BY_TWO.replace("[eval]", "[algorithm]\ntrain_freq = 64\n[env]\nepisode_steps = 2\n[eval]");
    let beside = |name: &str, body: &str| fake_grid_beside(dir.path(), name, body);
    let boot = "2020-01-01T00:00:00Z"; // this machine booted then (LIERL_BOOT_TIME), long before the runs
    let other = beside("other", &trained); // the fake's 2 s a job, run here: the prior
    assert!(lierl().arg("run").arg(&other).env("LIERL_BOOT_TIME", boot).output().unwrap().status.success());
    let mine = beside("mine", &trained.replace("seeds = 1", "seeds = 2"));
    let out = lierl().arg("run").arg(&mine).args(["--seeds", "0"]).env("FAKE_WORKER_WALL", "1280").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    // Seed 0's jobs ran before the boot (on another machine of this CPU model, say): 10 s per env step.
    for job in done_dirs(&dir.path().join("results/mine")) {
        let path = job.join("provenance.json");
        let mut record: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        record["started"] = "2001-01-01T00:00:00Z".into();
        std::fs::write(&path, record.to_string()).unwrap();
    }
    let plan = |grid: &std::path::Path| {
        let out = lierl().arg("plan").arg(grid).args(["--workers", "1"]).env("LIERL_BOOT_TIME", boot).output().unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let text = plan(&mine);
    // The plan says what `lierl run` will start the jobs by: the prior, over the rate it replaces.
    assert!(
        text.contains(
            "direct: 4 job(s) left, 8 s of worker time at the prior from other sweeps' jobs that ran on this machine since it booted (below), \
             in place of this sweep's median rate of 4 finished job(s), measured before this machine booted (on another machine of its CPU \
             model, perhaps): 85.3 min at that rate"
        ),
        "{text}"
    );
    assert!(text.contains("prior estimate: 8 s of worker time") && text.contains("(the reference jobs are those that ran on this machine since it booted)"), "{text}");
    // The prior (this machine's) is not checked against another machine's seconds.
    assert!(text.contains("prior check: none — the prior is from jobs that ran on this machine since it booted, and none of this sweep's 4 finished job(s) did"), "{text}");
    // Held to those rates, no job of seed 1 would fit 10 minutes; at the prior's, all four do.
    let out = lierl().arg("run").arg(&mine).args(["--time-budget", "10m"]).env("LIERL_BOOT_TIME", boot).env("FAKE_WORKER_WALL", "128").output().unwrap();
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("4 from other sweeps' (the prior); 4 of them over this sweep's own rates, measured before this machine booted"), "{err}");
    assert!(err.contains("; 4 of them fit the"), "{err}");
    assert_eq!(done_dirs(&dir.path().join("results/mine")).len(), 8);
    // Seed 1 ran here (1 s per env step): a third seed is held to its rate alone, not to all 8 jobs'.
    let mine = beside("mine", &trained.replace("seeds = 1", "seeds = 3"));
    let text = plan(&mine);
    assert!(text.contains("direct: 4 job(s) left, 8.5 min of worker time at the median measured rate of 4 finished job(s); each job at its own kind's rate"), "{text}");
    assert!(text.contains("prior check: for the 4 finished job(s) that ran on this machine since it booted, as the prior's (not the 4 that ran before)"), "{text}");
    // Without a boot time to go by (or on a machine booted after every run) all of this CPU's count.
    let out = lierl().arg("plan").arg(&mine).args(["--workers", "1"]).env("LIERL_BOOT_TIME", "2999-01-01T00:00:00Z").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(text.contains("direct: 4 job(s) left, 85.3 min of worker time at the median measured rate of 8 finished job(s) (measured before this machine booted"), "{text}");
}

/// `lierl plan` estimates the jobs left as `lierl run` starts them: a partial job at the env steps
/// it has left (its eval.csv's last evaluation; it resumes from a checkpoint at or near it), and
/// the same worker time in both.
#[test]
fn plan_and_run_estimate_a_partial_job_at_the_steps_it_has_left() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "partial", &TWO_BY_TWO.replace("seeds = 1", "seeds = 2"));
    let lierl_here = || {
        let mut cmd = lierl();
        cmd.current_dir(dir.path()); // no committed sweep's prior
        cmd
    };
    let out = lierl_here().arg("run").arg(&grid).args(["--seeds", "0"]).env("FAKE_WORKER_WALL", "128").output().unwrap(); // 1 s per env step
    assert!(out.status.success(), "{}", stderr(&out));
    // One job of seed 1 stopped after 96 of its 128 env steps.
    let plan = lierl_here().arg("plan").arg(&grid).arg("--json").output().unwrap();
    let value: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let new = value["jobs"].as_array().unwrap().iter().find(|j| j["state"] == "new").expect("a new job");
    let job_dir = std::path::PathBuf::from(new["dir"].as_str().unwrap());
    std::fs::create_dir_all(&job_dir).unwrap();
    std::fs::write(job_dir.join("job.json"), new["job"].to_string()).unwrap();
    std::fs::write(job_dir.join("eval.csv"), "env_steps,success_rate\n0,0.0\n96,0.5\n").unwrap();
    let text = String::from_utf8_lossy(&lierl_here().arg("plan").arg(&grid).args(["--workers", "1"]).output().unwrap().stdout).into_owned();
    assert!(text.contains("4 jobs, 4 done, 1 partial, 3 new") || text.contains("8 jobs, 4 done, 1 partial, 3 new"), "{text}");
    // 3 × 128 s + 32 s = 416 s, where the whole job would be 512 s.
    assert!(text.contains("direct: 4 job(s) left, 6.9 min of worker time at the median measured rate of 4 finished job(s)") && text.contains("(1 partly run)"), "{text}");
    let out = lierl_here().arg("run").arg(&grid).args(["--workers", "1", "--time-budget", "1h"]).env("FAKE_WORKER_WALL", "128").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("estimate for the 4 job(s) left: 6.9 min of worker time"), "{}", stderr(&out));
}

/// `lierl run --dry-run` (or `-n`) starts nothing and shows what `lierl plan` shows for the same
/// grid, seeds, workers and cores: the habit of make -n and rsync --dry-run, on lierl's own plan.
#[test]
fn run_dry_run_starts_nothing_and_shows_the_plan() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "dry", &TWO_BY_TWO.replace("seeds = 1", "seeds = 2"));
    let results = dir.path().join("results");
    let here = |args: &[&str]| {
        let out = lierl().current_dir(dir.path()).args(args).arg(&grid).args(["--seeds", "1", "--workers", "1"]).env("FAKE_WORKER_WALL", "128").output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
        out
    };
    let out = lierl().current_dir(dir.path()).arg("run").arg(&grid).args(["--seeds", "0"]).env("FAKE_WORKER_WALL", "128").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(done_dirs(&results).len(), 4);
    for flag in ["--dry-run", "-n"] {
        let dry = here(&["run", flag]);
        let plan = here(&["plan"]);
        assert_eq!(String::from_utf8_lossy(&dry.stdout), String::from_utf8_lossy(&plan.stdout), "{flag}");
        let text = String::from_utf8_lossy(&dry.stdout);
        assert!(text.contains("4 jobs, 0 done, 0 partial, 4 new") && text.contains("at the median measured rate of 4 finished job(s)"), "{text}");
        assert_eq!(done_dirs(&results).len(), 4, "{flag} ran a job");
        assert!(!stderr(&dry).contains("start "), "{flag} started a job: {}", stderr(&dry));
    }
}

/// A one-thread run that other work shared its core with took longer than the job costs: the
/// estimates count it at its CPU seconds, and say so; a run that had its core counts at its wall
/// seconds. The seeds `--seeds` leaves out measure rates too.
#[test]
fn plan_counts_a_run_that_shared_its_core_at_its_cpu_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "shared", &TWO_BY_TWO.replace("seeds = 1", "seeds = 3"));
    let run = |seeds: &str, wall: &str, cpu: &str| {
        let out = lierl().arg("run").arg(&grid).args(["--seeds", seeds]).env("FAKE_WORKER_WALL", wall).env("FAKE_WORKER_CPU_SECONDS", cpu).output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    };
    let plan = || String::from_utf8_lossy(&lierl().arg("plan").arg(&grid).args(["--workers", "1"]).output().unwrap().stdout).into_owned();
    run("0", "256", "128"); // half of its core: 1 s per env step alone, not 2
    let text = plan();
    assert!(
        text.contains("direct: 8 job(s) left, 17.1 min of worker time at the median measured rate of 4 finished job(s) (4 of them at their CPU seconds: other work shared their core)"),
        "{text}"
    );
    run("1", "1280", "1200"); // 94 % of its core: its wall seconds, 10 s per env step
    let text = plan();
    assert!(text.contains("direct: 4 job(s) left, 85.3 min of worker time at the median measured rate of 8 finished job(s) (4 of them at their CPU seconds"), "{text}");
    // `--seeds 2` runs seed 2 only, held to the rates its sweep's seeds 0 and 1 measured.
    let out = lierl().arg("plan").arg(&grid).args(["--seeds", "2", "--workers", "1"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("direct: 4 job(s) left, 85.3 min of worker time at the median measured rate of 8 finished job(s)"), "{}", String::from_utf8_lossy(&out.stdout));
    let out = lierl().arg("run").arg(&grid).args(["--seeds", "2", "--time-budget", "1h"]).env("FAKE_WORKER_WALL", "2").output().unwrap();
    assert!(stderr(&out).contains("from this sweep's measured rates, 4 of whose finished runs count at their CPU seconds: other work shared their core"), "{}", stderr(&out));
}

/// The estimates are asked again as each job is about to start: on a new machine (or a new sweep)
/// the first job to finish sets the rate the rest are held to.
#[test]
fn a_time_budget_learns_the_rate_from_the_jobs_that_finish_meanwhile() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "learns", TWO_BY_TWO);
    let results = dir.path().join("results");
    // Each job records 1,000 s: once the first has finished, no other fits the 60 s budget.
    let out = lierl().arg("run").arg(&grid).args(["--workers", "1", "--time-budget", "60s"]).env("FAKE_WORKER_WALL", "1000").output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("4 of them fit"), "before any job of the sweep finished, all fitted: {err}");
    assert!(err.contains("1 finished, 0 failed, 3 not started (their estimates exceed what is left of the time budget)"), "{err}");
    assert_eq!(done_dirs(&results).len(), 1);
}

/// A job is held to the rate of the finished jobs of its own kind (its action representation, …)
/// where there are some: cheap kinds still start when a costly kind no longer fits.
#[test]
fn a_time_budget_holds_each_job_to_its_own_kinds_rate() {
    let dir = tempfile::tempdir().unwrap();
    let tangent_only = TWO_BY_TWO.replace("action_reprs = [\"tangent\", \"rm\"]", "action_reprs = [\"tangent\"]").replace("seeds = 1", "seeds = 2");
    let grid = fake_grid(dir.path(), "kinds", &tangent_only);
    let run = |extra: &[&str], wall: &str| lierl().arg("run").arg(&grid).args(extra).env("FAKE_WORKER_WALL", wall).output().unwrap();
    assert!(run(&["--seeds", "0"], "10").status.success()); // tangent actions: 10 s a job
    fake_grid(dir.path(), "kinds", &TWO_BY_TWO.replace("seeds = 1", "seeds = 2")); // the same file, now with rm too
    assert!(run(&["--seeds", "0"], "1000").status.success()); // rm actions: 1,000 s a job
    let out = run(&["--time-budget", "5m"], "10");
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("2 of them fit"), "{err}");
    assert!(err.contains("2 finished, 0 failed, 2 not started"), "{err}");
    let results = dir.path().join("results");
    let done: Vec<String> = done_dirs(&results).iter().map(|d| d.strip_prefix(&results).unwrap().display().to_string()).collect();
    assert_eq!(done.iter().filter(|d| d.contains("/rm/")).count(), 2, "only seed 0 of rm: {done:?}");
    assert_eq!(done.len(), 6, "{done:?}");
}

/// `plan` of a large grid opens with its summary and lists the jobs it runs first (all with --jobs);
/// `status GRID` counts the grid's jobs that have not started.
#[test]
fn plan_summarises_first_and_status_of_a_grid_counts_what_has_not_started() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "large", &TWO_BY_TWO.replace(r#"state_reprs = ["tangent", "quat"]"#, "state_reprs = \"all\"").replace(r#"action_reprs = ["tangent", "rm"]"#, "action_reprs = \"all\""));
    let plan = |extra: &[&str]| String::from_utf8_lossy(&lierl().arg("plan").arg(&grid).args(extra).output().unwrap().stdout).into_owned();
    let text = plan(&[]);
    assert!(text.lines().next().unwrap().starts_with("sweep large: 42 jobs, 0 done, 0 partial, 42 new"), "{text}");
    let job_lines = text.lines().filter(|l| l.ends_with("  new")).count();
    assert_eq!(job_lines, 12, "{text}");
    assert!(text.contains("30 more job(s) not shown") && text.contains("--jobs` lists every job"), "{text}");
    assert_eq!(plan(&["--jobs"]).lines().filter(|l| l.ends_with("  new")).count(), 42);

    let out = lierl().arg("run").arg(&grid).args(["--seeds", "0"]).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let small = fake_grid(dir.path(), "large", &TWO_BY_TWO.replace(r#"state_reprs = ["tangent", "quat"]"#, "state_reprs = \"all\"").replace(r#"action_reprs = ["tangent", "rm"]"#, "action_reprs = \"all\"").replace("seeds = 1", "seeds = 2"));
    let status = lierl().arg("status").arg(&small).output().unwrap();
    let text = String::from_utf8_lossy(&status.stdout).into_owned();
    assert!(text.contains("42 done") && text.contains("42 of its 84 jobs not started yet"), "{text}");
}
