//! The faults and mistakes users make, against the real binary and the fake worker: damaged results
//! (one finished rule for `run`, `plan`, `status` and `report`), a sweep run into a folder of sweeps,
//! settings switched back and forth, closed output pipes, a missing interpreter, and flags and grid
//! values that are legal but almost surely not meant.

mod common;

use std::io::Read;
use std::path::Path;
use std::process::Stdio;

use common::*;


fn stdout(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn status_json(results: &Path) -> serde_json::Value {
    let out = lierl().arg("status").arg(results).arg("--json").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The state `lierl status --json` gives each job, keyed by its directory under the results.
fn states(results: &Path) -> std::collections::BTreeMap<String, (String, String)> {
    let value = status_json(results);
    let mut map = std::collections::BTreeMap::new();
    for sweep in value.as_array().unwrap() {
        for job in sweep["jobs"].as_array().unwrap() {
            let dir = Path::new(job["dir"].as_str().unwrap()).strip_prefix(results).unwrap().display().to_string();
            let problem = job["problem"].as_str().unwrap_or("").to_string();
            map.insert(dir, (job["state"].as_str().unwrap().to_string(), problem));
        }
    }
    map
}

/// The real binary as a std Command (to spawn it with pipes).
fn spawn_lierl() -> std::process::Command {
    let mut cmd = std::process::Command::new(assert_cmd::cargo::cargo_bin("lierl"));
    cmd.current_dir(repo());
    cmd
}

fn attempts(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("fake_attempts")).unwrap()
}

/// A truncated eval.csv, a NaN in it and a deleted job.json: `status` names each as damaged (none
/// goes missing), `report` reads none of them, and `run` redoes the first two and restores the third
/// from the grid without running it again.
#[test]
fn damaged_results_are_named_alike_by_every_command_and_nothing_finished_is_lost() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "faults", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let results = dir.path().join("results");
    let job = |key: &str| results.join("direct").join(key).join("seed-0");

    // 1. eval.csv cut after its first evaluation: DONE and summary.csv still claim the whole run.
    let eval = std::fs::read_to_string(job("tangent/tangent").join("eval.csv")).unwrap();
    let lines: Vec<&str> = eval.lines().collect();
    assert!(lines.len() >= 3, "a header and 2 evaluations: {eval}");
    std::fs::write(job("tangent/tangent").join("eval.csv"), lines[..2].join("\n") + "\n").unwrap();
    // 2. A success rate that is not a number.
    let eval = std::fs::read_to_string(job("quat/tangent").join("eval.csv")).unwrap();
    let header: Vec<&str> = eval.lines().next().unwrap().split(',').collect();
    let column = header.iter().position(|h| *h == "success_rate").unwrap();
    let mut rows: Vec<Vec<String>> = eval.lines().map(|l| l.split(',').map(str::to_string).collect()).collect();
    rows[1][column] = "nan".into();
    std::fs::write(job("quat/tangent").join("eval.csv"), rows.iter().map(|r| r.join(",")).collect::<Vec<_>>().join("\n") + "\n").unwrap();
    // 3. The job file deleted.
    let job_file = std::fs::read_to_string(job("tangent/rm").join("job.json")).unwrap();
    std::fs::remove_file(job("tangent/rm").join("job.json")).unwrap();

    let seen = states(&results);
    assert_eq!(seen.len(), 4, "every job directory is listed: {seen:?}");
    assert_eq!(seen["direct/quat/rm/seed-0"].0, "done");
    let damaged = |key: &str, words: &str| {
        let (state, problem) = &seen[&format!("direct/{key}/seed-0")];
        assert!(state == "damaged" && problem.contains(words), "{key}: {state} {problem}");
    };
    damaged("tangent/tangent", "truncated eval.csv");
    damaged("quat/tangent", "is not a finite number");
    damaged("tangent/rm", "job.json is missing");
    let text = stdout(&lierl().arg("status").arg(&results).output().unwrap());
    assert!(text.contains("1 done") && text.contains("3 damaged") && text.contains("damaged      direct/tangent/tangent/seed-0"), "{text}");
    let listed = stdout(&lierl().arg("status").arg(&results).arg("--finished").output().unwrap());
    let jobs: std::collections::BTreeSet<&str> = listed.lines().filter(|l| l.contains("seed-")).filter_map(|l| l.rsplit_once('/').map(|(dir, _)| dir)).collect();
    assert_eq!(jobs.len(), 1, "{listed}");

    let figures = dir.path().join("figures");
    let report = lierl().arg("report").arg(&results).arg("--out").arg(&figures).output().unwrap();
    assert!(report.status.success(), "{}", stderr(&report));
    assert!(stderr(&report).contains("read 1 finished job(s), skipped 3") && stderr(&report).contains("3 damaged"), "{}", stderr(&report));

    let plan = stdout(&lierl().arg("plan").arg(&grid).output().unwrap());
    assert!(plan.contains("2 done, 2 partial, 0 new"), "the restorable job counts as done: {plan}");

    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("restored") && stderr(&out).contains("tangent/rm/seed-0/job.json"), "{}", stderr(&out));
    assert_eq!((attempts(&job("tangent/tangent")), attempts(&job("quat/tangent"))), ("2".into(), "2".into()), "the damaged results ran again");
    assert_eq!(attempts(&job("tangent/rm")), "1", "the result whose job file was restored did not run again");
    assert_eq!(std::fs::read_to_string(job("tangent/rm").join("job.json")).unwrap(), job_file, "restored byte for byte");
    assert!(states(&results).values().all(|(s, _)| s == "done"));
}

