//! The real path end to end: `lierl run experiments/smoke.toml` launches the real Python worker
//! (SB3 DDPG+HER on task A with the Rust orientation wheel), a second run re-runs nothing, and
//! `lierl report` draws the heatmaps with polars and plotters. Needs `make setup` (the .venv).

mod common;

use std::time::SystemTime;

use common::*;

fn venv_python() -> std::path::PathBuf {
    let python = repo().join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run `make setup` (or `make test`, which does it) before cargo test",
        python.display()
    );
    python
}

fn mtime(path: &std::path::Path) -> SystemTime {
    std::fs::metadata(path).unwrap().modified().unwrap()
}

#[test]
fn smoke_sweep_runs_resumes_and_reports() {
    let python = venv_python();
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("results");
    let run = || {
        lierl()
            .args(["run", "experiments/smoke.toml", "--results"])
            .arg(&results)
            .arg("--python")
            .arg(&python)
            .output()
            .unwrap()
    };

    let first = run();
    assert!(first.status.success(), "first run failed:\n{}", stderr(&first));
    let done = done_dirs(&results);
    assert_eq!(done.len(), 4, "2 states × 2 actions × 1 seed:\n{}", stderr(&first));
    for job in &done {
        let evals = std::fs::read_to_string(job.join("eval.csv")).unwrap();
        // smoke.toml: 3200 steps, an evaluation before training and every 1600 after that step's
        // training call (40 gradient updates each): 3 rows and a header.
        assert_eq!(evals.lines().count(), 4, "{}: {evals}", job.display());
        let header: Vec<&str> = evals.lines().next().unwrap().split(',').collect();
        let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let rows: Vec<(String, String)> = evals
            .lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[column("env_steps")].to_string(), f[column("updates")].to_string())
            })
            .collect();
        let expected: Vec<(String, String)> = [("0", "0"), ("1600", "40"), ("3200", "80")].iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
        assert_eq!(rows, expected, "{}: {evals}", job.display());
        let result: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(job.join("result.json")).unwrap()).unwrap();
        assert_eq!(result["total_steps"], 3200);
        assert!(result["train_seconds"].as_f64().unwrap() > 0.0);
        assert!(result["rollout_seconds"].as_f64().unwrap() > 0.0);
        let rate = result["final_success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate));
        // Pinned: torch's thread count is the size of the worker's core set.
        let cores = result["machine"]["cpu_affinity"].as_array().unwrap().len() as u64;
        assert_eq!(result["torch_threads"].as_u64().unwrap(), cores);
        // The share of its cores the run had: positive, and no more than all of them.
        let share = lierl::store::cpu_share(&result).expect("the worker records its CPU seconds");
        assert!(share > 0.0 && share <= 1.05, "cpu share {share}: {result}");
    }
    let marker = done[0].join("DONE");
    let before = mtime(&marker);
    let log_before = std::fs::read_to_string(done[0].join("stdout.log")).unwrap();

    let second = run();
    assert!(second.status.success(), "{}", stderr(&second));
    let err = stderr(&second);
    assert!(err.contains("4 done, 0 partial, 0 new") && err.contains("nothing to run"), "{err}");
    assert_eq!(mtime(&marker), before, "a finished job is not touched");
    assert_eq!(std::fs::read_to_string(done[0].join("stdout.log")).unwrap(), log_before, "no worker ran");

    let figures = dir.path().join("figures");
    let report = lierl().arg("report").arg(&results).arg("--out").arg(&figures).output().unwrap();
    assert!(report.status.success(), "{}", stderr(&report));
    for metric in ["avg_success_rate", "final_success_rate", "final_mean_reward"] {
        let png = std::fs::read(figures.join(format!("smoke/heatmap_direct_{metric}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert!(png.len() > 10_000, "a drawn heatmap, not an empty image");
    }
    let cells = std::fs::read_to_string(figures.join("smoke/cells.csv")).unwrap();
    assert_eq!(cells.lines().count(), 5, "{cells}");
    let jobs = std::fs::read_to_string(figures.join("smoke/jobs.csv")).unwrap();
    let header: Vec<&str> = jobs.lines().next().unwrap().split(',').collect();
    let at = header.iter().position(|h| *h == "cpu_share").expect("jobs.csv has a cpu_share column");
    for line in jobs.lines().skip(1) {
        let share: f64 = line.split(',').nth(at).unwrap().parse().unwrap_or_else(|_| panic!("a share in {line}"));
        assert!(share > 0.0 && share <= 1.05, "{line}");
    }
}

/// `lierl run` from a directory outside the checkout, with no --python, $LIERL_PYTHON or virtualenv:
/// the binary finds its checkout's .venv (where `make setup` installed the worker) and the job runs.
#[test]
fn a_sweep_runs_from_any_directory_with_the_checkouts_worker() {
    venv_python();
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("elsewhere.toml");
    let smoke = std::fs::read_to_string(repo().join("experiments/smoke.toml")).unwrap();
    let one = smoke
        .replace("name = \"smoke\"", "name = \"elsewhere\"\nresults = \"res\"")
        .replace("[\"tangent\", \"quat\"]", "[\"tangent\"]");
    std::fs::write(&grid, one).unwrap();
    let out = lierl()
        .current_dir(dir.path())
        .arg("run")
        .arg(&grid)
        .env_remove("LIERL_PYTHON")
        .env_remove("VIRTUAL_ENV")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(done_dirs(&dir.path().join("res")).len(), 1, "{}", stderr(&out));
}

/// A terminal's Ctrl-C (SIGINT to lierl's whole process group) during a real task-A run: the worker
/// checkpoints at the end of the training interval it is in and the same command resumes there,
/// ending with the evaluations of an uninterrupted run. (Before workers had their own process group,
/// the worker died of the SIGINT and the run started again from its last periodic checkpoint.)
#[test]
fn a_terminal_ctrl_c_during_a_real_run_resumes_from_the_step_it_stopped_at() {
    use std::os::unix::process::CommandExt;
    let python = venv_python();
    let dir = tempfile::tempdir().unwrap();
    // One job of 32 training intervals (1,600 env steps each), no periodic checkpoint (one past its end).
    let grid = dir.path().join("ctrl_c.toml");
    std::fs::write(
        &grid,
        "name = \"ctrl_c\"\nstate_reprs = [\"quat\"]\naction_reprs = [\"tangent\"]\nseeds = 1\n[algorithm]\nbatch_size = 256\n\
         net_arch = [64, 64]\n[eval]\nevery = 1600\nepisodes = 16\n[checkpoint]\nevery = 1000000\n[[tasks]]\nname = \"direct\"\ntotal_steps = 51200\n",
    )
    .unwrap();
    let run = |results: &std::path::Path| {
        std::process::Command::new(assert_cmd::cargo::cargo_bin("lierl"))
            .current_dir(repo())
            .arg("run")
            .arg(&grid)
            .arg("--results")
            .arg(results)
            .arg("--python")
            .arg(&python)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .process_group(0)
            .spawn()
            .unwrap()
    };
    let evals = |results: &std::path::Path| {
        let text = std::fs::read_to_string(results.join("direct/quat/tangent/seed-0/eval.csv")).unwrap_or_default();
        let header: Vec<String> = text.lines().next().unwrap_or("").split(',').map(str::to_string).collect();
        let keep: Vec<usize> = ["env_steps", "updates", "success_rate", "mean_reward", "mean_final_angle"]
            .iter()
            .filter_map(|c| header.iter().position(|h| h == c))
            .collect();
        text.lines().skip(1).map(|l| keep.iter().map(|&i| l.split(',').nth(i).unwrap().to_string()).collect::<Vec<_>>()).collect::<Vec<_>>()
    };
    let reference = dir.path().join("reference");
    let out = run(&reference).wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let results = dir.path().join("results");
    let first = run(&results);
    let started = std::time::Instant::now();
    while evals(&results).len() < 4 {
        assert!(started.elapsed() < std::time::Duration::from_secs(300), "no evaluations");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let seen = evals(&results).len();
    unsafe { libc::kill(-(first.id() as i32), libc::SIGINT) };
    let out = first.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", String::from_utf8_lossy(&out.stderr));
    let job = results.join("direct/quat/tangent/seed-0");
    let steps: Vec<u64> = std::fs::read_dir(job.join("checkpoint"))
        .map(|d| d.flatten().filter_map(|e| e.file_name().to_str()?.strip_prefix("step-")?.parse().ok()).collect())
        .unwrap_or_default();
    assert_eq!(steps.len(), 1, "the worker died of the SIGINT without a checkpoint");
    let at = steps[0];
    // Where it stopped: at the end of the interval it was in, past every evaluation it had written.
    assert!(at >= 1600 * (seen as u64 - 1) && at < 51200, "checkpoint at {at}, {seen} evaluations seen");

    let out = run(&results).wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let result: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(job.join("result.json")).unwrap()).unwrap();
    assert_eq!(result["resumed_from"], serde_json::json!([at]), "{result}");
    assert_eq!(evals(&results), evals(&reference), "the resumed run's evaluations are the uninterrupted run's");
    // So are its training diagnostics: one row per training call, none twice, none lost at the stop.
    let train = |results: &std::path::Path| std::fs::read_to_string(results.join("direct/quat/tangent/seed-0/train.csv")).unwrap();
    assert_eq!(train(&results), train(&reference));
    assert_eq!(train(&reference).lines().count(), 1 + 32, "{}", train(&reference));
}

/// A finished job keeps its trained policy and its last checkpoint's (policy/, out of git): `lierl
/// eval` re-evaluates each with the worker's own evaluation to the job's rows, to the last digit.
#[test]
fn a_finished_jobs_saved_policies_re_evaluate_to_its_own_rows() {
    let python = venv_python();
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("saved.toml");
    std::fs::write(
        &grid,
        "name = \"saved\"\nstate_reprs = [\"quat\"]\naction_reprs = [\"tangent\"]\nseeds = [3]\n[algorithm]\nbatch_size = 64\n\
         net_arch = [32, 32]\n[eval]\nevery = 1600\nepisodes = 24\n[checkpoint]\nevery = 1600\n[[tasks]]\nname = \"direct\"\ntotal_steps = 4800\n",
    )
    .unwrap();
    let results = dir.path().join("results");
    let run = lierl().arg("run").arg(&grid).arg("--results").arg(&results).arg("--python").arg(&python).arg("--tensorboard").output().unwrap();
    assert!(run.status.success(), "{}", stderr(&run));
    let job = results.join("direct/quat/tangent/seed-3");
    // --tensorboard: SB3's event files in the job's tensorboard/, a scalar per training call and evaluation.
    let read = std::process::Command::new(&python)
        .args(["-c", "import sys\nfrom tensorboard.backend.event_processing.event_accumulator import EventAccumulator\n\
                      a = EventAccumulator(sys.argv[1]); a.Reload()\n\
                      print(len(a.Scalars('train/critic_loss')), len(a.Scalars('eval/success_rate')), [s.step for s in a.Scalars('eval/success_rate')])"])
        .arg(job.join("tensorboard"))
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&read.stdout).trim(), "3 4 [0, 1600, 3200, 4800]", "{}", stderr(&read));
    assert!(job.join("policy/final.pt").is_file() && job.join("policy/step-3200.pt").is_file(), "{:?}", std::fs::read_dir(job.join("policy")).map(|d| d.count()));
    assert!(!job.join("checkpoint").exists(), "the checkpoint is discarded once the job is done");
    let eval = |extra: &[&str]| {
        let out = lierl().arg("eval").arg(&job).arg("--python").arg(&python).arg("--json").args(extra).output().unwrap();
        assert!(out.status.success(), "{extra:?}: {}", stderr(&out));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let rows: Vec<Vec<String>> = std::fs::read_to_string(job.join("eval.csv")).unwrap().lines().skip(1).map(|l| l.split(',').map(str::to_string).collect()).collect();
    for (policy, steps) in [("final", 4800), ("step-3200", 3200)] {
        let got = eval(&["--policy", policy]);
        assert_eq!((got["env_steps"].as_u64(), got["matches_row"].as_bool()), (Some(steps), Some(true)), "{policy}: {got}");
        // The row itself, compared here too: success_rate, mean_reward, mean_final_angle (columns 7–9).
        let row = rows.iter().find(|r| r[5] == steps.to_string()).unwrap();
        for (k, key) in ["success_rate", "mean_reward", "mean_final_angle"].iter().enumerate() {
            assert_eq!(got[key].as_f64().unwrap(), row[7 + k].parse::<f64>().unwrap(), "{policy} {key}");
        }
    }
    // Another seed is another evaluation: no row to hold it to.
    let other = eval(&["--seed", "12", "--episodes", "40"]);
    assert_eq!((other["episodes"].as_u64(), other["seed"].as_u64(), other["matches_row"].is_null()), (Some(40), Some(12), true), "{other}");
    // The text form says it; a missing policy is named with the ones there are.
    let text = lierl().arg("eval").arg(&job).arg("--python").arg(&python).output().unwrap();
    assert!(String::from_utf8_lossy(&text.stdout).contains("the same, to the last digit"), "{}", String::from_utf8_lossy(&text.stdout));
    let missing = lierl().arg("eval").arg(&job).arg("--python").arg(&python).args(["--policy", "step-9"]).output().unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(stderr(&missing).contains("this job has: final, step-3200"), "{}", stderr(&missing));
    // Out of git: `status --finished` lists the job's files, never its policies.
    let finished = lierl().arg("status").arg(&results).arg("--finished").output().unwrap();
    let listed = String::from_utf8_lossy(&finished.stdout).into_owned();
    assert!(listed.contains("seed-3/eval.csv") && !listed.contains("policy"), "{listed}");
}
