//! The command line against a fake worker: grid errors, crash handling, retries, resume, pinning.

mod common;

use common::*;

const TWO_BY_TWO: &str = r#"
state_reprs = ["tangent", "quat"]
action_reprs = ["tangent", "rm"]
seeds = 1
[eval]
every = 64
episodes = 8
[[tasks]]
name = "direct"
total_steps = 128
"#;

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
    assert!(stderr(&out).contains("every_steps"), "{}", stderr(&out));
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
}

#[test]
fn workers_are_pinned_to_their_own_cores_with_thread_variables() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "pin", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).args(["--cores-per-worker", "1", "--workers", "1"]).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let cores = lierl::scheduler::available_cores();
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