/// A job file edited by hand (its id kept) is not counted as a finished result by `status` or
/// `report` either (`run` and `plan` refuse it: tests/cli.rs).
#[test]
fn an_edited_job_file_is_not_a_result_for_status_or_report() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "edited", TWO_BY_TWO);
    assert!(lierl().arg("run").arg(&grid).output().unwrap().status.success());
    let results = dir.path().join("results");
    let file = results.join("direct/quat/rm/seed-0/job.json");
    let mut job: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    job["algorithm"]["batch_size"] = serde_json::json!(512);
    std::fs::write(&file, serde_json::to_string_pretty(&job).unwrap()).unwrap();
    let (state, problem) = states(&results)["direct/quat/rm/seed-0"].clone();
    assert!(state == "damaged" && problem.contains("settings were changed after lierl wrote it"), "{state}: {problem}");
    let report = lierl().arg("report").arg(&results).arg("--out").arg(dir.path().join("f")).output().unwrap();
    assert!(stderr(&report).contains("read 3 finished job(s)"), "{}", stderr(&report));
}

/// `--results` pointing at a folder of sweeps is refused (its jobs would mix with theirs), and a
/// sweep inside another sweep's directory is kept apart from it by `status`.
#[test]
fn a_sweep_is_never_merged_with_the_sweeps_around_it() {
    let dir = tempfile::tempdir().unwrap();
    let a = fake_grid(dir.path(), "a", TWO_BY_TWO);
    let folder = dir.path().join("results");
    let out = lierl().arg("run").arg(&a).arg("--results").arg(folder.join("a")).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let b = fake_grid(dir.path(), "b", &TWO_BY_TWO.replace("seeds = 1", "seeds = [7]"));
    let out = lierl().arg("run").arg(&b).arg("--results").arg(&folder).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("is a folder of other sweeps' results (a)") && stderr(&out).contains("results/b"), "{}", stderr(&out));
    assert!(!folder.join("sweep.json").exists(), "nothing written");

    let out = lierl().arg("run").arg(&b).arg("--results").arg(folder.join("a/b")).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let value = status_json(&folder.join("a"));
    let counts: Vec<(String, u64)> = value.as_array().unwrap().iter().map(|s| (s["name"].as_str().unwrap().to_string(), s["done"].as_u64().unwrap())).collect();
    assert_eq!(counts, vec![("a".to_string(), 4), ("b".to_string(), 4)], "each sweep its own jobs");
    let report = lierl().arg("report").arg(folder.join("a")).arg("--out").arg(dir.path().join("f")).output().unwrap();
    assert!(report.status.success() && stderr(&report).contains("a: read 4 finished job(s)"), "{}", stderr(&report));
}

