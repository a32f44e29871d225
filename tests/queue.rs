//! A queue of grids against a fake worker: `lierl run A B` checks every grid before it starts, runs
//! them in order as one stream, goes on after a failure (or stops: --fail-fast, Ctrl-C); `--seeds`,
//! `plan` of a queue and `run -n`.

mod common;

use common::*;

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
