//! The command line against a fake worker: grid errors, crash handling, retries, resume, pinning,
//! damaged results, provenance, worker output, the schema. By subject beside it: signals.rs (stopping
//! and resuming), estimates.rs (plan's estimates and the time budget), queue.rs (a queue of grids).

mod common;

use std::path::Path;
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

#[test]
fn the_demos_float32_twin_is_the_demo_in_float32_with_more_smaller_minibatches() {
    // `make run` runs experiments/quick_float32.toml on CPUs without bfloat16 units: it must be
    // quick.toml's jobs (pairs, seed, steps, every setting) in float32 with minibatches of 512 and 80
    // gradient steps per training call (a quarter of the update work), and otherwise the study's settings
    // (the paper's). Planned into empty results folders: a checkout's own earlier demo results (another
    // version's settings) must not decide this.
    let empty = tempfile::tempdir().unwrap();
    let jobs = |grid: &str| -> Vec<serde_json::Value> {
        let results = empty.path().join(Path::new(grid).file_stem().unwrap());
        let out = lierl().args(["plan", grid, "--json", "--results"]).arg(&results).output().unwrap();
        assert!(out.status.success(), "{grid}: {}", stderr(&out));
        let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        value["jobs"].as_array().unwrap().iter().map(|j| j["job"].clone()).collect()
    };
    let (bf16, f32) = (jobs("experiments/quick.toml"), jobs("experiments/quick_float32.toml"));
    assert_eq!(bf16.len(), 4);
    assert_eq!(bf16.len(), f32.len());
    let study = jobs("experiments/study_direct.toml");
    // The settings the demo changes, and what it keeps of them.
    let without = |j: &serde_json::Value, keys: &[&str]| {
        let mut a = j["algorithm"].clone();
        for k in keys {
            a.as_object_mut().unwrap().remove(*k);
        }
        a
    };
    for (mut a, mut b) in bf16.into_iter().zip(f32) {
        assert_eq!(a["algorithm"]["update_precision"], "bfloat16");
        assert_eq!(b["algorithm"]["update_precision"], "float32");
        assert_eq!((a["algorithm"]["batch_size"].as_u64(), b["algorithm"]["batch_size"].as_u64()), (Some(4096), Some(512)));
        assert_eq!((a["algorithm"]["gradient_steps"].as_u64(), b["algorithm"]["gradient_steps"].as_u64()), (Some(40), Some(80)));
        // The study's settings but the buffer's size (each grid's total_steps: never full in either, so
        // the first 160,000 steps run alike), the minibatch and the gradient steps.
        let in_study = study.iter().find(|s| s["state_repr"] == b["state_repr"] && s["action_repr"] == b["action_repr"] && s["seed"] == b["seed"]);
        assert_eq!(in_study.map(|s| without(s, &["buffer_size", "batch_size", "gradient_steps"])), Some(without(&b, &["buffer_size", "batch_size", "gradient_steps"])), "the study's float32 settings");
        assert!(b["algorithm"]["buffer_size"].as_u64() >= b["total_steps"].as_u64(), "a buffer that fills would forget");
        for j in [&mut a, &mut b] {
            let o = j.as_object_mut().unwrap();
            for k in ["job_id", "sweep"] {
                o.remove(k);
            }
            for k in ["update_precision", "batch_size", "gradient_steps"] {
                o["algorithm"].as_object_mut().unwrap().remove(k);
            }
        }
        assert_eq!(a, b, "quick_float32.toml differs from quick.toml in more than its name, precision, minibatch and gradient steps");
    }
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