/// Switching a grid's settings back and forth with `--set-aside-changed` keeps every result and
/// runs each setting once: a finished result set aside earlier is moved back, not run again.
#[test]
fn switching_settings_back_and_forth_runs_each_once() {
    let dir = tempfile::tempdir().unwrap();
    let a = fake_grid(dir.path(), "switch", TWO_BY_TWO);
    let b_dir = dir.path().join("b");
    std::fs::create_dir_all(&b_dir).unwrap();
    let b = b_dir.join("switch.toml");
    std::fs::write(&b, std::fs::read_to_string(&a).unwrap().replace("every = 64", "every = 128")).unwrap();
    let results = dir.path().join("results");
    let seed = results.join("direct/quat/rm/seed-0");
    assert!(lierl().arg("run").arg(&a).output().unwrap().status.success());
    let id_a = std::fs::read_to_string(seed.join("DONE")).unwrap();
    for (grid, id_expected) in [(&b, None), (&a, Some(&id_a)), (&b, None), (&a, Some(&id_a))] {
        let out = lierl().arg("run").arg(grid).arg("--set-aside-changed").output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
        if let Some(id) = id_expected {
            assert!(stderr(&out).contains("back to"), "{}", stderr(&out));
            assert_eq!(&std::fs::read_to_string(seed.join("DONE")).unwrap(), id);
        }
        assert_eq!(attempts(&seed), "1", "each setting ran once");
    }
    assert_eq!(std::fs::read_dir(results.join("replaced")).unwrap().count(), 4, "B's 4 results are kept aside");
}

/// A closed stdout or stderr (`lierl run … | head`) neither panics lierl nor stops the sweep.
#[test]
fn a_closed_pipe_does_not_stop_a_sweep_or_panic() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "pipe", &TWO_BY_TWO.replace("seeds = 1", "seeds = 2"));
    let mut child = spawn_lierl().arg("run").arg(&grid).arg("--workers").arg("1").stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let mut first = [0u8; 8];
    let _ = child.stderr.as_mut().unwrap().read(&mut first);
    drop(child.stderr.take());
    drop(child.stdout.take());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    assert_eq!(done_dirs(&dir.path().join("results")).len(), 8);
    for args in [&["status", "--finished"][..], &["status"], &["status", "--json"]] {
        let mut child = spawn_lierl().args(args).arg(dir.path().join("results")).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success() && !stderr(&out).contains("panicked"), "{args:?}: {}", stderr(&out));
    }
}

/// A worker program that is not there is one clear error before anything starts, not a failure per job.
#[test]
fn a_missing_worker_program_is_refused_before_the_sweep_starts() {
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("real.toml");
    std::fs::write(&grid, format!("name = \"real\"\nresults = \"{}\"\n{TWO_BY_TWO}", dir.path().join("results").display())).unwrap();
    let out = lierl().arg("run").arg(&grid).arg("--python").arg("/nonexistent/python3").output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("/nonexistent/python3 does not exist") && stderr(&out).contains("make setup"), "{}", stderr(&out));
    assert!(!dir.path().join("results").exists(), "nothing written");
    let empty = fake_grid(dir.path(), "empty", TWO_BY_TWO);
    let text = std::fs::read_to_string(&empty).unwrap();
    std::fs::write(&empty, text.replace("command = [\"python3\"", "command = [\"\"")).unwrap();
    let out = lierl().arg("run").arg(&empty).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("program is empty"), "{}", stderr(&out));
}

