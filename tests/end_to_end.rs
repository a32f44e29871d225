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
