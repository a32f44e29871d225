//! Grids with axes on the real path: a learning rate × action-scale mode sweep over two actions runs
//! with the real worker (SB3 and the orientation wheel), resumes, and reports each variant with the
//! table of the variants against the baseline; `--set` makes the same jobs as a variant and `lierl
//! show` prints what the worker reads. Needs `make setup` (the .venv).

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use common::*;

/// Two settings swept over two actions, 2 seeds: 4 variants × 2 actions × 2 seeds, ~4 s a job.
const AXES: &str = r#"
[axes]
"algorithm.learning_rate" = [1e-3, 3e-4]
"env.action_mode" = ["rel", "rel_scale"]
"#;

/// The grid without its axes (each variant is this with two `--set`s).
const PLAIN: &str = r#"
state_reprs = ["tangent"]
action_reprs = ["tangent", "quat"]
seeds = 2
[algorithm]
batch_size = 64
net_arch = [32, 32]
[eval]
every = 1600
episodes = 16
[[tasks]]
name = "direct"
total_steps = 3200
"#;

const VARIANTS: [(&str, &str, &str); 4] = [
    ("learning_rate=0.001,action_mode=rel", "1e-3", "rel"),
    ("learning_rate=0.001,action_mode=rel_scale", "1e-3", "rel_scale"),
    ("learning_rate=0.0003,action_mode=rel", "3e-4", "rel"),
    ("learning_rate=0.0003,action_mode=rel_scale", "3e-4", "rel_scale"),
];

fn python() -> PathBuf {
    let python = repo().join(".venv/bin/python");
    assert!(python.exists(), "{} is missing: run `make setup` (or `make test`, which does it) before cargo test", python.display());
    python
}

fn write_grid(dir: &Path, name: &str, axes: &str) -> PathBuf {
    // The top-level keys before the [axes] table (TOML puts every key after a table header in it).
    let (top, tasks) = PLAIN.split_once("[algorithm]").unwrap();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, format!("name = \"{name}\"\n{top}{axes}\n[algorithm]{tasks}")).unwrap();
    path
}

fn mtime(path: &Path) -> std::time::SystemTime {
    std::fs::metadata(path).unwrap().modified().unwrap()
}

fn job_json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("job.json")).unwrap()).unwrap()
}