/// Mistakes that are legal input: each is named, with the fix.
#[test]
fn likely_mistakes_get_a_message_that_names_them() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "mistakes", TWO_BY_TWO);
    let file = dir.path().join("a_file");
    std::fs::write(&file, "x").unwrap();
    let out = lierl().arg("run").arg(&grid).arg("--results").arg(&file).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("is a file, not a directory"), "{}", stderr(&out));

    let out = lierl().arg("run").arg(&grid).arg(&grid).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("is given twice"), "{}", stderr(&out));

    let out = lierl().arg("run").arg(&grid).arg("--seeds=-1").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("seeds are whole numbers from 0"), "{}", stderr(&out));

    // total_steps below one training call: a warning (an evaluation-only run may be meant).
    let out = lierl().arg("run").arg(&grid).arg("--cores-per-worker").arg("4096").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("ends before the first training call") && stderr(&out).contains("never trained"), "{}", stderr(&out));
    assert!(stderr(&out).contains("--cores-per-worker 4096 is more than the"), "{}", stderr(&out));

    let huge = fake_grid(dir.path(), "huge", &TWO_BY_TWO.replace("total_steps = 128", "total_steps = 1000000000000"));
    let out = lierl().arg("plan").arg(&huge).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("lower total_steps or set algorithm.buffer_size"), "{}", stderr(&out));

    let out = lierl().arg("report").arg(dir.path().join("results")).arg("--compare").arg(dir.path().join("results")).arg("/nonexistent/sweep").arg("--out").arg(dir.path().join("f")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("/nonexistent/sweep is not a sweep's results directory (it does not exist)"), "{}", stderr(&out));

    let out = lierl().arg("report").arg(dir.path().join("results")).arg("--out").arg(&file).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("it is a file; give a directory for the figures"), "{}", stderr(&out));

    let out = lierl().arg("cancel").arg("/nonexistent/results").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("/nonexistent/results is not a results directory"), "{}", stderr(&out));

    // An upper-case extension is still a grid file.
    let upper = dir.path().join("MISTAKES.TOML");
    std::fs::copy(&grid, &upper).unwrap();
    let out = lierl().arg("status").arg(&upper).output().unwrap();
    assert!(out.status.success() && stdout(&out).contains("sweep mistakes"), "{}", stderr(&out));
}

/// What a terminal's Ctrl-C does: SIGINT to the whole foreground process group, lierl and (before the
/// workers had a group of their own) every worker with it, which then died of it without checkpointing.
/// Now only lierl hears it, and asks each worker to checkpoint.
#[test]
fn a_terminal_ctrl_c_to_the_process_group_keeps_the_workers_checkpoints() {
    use std::os::unix::process::CommandExt;
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "terminal", &TWO_BY_TWO.replace(r#"action_reprs = ["tangent", "rm"]"#, r#"action_reprs = ["tangent"]"#));
    let results = dir.path().join("results");
    let run = spawn_lierl()
        .arg("run")
        .arg(&grid)
        .args(["--workers", "2"])
        .env("FAKE_WORKER_MODE", "slow_checkpoint")
        .env("FAKE_WORKER_CHECKPOINT_SECONDS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .process_group(0) // lierl leads a group, as a shell's foreground job does
        .spawn()
        .unwrap();
    let waiting = (0..200).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(50));
        lierl::status::job_dirs(&results).unwrap_or_default().iter().filter(|d| d.join("fake_waiting").exists()).count() == 2
    });
    assert!(waiting, "the workers did not start");
    unsafe { libc::kill(-(run.id() as i32), libc::SIGINT) };
    let out = run.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    let checkpointed = lierl::status::job_dirs(&results).unwrap().iter().filter(|d| d.join("fake_checkpoint").exists()).count();
    assert_eq!(checkpointed, 2, "a worker died of the terminal's SIGINT: {}", stderr(&out));
}

/// A worker killed after it wrote DONE: the retry would truncate the result; and a worker that writes
/// DONE beside a truncated eval.csv: `run` must not call that finished while `status` calls it damaged.
#[test]
fn a_finished_job_is_never_run_again_and_run_applies_the_one_finished_rule() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "after_done", TWO_BY_TWO);
    let results = dir.path().join("results");
    let out = lierl().arg("run").arg(&grid).args(["--retries", "2"]).env("FAKE_WORKER_MODE", "done_then_crash").output().unwrap();
    assert!(out.status.success(), "a result that was finished is not a failure: {}", stderr(&out));
    for dir in done_dirs(&results) {
        assert_eq!(attempts(&dir), "1", "{} ran again", dir.display());
        assert!(dir.join("provenance.json").exists());
    }
    assert!(states(&results).values().all(|(state, _)| state == "done"), "{:?}", states(&results));

    std::fs::create_dir(dir.path().join("b")).unwrap();
    let grid = fake_grid(&dir.path().join("b"), "truncated", TWO_BY_TWO);
    let hung = dir.path().join("c");
    std::fs::create_dir(&hung).unwrap();
    let hung_grid = fake_grid(&hung, "hung", TWO_BY_TWO);
    // A worker that hangs past its DONE until --timeout ends it: finished, not FAILED.
    let out = lierl().arg("run").arg(&hung_grid).args(["--timeout", "3"]).env("FAKE_WORKER_MODE", "done_then_hang").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(states(&hung.join("results")).values().all(|(state, _)| state == "done"), "{:?}", states(&hung.join("results")));
    assert!(done_dirs(&hung.join("results")).iter().all(|d| !d.join("FAILED.json").exists()));
    let results = dir.path().join("b/results");
    let out = lierl().arg("run").arg(&grid).env("FAKE_WORKER_MODE", "drop_last_row").output().unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(stderr(&out).contains("exit code 0 but its result is damaged"), "{}", stderr(&out));
    assert!(states(&results).values().all(|(state, _)| state == "damaged"), "{:?}", states(&results));
}

/// A worker that leaves a background process holding its pipes: lierl neither waits for it nor lets
/// it outlive the job.
#[test]
fn a_workers_leftover_child_neither_stalls_lierl_nor_outlives_the_job() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "leftover", TWO_BY_TWO);
    let results = dir.path().join("results");
    let start = std::time::Instant::now();
    let out = lierl().arg("run").arg(&grid).args(["--timeout", "60"]).env("FAKE_WORKER_MODE", "leave_child").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(start.elapsed() < std::time::Duration::from_secs(30), "lierl waited for the leftover: {:?}", start.elapsed());
    let dirs = done_dirs(&results);
    assert_eq!(dirs.len(), 4);
    for dir in dirs {
        let pid: i32 = std::fs::read_to_string(dir.join("fake_child")).unwrap().trim().parse().unwrap();
        let gone = (0..100).any(|_| {
            std::thread::sleep(std::time::Duration::from_millis(20));
            // A zombie is gone too: it waits only for its parent (here the init process) to reap it.
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            stat.is_empty() || stat.split(") ").nth(1).is_some_and(|rest| rest.starts_with('Z'))
        });
        assert!(gone, "the worker's leftover {pid} outlived its job");
    }
}

/// A copied job directory (`cp -r seed-0 seed-0.bak`) is no second seed: status names it, report and
/// `status --finished` leave it out. One odd metrics file (a word where a number belongs, "64.0" for a
/// step count) is that job damaged, not a report that fails.
#[test]
fn a_copied_job_or_an_odd_metrics_file_is_left_out_and_named() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "copies", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let results = dir.path().join("results");
    let job = |key: &str| results.join("direct").join(key).join("seed-0");
    let copy = results.join("direct/tangent/tangent/seed-0.bak");
    let status = std::process::Command::new("cp").arg("-r").arg(job("tangent/tangent")).arg(&copy).status().unwrap();
    assert!(status.success());
    let edit = |path: std::path::PathBuf, column: &str, value: &str| {
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines: Vec<Vec<String>> = text.lines().map(|l| l.split(',').map(str::to_string).collect()).collect();
        let i = lines[0].iter().position(|h| h == column).unwrap();
        lines[1][i] = value.to_string();
        std::fs::write(&path, lines.iter().map(|l| l.join(",")).collect::<Vec<_>>().join("\n") + "\n").unwrap();
    };
    edit(job("tangent/rm").join("summary.csv"), "rollout_seconds", "abc");
    edit(job("quat/tangent").join("eval.csv"), "env_steps", "64.0");

    let states = states(&results);
    assert_eq!(states.len(), 5, "{states:?}");
    let (state, problem) = &states["direct/tangent/tangent/seed-0.bak"];
    assert_eq!(state, "damaged");
    assert!(problem.contains("a copy of job") && problem.contains("direct/tangent/tangent/seed-0"), "{problem}");
    assert!(states["direct/tangent/rm/seed-0"].1.contains("rollout_seconds = \"abc\" is not a number"), "{states:?}");
    assert!(states["direct/quat/tangent/seed-0"].1.contains("env_steps = \"64.0\" is not a whole number"), "{states:?}");
    assert_eq!(states.values().filter(|(s, _)| s == "done").count(), 2);

    let finished = lierl().arg("status").arg(&results).arg("--finished").output().unwrap();
    assert!(!stdout(&finished).contains("seed-0.bak"), "{}", stdout(&finished));
    let out_dir = dir.path().join("report");
    let report = lierl().arg("report").arg(&results).arg("--out").arg(&out_dir).output().unwrap();
    assert!(report.status.success(), "one odd file stopped the report: {}", stderr(&report));
    assert!(stderr(&report).contains("seed-0.bak") || stdout(&report).contains("seed-0.bak"), "the copy is not named");
    let jobs = std::fs::read_to_string(out_dir.join("copies/jobs.csv")).unwrap();
    assert_eq!(jobs.lines().count(), 1 + 2, "{jobs}");
}