#[test]
fn a_grid_with_two_axes_runs_resumes_and_reports_each_variant_against_the_baseline() {
    let python = python();
    let dir = tempfile::tempdir().unwrap();
    let grid = write_grid(dir.path(), "axes", AXES);
    let results = dir.path().join("results");
    let run = |extra: &[&str]| {
        lierl().arg("run").arg(&grid).arg("--results").arg(&results).arg("--python").arg(&python).args(extra).output().unwrap()
    };

    // Seed 0 first, then the rest: a resume across the variant folders runs only what is left.
    let first = run(&["--seeds", "0"]);
    assert!(first.status.success(), "{}", stderr(&first));
    let half = done_dirs(&results);
    assert_eq!(half.len(), 8, "4 variants × 2 actions × seed 0:\n{}", stderr(&first));
    let stamps: Vec<_> = half.iter().map(|d| mtime(&d.join("DONE"))).collect();
    let second = run(&[]);
    assert!(second.status.success(), "{}", stderr(&second));
    let done = done_dirs(&results);
    assert_eq!(done.len(), 16, "{}", stderr(&second));
    assert_eq!(half.iter().map(|d| mtime(&d.join("DONE"))).collect::<Vec<_>>(), stamps, "the finished jobs were run again");
    let third = run(&[]);
    assert!(third.status.success() && stderr(&third).contains("nothing to run"), "{}", stderr(&third));

    // Each job in its variant's folder, which its job file names; the sweep's record lists them.
    for d in &done {
        let variant = d.strip_prefix(&results).unwrap().components().next().unwrap().as_os_str().to_str().unwrap().to_string();
        assert!(VARIANTS.iter().any(|v| v.0 == variant), "{}", d.display());
        assert_eq!(job_json(d)["variant"], variant.as_str());
    }
    let record: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(results.join("sweep.json")).unwrap()).unwrap();
    let listed: Vec<&str> = record["variants"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(listed, VARIANTS.map(|v| v.0));
    assert_eq!(record["baseline"], VARIANTS[0].0);

    // A variant's jobs are the plain grid's with its values set: the same ids (`plan --json`).
    let plain = write_grid(dir.path(), "plain", "");
    for (name, lr, mode) in VARIANTS {
        let out = lierl()
            .args(["plan", "--json"])
            .arg(&plain)
            .args(["--set", &format!("algorithm.learning_rate={lr}"), "--set", &format!("env.action_mode={mode}")])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
        let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let ids: BTreeMap<String, String> = plan["jobs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| (format!("{}/{}/{}/seed-{}", j["job"]["task"].as_str().unwrap(), j["job"]["state_repr"].as_str().unwrap(), j["job"]["action_repr"].as_str().unwrap(), j["job"]["seed"]), j["job"]["job_id"].as_str().unwrap().to_string()))
            .collect();
        assert_eq!(ids.len(), 4);
        for (key, id) in &ids {
            assert_eq!(job_json(&results.join(name).join(key))["job_id"], id.as_str(), "{name}/{key}");
        }
    }

    // `plan` counts per variant.
    let plan = lierl().arg("plan").arg(&grid).arg("--results").arg(&results).output().unwrap();
    let text = String::from_utf8_lossy(&plan.stdout).into_owned();
    assert!(text.contains("4 variant(s) of algorithm.learning_rate × env.action_mode"), "{text}");
    for (name, _, _) in VARIANTS {
        assert!(text.lines().any(|l| l.trim_start().starts_with(name) && l.contains("4 job(s), 4 done, 0 left")), "{name}:\n{text}");
    }

    // ... and so does `status`.
    let status = lierl().arg("status").arg(&results).output().unwrap();
    let text = String::from_utf8_lossy(&status.stdout).into_owned();
    for (name, _, _) in VARIANTS {
        assert!(text.lines().any(|l| l.trim_start().starts_with(name) && l.trim_end().ends_with("  4 done")), "{name}:\n{text}");
    }

    // The report: each variant's own, and the variants against the baseline.
    let figures = dir.path().join("figures");
    let report = lierl().arg("report").arg(&results).arg("--out").arg(&figures).output().unwrap();
    assert!(report.status.success(), "{}", stderr(&report));
    for (name, _, _) in VARIANTS {
        for file in ["cells.csv", "summary.md", "heatmap_direct_final_success_rate.png"] {
            assert!(figures.join("axes").join(name).join(file).is_file(), "{name}/{file}:\n{}", stderr(&report));
        }
    }
    let table = std::fs::read_to_string(figures.join("axes/variants.md")).unwrap();
    let rows: Vec<&str> = table.lines().filter(|l| l.starts_with("| learning_rate=")).collect();
    assert_eq!(rows.len(), 3, "{table}");
    assert!(rows[0].starts_with(&format!("| {} | env.action_mode: \"rel\" → \"rel_scale\"", VARIANTS[1].0)), "{table}");
    let settings = |row: &str| row.split(" | ").nth(1).unwrap().to_string();
    assert_eq!(settings(rows[1]), "algorithm.learning_rate: 0.001 → 0.0003", "{table}");
    // rel_scale is tangent's rel at the limit's scale (the same run): its job says so.
    assert!(settings(rows[2]).contains("env.tangent_scale: 1.8137993642342178 → 0.3141592653589793"), "{table}");
    for row in &rows {
        assert!(row.contains("| direct |") && (row.contains("no difference detected") || row.contains("differs")), "{row}");
    }
    // One page for the sweep, linking each variant's page.
    let page = std::fs::read_to_string(figures.join("axes/index.html")).unwrap();
    for (name, _, _) in VARIANTS {
        assert!(page.contains(&format!("href=\"{name}/index.html\"")) && figures.join("axes").join(name).join("index.html").is_file(), "{name}");
    }
    let stem = format!("compare_{}_vs_{}", VARIANTS[0].0, VARIANTS[3].0);
    let csv = std::fs::read_to_string(figures.join("axes").join(&stem).join(format!("{stem}.csv"))).unwrap();
    // Two cells (tangent, quat) × 3 metrics and the pooled rows, each of 2 seeds a side.
    assert_eq!(csv.lines().filter(|l| l.starts_with("direct,tangent,")).count(), 6, "{csv}");
    assert!(csv.lines().skip(1).all(|l| l.split(',').nth(4) == Some(if l.contains(",all,all,") { "4" } else { "2" })), "{csv}");
    assert!(stderr(&report).contains(&format!("task direct, {} against {}", VARIANTS[1].0, VARIANTS[0].0)), "{}", stderr(&report));

    // Training diagnostics: a train.csv row per training call (3,200 steps, one call per 1,600), and
    // `--diagnostics` draws them per cell with the cell's mean over its seeds per call.
    for d in &done {
        let train = std::fs::read_to_string(d.join("train.csv")).unwrap();
        assert_eq!(train.lines().count(), 3, "{}: {train}", d.display());
        assert!(train.lines().nth(2).unwrap().split(',').all(|f| !f.is_empty()), "{train}");
    }
    let with = dir.path().join("with_diagnostics");
    let report = lierl().arg("report").arg(&results).arg("--out").arg(&with).arg("--diagnostics").output().unwrap();
    assert!(report.status.success(), "{}", stderr(&report));
    let base = with.join("axes").join(VARIANTS[0].0);
    let table = std::fs::read_to_string(base.join("diagnostics_direct.csv")).unwrap();
    let rows: Vec<&str> = table.lines().skip(1).collect();
    assert_eq!(rows.len(), 2 * 2, "2 cells × 2 training calls: {table}");
    assert!(rows.iter().all(|r| r.split(',').nth(4) == Some("2")), "both seeds in every row: {table}");
    // The mean over the seeds is the mean of the two jobs' rows.
    let cell_rows = |seed: u64| std::fs::read_to_string(results.join(VARIANTS[0].0).join(format!("direct/tangent/quat/seed-{seed}/train.csv"))).unwrap();
    let critic = |text: &str| text.lines().nth(1).unwrap().split(',').nth(3).unwrap().parse::<f64>().unwrap();
    let ours = rows.iter().find(|r| r.starts_with("direct,tangent,quat,1600,")).unwrap().split(',').nth(5).unwrap().parse::<f64>().unwrap();
    assert!((ours - (critic(&cell_rows(0)) + critic(&cell_rows(1))) / 2.0).abs() < 1e-12, "{ours}");
    assert!(base.join("diagnostics/direct_tangent_quat.png").is_file() && base.join("diagnostics/direct_tangent_tangent.svg").is_file());

    // `show` of a job directory: its job file as TOML, value for value.
    let job_dir = results.join(VARIANTS[3].0).join("direct/tangent/quat/seed-1");
    let shown = lierl().arg("show").arg(&job_dir).output().unwrap();
    assert!(shown.status.success(), "{}", stderr(&shown));
    let toml_value: toml::Table = toml::from_str(&String::from_utf8(shown.stdout).unwrap()).unwrap();
    assert_eq!(serde_json::to_value(&toml_value).unwrap(), job_json(&job_dir));
    // ... and of a grid's job with --set: the job the worker would read, its id the variant's.
    let shown = lierl()
        .arg("show")
        .arg(&plain)
        .args(["--set", "algorithm.learning_rate=3e-4", "--set", "env.action_mode=rel_scale", "--job", "direct/tangent/quat/seed-1"])
        .output()
        .unwrap();
    assert!(shown.status.success(), "{}", stderr(&shown));
    let toml_value: toml::Table = toml::from_str(&String::from_utf8(shown.stdout).unwrap()).unwrap();
    let mut expected = job_json(&job_dir);
    expected.as_object_mut().unwrap().remove("variant");
    expected["sweep"] = "plain".into();
    assert_eq!(serde_json::to_value(&toml_value).unwrap(), expected);
}

#[test]
fn set_is_recorded_and_a_resume_without_it_is_told_why_its_jobs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "set", TWO_BY_TWO);
    let results = dir.path().join("results");
    let first = lierl().arg("run").arg(&grid).args(["--set", "algorithm.tau=0.5"]).output().unwrap();
    assert!(first.status.success(), "{}", stderr(&first));
    let record: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(results.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(record["overrides"], serde_json::json!(["algorithm.tau=0.5"]));
    for d in done_dirs(&results) {
        assert_eq!(job_json(&d)["algorithm"]["tau"], 0.5);
    }
    // The same command resumes (nothing left); without the --set the jobs are others, refused, and said why.
    let again = lierl().arg("run").arg(&grid).args(["--set", "algorithm.tau=0.5"]).output().unwrap();
    assert!(again.status.success() && stderr(&again).contains("nothing to run"), "{}", stderr(&again));
    let without = lierl().arg("run").arg(&grid).output().unwrap();
    assert_eq!(without.status.code(), Some(2), "{}", stderr(&without));
    assert!(stderr(&without).contains("was last run with --set algorithm.tau=0.5, this run has no --set"), "{}", stderr(&without));
    assert_eq!(done_dirs(&results).len(), 4, "nothing finished was lost");
    // `plan` shows the overrides it planned with.
    let plan = lierl().arg("plan").arg(&grid).args(["--set", "algorithm.tau=0.5"]).output().unwrap();
    let text = String::from_utf8_lossy(&plan.stdout).into_owned();
    assert!(text.contains("with --set algorithm.tau=0.5 over every job's settings") && text.contains("4 done, 0 partial, 0 new"), "{text}");
    // A bad override is named as one.
    let bad = lierl().arg("plan").arg(&grid).args(["--set", "algorithm.tau=fast"]).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(stderr(&bad).contains("--set algorithm.tau: invalid type: string \"fast\""), "{}", stderr(&bad));
    let unknown = lierl().arg("plan").arg(&grid).args(["--set", "algorithm.lr=1"]).output().unwrap();
    assert!(stderr(&unknown).contains("--set algorithm.lr: unknown setting (known: "), "{}", stderr(&unknown));
}