/// Inputs that once panicked (exit 101): a time budget past any clock, names that are not UTF-8.
#[test]
fn no_input_panics() {
    use std::os::unix::ffi::OsStrExt;
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "panics", TWO_BY_TWO);
    for budget in ["99999999999999999999", "9999999999999999999", "400d"] {
        let out = lierl().arg("run").arg(&grid).args(["--time-budget", budget]).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "--time-budget {budget}: {}", stderr(&out));
    }
    let out = lierl().arg("run").arg(&grid).args(["--timeout", "18446744073709551615"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let odd = dir.path().join(std::ffi::OsStr::from_bytes(b"bad\xff.toml"));
    std::fs::copy(&grid, &odd).unwrap();
    for args in [vec!["run"], vec!["plan", "--json"]] {
        let out = lierl().args(&args).arg(&odd).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains("is not UTF-8 text"), "{}", stderr(&out));
    }
    let results = dir.path().join(std::ffi::OsStr::from_bytes(b"res\xff"));
    std::fs::create_dir(&results).unwrap();
    for command in ["status", "report"] {
        let out = lierl().arg(command).arg(&results).arg("--json").output().unwrap();
        assert_ne!(out.status.code(), Some(101), "{command}: {}", stderr(&out));
    }
    let out = lierl().arg("status").arg(&results).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
}

/// `status` and `report` while another process makes and removes job folders (as `--set-aside-changed`
/// does beside a `status`): every call answers.
#[test]
fn status_and_report_answer_while_job_folders_come_and_go() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "churn", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let results = dir.path().join("results");
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let churn = {
        let (stop, results) = (stop.clone(), results.clone());
        std::thread::spawn(move || {
            let mut k = 0u64;
            while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                let deep = results.join(format!("direct/tangent/x{k}/a/b/c"));
                std::fs::create_dir_all(&deep).unwrap();
                std::fs::write(deep.join("job.json"), "{}").unwrap();
                std::fs::remove_dir_all(results.join(format!("direct/tangent/x{k}"))).unwrap();
                k += 1;
            }
        })
    };
    for _ in 0..40 {
        let out = lierl().arg("status").arg(&results).output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    }
    for _ in 0..5 {
        let out = lierl().arg("report").arg(&results).arg("--out").arg(dir.path().join("figures")).output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    }
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    churn.join().unwrap();
}

/// Grid `beta` run into grid `alpha`'s results directory, or into its task folder, is refused before
/// anything is written (it would read alpha's jobs as its own); `run --dry-run` refuses it alike.
#[test]
fn a_sweep_is_refused_another_sweeps_results_directory() {
    let dir = tempfile::tempdir().unwrap();
    let alpha = fake_grid(dir.path(), "alpha", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&alpha).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let results = dir.path().join("results");
    let record = std::fs::read_to_string(results.join("sweep.json")).unwrap();
    let beta = fake_grid(dir.path(), "beta", &TWO_BY_TWO.replace("seeds = 1", "seeds = [5]"));
    for dry in [true, false] {
        let mut cmd = lierl();
        cmd.arg("run").arg(&beta);
        if dry {
            cmd.arg("-n");
        }
        let out = cmd.output().unwrap();
        assert_eq!(out.status.code(), Some(2), "dry {dry}: {}", stderr(&out));
        assert!(stderr(&out).contains("holds the results of sweep \"alpha\""), "{}", stderr(&out));
        let out = lierl().arg("run").arg(&beta).args(if dry { vec!["-n"] } else { vec![] }).arg("--results").arg(results.join("direct")).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "dry {dry}: {}", stderr(&out));
        assert!(stderr(&out).contains("is inside the results directory of sweep \"alpha\""), "{}", stderr(&out));
    }
    assert_eq!(std::fs::read_to_string(results.join("sweep.json")).unwrap(), record, "alpha's record unchanged");
    assert!(!results.join("direct/sweep.json").exists());
    assert_eq!(done_dirs(&results).len(), 4);
}

/// Exit codes say what kind of failure ended a command: bad input 2, the environment 4 (here a file
/// system that refuses writes: /sys, even to root; and a cluster command that is not on PATH).
#[test]
fn exit_codes_tell_bad_input_from_a_failing_environment() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "codes", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let results = dir.path().join("results");
    let out = lierl().arg("report").arg(&results).arg("--out").arg("/sys/lierl-exit-code-test").output().unwrap();
    assert_eq!(out.status.code(), Some(4), "{}", stderr(&out));
    let out = lierl().arg("run").arg(dir.path().join("missing.toml")).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    std::fs::create_dir(dir.path().join("b")).unwrap();
    let grid_b = fake_grid(&dir.path().join("b"), "codes_b", TWO_BY_TWO);
    let empty_path = dir.path().join("empty_path");
    std::fs::create_dir(&empty_path).unwrap();
    std::os::unix::fs::symlink(which("python3"), empty_path.join("python3")).unwrap();
    let out = lierl().arg("run").arg(&grid_b).args(["--backend", "slurm"]).env("PATH", &empty_path).output().unwrap();
    assert_eq!(out.status.code(), Some(4), "{}", stderr(&out));
    assert!(stderr(&out).contains("was not found"), "{}", stderr(&out));
}

fn which(program: &str) -> std::path::PathBuf {
    std::env::var_os("PATH")
        .and_then(|paths| std::env::split_paths(&paths).map(|p| p.join(program)).find(|p| p.is_file()))
        .unwrap_or_else(|| panic!("{program} is not on PATH"))
}

/// What a SIGKILLed lierl leaves mid-write (a `.provenance.json.PID.….tmp` of a dead process) is
/// removed by the next run, so `git add -f` of a finished job never commits it; a partial job's job
/// file says the grid's current sweep name and checkpoint interval (neither changes the job).
#[test]
fn a_rerun_tidies_stale_temporaries_and_updates_what_does_not_change_a_job() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "tidy", TWO_BY_TWO);
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let results = dir.path().join("results");
    let job = results.join("direct/tangent/rm/seed-0");
    let mut gone = std::process::Command::new("true").spawn().unwrap();
    let dead = gone.id();
    gone.wait().unwrap();
    let stale = job.join(format!(".provenance.json.{dead}.0.123.0.tmp"));
    let mine = job.join(format!(".provenance.json.{}.0.123.0.tmp", std::process::id())); // a live writer's
    std::fs::write(&stale, "{").unwrap();
    std::fs::write(&mine, "{").unwrap();
    // A partial job (its DONE gone) of a grid whose checkpoint interval changed since.
    let partial = results.join("direct/quat/rm/seed-0");
    std::fs::remove_file(partial.join("DONE")).unwrap();
    let changed = std::fs::read_to_string(&grid).unwrap().replace("[[tasks]]", "[checkpoint]\nevery = 64\n[[tasks]]");
    std::fs::write(&grid, changed).unwrap();
    let out = lierl().arg("run").arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(!stale.exists(), "the dead writer's temporary is still there");
    assert!(mine.exists(), "a live writer's temporary was removed");
    let job_file: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(partial.join("job.json")).unwrap()).unwrap();
    assert_eq!(job_file["checkpoint"]["every"], 64, "{job_file}");
    assert_eq!(attempts(&partial), "2");
    assert_eq!(attempts(&job), "1");
}

/// A refused directory with other settings names the settings that changed, with old and new values.
#[test]
fn a_refused_changed_grid_names_the_settings_that_changed() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "changed", TWO_BY_TWO);
    assert!(lierl().arg("run").arg(&grid).output().unwrap().status.success());
    let text = std::fs::read_to_string(&grid).unwrap().replace("every = 64", "every = 128").replace("[[tasks]]", "[algorithm]\nlearning_rate = 0.0005\n[[tasks]]");
    std::fs::write(&grid, text).unwrap();
    for command in ["run", "plan"] {
        let out = lierl().arg(command).arg(&grid).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
        assert!(stderr(&out).contains("changed: algorithm.learning_rate 0.001 → 0.0005, eval.every 64 → 128"), "{}", stderr(&out));
    }
}
