//! `lierl report` against sweeps of the fake worker with representation-dependent numbers
//! (FAKE_WORKER_METRICS=by_repr): the tables' contents, the aggregates, the figures, the time table,
//! the learning curves beside the paper's, and a report written while jobs are unfinished.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use common::*;

/// Task A with 2 states × 4 actions × 3 seeds, and pick-and-place with 2 × 2 × 2.
const GRID: &str = r#"
state_reprs = ["tangent", "quat"]
action_reprs = ["tangent", "matrix", "quat", "rm"]
seeds = 3
[eval]
every = 64
episodes = 8
[[tasks]]
name = "direct"
total_steps = 256
[[tasks]]
name = "pickplace"
total_steps = 128
state_reprs = ["tangent", "matrix"]
action_reprs = ["tangent", "matrix"]
seeds = 2
"#;

const SMALL: &str = r#"
state_reprs = ["tangent", "quat"]
action_reprs = ["tangent", "quat"]
seeds = 2
[eval]
every = 64
episodes = 8
[[tasks]]
name = "direct"
total_steps = 128
"#;

/// Run a sweep with the fake worker and return (tempdir, results dir).
fn sweep(name: &str, body: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), name, body);
    let out = lierl().arg("run").arg(&grid).env("FAKE_WORKER_METRICS", "by_repr").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let results = dir.path().join("results");
    (dir, results)
}

fn report(results: &Path, figures: &Path, extra: &[&str]) -> std::process::Output {
    lierl().arg("report").arg(results).arg("--out").arg(figures).args(extra).output().unwrap()
}

/// A CSV file as rows of column → value.
fn read_csv(path: &Path) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
    lines.map(|l| header.iter().cloned().zip(l.split(',').map(str::to_string)).collect()).collect()
}

fn find<'a>(rows: &'a [HashMap<String, String>], keys: &[(&str, &str)]) -> &'a HashMap<String, String> {
    rows.iter()
        .find(|r| keys.iter().all(|(k, v)| r.get(*k).map(String::as_str) == Some(*v)))
        .unwrap_or_else(|| panic!("no row with {keys:?}"))
}

fn num(row: &HashMap<String, String>, key: &str) -> f64 {
    row[key].parse().unwrap_or_else(|_| panic!("{key} = {:?} is not a number", row[key]))
}

/// A PNG's (width, height), from its IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert!(b.starts_with(b"\x89PNG\r\n\x1a\n") && &b[12..16] == b"IHDR", "{} is not a PNG", path.display());
    (u32::from_be_bytes(b[16..20].try_into().unwrap()), u32::from_be_bytes(b[20..24].try_into().unwrap()))
}

fn is_png(path: &Path) -> bool {
    std::fs::read(path).map(|b| b.starts_with(b"\x89PNG\r\n\x1a\n") && b.len() > 5_000).unwrap_or(false)
}

#[test]
fn report_writes_aggregates_figures_time_table_and_curves() {
    let (dir, results) = sweep("agg", GRID);
    let figures = dir.path().join("figures");
    let out = report(&results, &figures, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("agg: read 32 finished job(s), skipped 0"), "{}", stderr(&out));
    let figs = figures.join("agg");
    // The terminal's headline: per task the final success by action, best first; the findings' tally
    // where the task has a heatmap (2 states × 4 actions: claims_direct.md).
    let err = stderr(&out);
    let line = err.lines().find(|l| l.starts_with("agg: task direct, final success rate by action")).unwrap_or_else(|| panic!("{err}"));
    assert!(line.contains("3 seeds per cell"), "{line}");
    let values: Vec<f64> = line.split(": ").last().unwrap().split(" > ").map(|p| p.rsplit(' ').next().unwrap().parse().unwrap()).collect();
    assert_eq!(values.len(), 4, "{line}");
    assert!(values.windows(2).all(|w| w[0] >= w[1]), "best first: {line}");
    assert!(err.contains("agg: task direct, the paper's 6 findings:") && figs.join("claims_direct.md").is_file(), "{err}");
    assert!(err.contains("agg: task pickplace, final success rate by action") && !figs.join("claims_pickplace.md").exists(), "{err}");

    // Per job: the grid columns and SPEC §5's metrics.
    let jobs = read_csv(&figs.join("jobs.csv"));
    assert_eq!(jobs.len(), 32);
    for column in ["task", "state_repr", "action_repr", "seed", "avg_success_rate", "final_success_rate", "final_mean_reward", "train_seconds", "rollout_seconds"] {
        assert!(jobs[0].contains_key(column), "jobs.csv has {column}");
    }
    // Where each ran: the CPU model its result.json records (the fake worker records this machine's).
    let here = lierl::backend::local::cpu_model().unwrap_or_default();
    assert!(jobs.iter().all(|j| j.get("cpu_model").map(String::as_str) == Some(here.as_str())), "jobs.csv's cpu_model: {:?}", jobs[0]);
    let job = find(&jobs, &[("task", "direct"), ("state_repr", "quat"), ("action_repr", "tangent"), ("seed", "2")]);
    // 0.9 (tangent action) − 0.02 (quat state) + 0.01 (seed 2); 4 evaluations rising linearly to it.
    assert!((num(job, "final_success_rate") - 0.89).abs() < 1e-9, "{job:?}");
    assert!((num(job, "avg_success_rate") - 0.89 * 2.5 / 4.0).abs() < 1e-9, "{job:?}");
    assert!(figs.join("jobs.parquet").exists());

    // Per cell: the mean over 3 seeds (0.87, 0.88, 0.89), its interval around it, the IQM.
    let cells = read_csv(&figs.join("cells.csv"));
    assert_eq!(cells.len(), 8 + 4);
    let cell = find(&cells, &[("task", "direct"), ("state_repr", "quat"), ("action_repr", "tangent")]);
    assert_eq!(cell["seeds"], "3");
    let (mean, lo, hi) = (num(cell, "final_success_rate"), num(cell, "final_success_rate_ci_low"), num(cell, "final_success_rate_ci_high"));
    assert!((mean - 0.88).abs() < 1e-9, "{cell:?}");
    assert!(lo <= mean && mean <= hi && lo >= 0.87 - 1e-9 && hi <= 0.89 + 1e-9 && hi > lo, "{cell:?}");
    assert!((num(cell, "final_success_rate_iqm") - 0.88).abs() < 1e-9, "{cell:?}");
    assert!(figs.join("cells.parquet").exists());

    // Marginals: the tangent action over both states (0.92 and 0.88 → 0.90); the action marginals
    // spread far wider than the state ones.
    let marginals = read_csv(&figs.join("marginals.csv"));
    let tangent = find(&marginals, &[("task", "direct"), ("metric", "final_success_rate"), ("axis", "action_repr"), ("repr", "tangent")]);
    assert!((num(tangent, "mean") - 0.90).abs() < 1e-9, "{tangent:?}");
    assert_eq!((tangent["cells"].as_str(), tangent["seeds"].as_str()), ("2", "6"));
    assert!(num(tangent, "ci_low") <= 0.90 && num(tangent, "ci_high") >= 0.90);
    let quat_state = find(&marginals, &[("task", "direct"), ("metric", "final_success_rate"), ("axis", "state_repr"), ("repr", "quat")]);
    assert_eq!(quat_state["cells"], "4", "a state marginal runs over the 4 actions, RM included");

    // Probability of improvement: tangent actions always beat quat actions, never the reverse.
    let poi = read_csv(&figs.join("probability_of_improvement.csv"));
    let better = find(&poi, &[("task", "direct"), ("metric", "final_success_rate"), ("action_repr", "tangent"), ("over_action_repr", "quat")]);
    assert!((num(better, "probability") - 1.0).abs() < 1e-12 && better["states"] == "2", "{better:?}");
    let worse = find(&poi, &[("task", "direct"), ("metric", "final_success_rate"), ("action_repr", "quat"), ("over_action_repr", "tangent")]);
    assert!(num(worse, "probability").abs() < 1e-12, "{worse:?}");

    let summary = std::fs::read_to_string(figs.join("summary.md")).unwrap();
    assert!(summary.contains("the action representation matters more"), "{summary}");
    assert!(summary.contains("read 32 finished job(s)"), "{summary}");
    // Each corrected finding quotes the winner's probability: "X beats Y (P(X > Y) = p > 0.5 …".
    let mut findings = 0;
    for line in summary.lines().filter(|l| l.starts_with("After Holm's correction: ")) {
        for held in line["After Holm's correction: ".len()..].split("; ").filter(|h| h.contains(" beats ")) {
            let (who, rest) = held.split_once(" (P(").unwrap_or_else(|| panic!("{held}"));
            let (x, y) = who.split_once(" beats ").unwrap();
            let (pair, rest) = rest.split_once(") = ").unwrap();
            assert_eq!(pair, format!("{x} > {y}"), "{held}");
            let p: f64 = rest.split(' ').next().unwrap().parse().unwrap();
            assert!(p > 0.5, "{held}");
            findings += 1;
        }
    }
    assert!(findings >= 3, "{summary}");

    // Heatmaps: every task and metric, PNG and SVG, with both axis labels.
    for task in ["direct", "pickplace"] {
        for metric in ["avg_success_rate", "final_success_rate", "final_mean_reward"] {
            assert!(is_png(&figs.join(format!("heatmap_{task}_{metric}.png"))), "{task} {metric}");
            let svg = std::fs::read_to_string(figs.join(format!("heatmap_{task}_{metric}.svg"))).unwrap();
            assert!(svg.contains("action representation") && svg.contains("state representation"));
            // The PNG and the SVG have one size, the SVG's text layer holds every ran cell's value,
            // Student-t interval and seed count as cells.csv has them, and the representations' names.
            let (w, h) = png_size(&figs.join(format!("heatmap_{task}_{metric}.png")));
            assert!(w >= 600 && h >= 400, "{w}×{h}");
            assert!(svg.starts_with(&format!("<svg width=\"{w}\" height=\"{h}\"")), "{}", &svg[..80]);
            let texts: Vec<&str> = svg.split("<text").skip(1).map(|t| t.split('>').nth(1).unwrap().split('<').next().unwrap().trim()).collect();
            for cell in cells.iter().filter(|c| c["task"] == task) {
                let (mean, lo, hi) = (num(cell, metric), num(cell, &format!("{metric}_t_low")), num(cell, &format!("{metric}_t_high")));
                assert!(texts.contains(&format!("{mean:.2}").as_str()), "{task} {metric}: {mean:.2} in {texts:?}");
                assert!(texts.contains(&format!("[{lo:.2}, {hi:.2}]").as_str()), "{task} {metric}: [{lo:.2}, {hi:.2}]");
                assert!(texts.contains(&format!("n={}", cell["seeds"]).as_str()), "{task} {metric}: n={}", cell["seeds"]);
            }
            let labels: &[&str] = if task == "direct" { &["m (tangent)", "S3", "RM"] } else { &["m (tangent)", "SO(3)"] };
            for label in labels {
                assert!(texts.contains(label), "{label} in {texts:?}");
            }
        }
    }

    // The time table: same state and action, plus RM (over both states), beside the paper.
    let md = std::fs::read_to_string(figs.join("time_table_direct.md")).unwrap();
    // Tangent's train seconds over seeds: 1.692, 1.88, 2.068 → median 1.88, quartiles 1.786–1.974.
    assert!(md.contains("| m (tangent) | 3 | 1.88 | 1.79–1.97 | 18.8 | 1.95 |"), "{md}");
    assert!(md.contains("| S3 (quat) | 3 | 2.59 |"), "{md}");
    // Train time over tangent's, ours and the paper's (the fake's times are the paper's ÷ 10: equal).
    let quat = md.lines().find(|l| l.starts_with("| S3 (quat) |")).unwrap();
    assert!(quat.ends_with("| 1.38 | 1.38 |"), "{quat}");
    assert!(md.lines().find(|l| l.starts_with("| m (tangent) |")).unwrap().ends_with("| 1.00 | 1.00 |"), "{md}");
    assert!(md.contains("| RM (rm) | 6 | 2.89 |") && md.contains("| 28.9 |"), "{md}");
    assert!(!md.contains("SO(3) (matrix)"), "matrix ran only as an action with other states: {md}");
    assert!(md.contains("fake-cpu") && md.contains("Torch threads per run: 1"), "{md}");
    let tex = std::fs::read_to_string(figs.join("time_table_direct.tex")).unwrap();
    for needle in ["\\toprule", "\\midrule", "\\bottomrule", "$\\mathfrak{m}$ & 3 & 1.88", "\\mathcal{S}^{3}"] {
        assert!(tex.contains(needle), "{needle} in {tex}");
    }
    assert!(is_png(&figs.join("time_table_direct.png")));
    // Pick-and-place has no paper time table: no paper column values.
    let pp = std::fs::read_to_string(figs.join("time_table_pickplace.md")).unwrap();
    assert!(pp.contains("| m (tangent) | 2 |") && pp.contains("| SO(3) (matrix) | 2 |") && !pp.contains("18.8"), "{pp}");

    // Learning curves: the default combinations that ran; on pickplace the paper's beside them.
    assert!(is_png(&figs.join("curves_direct.png")) && figs.join("curves_direct.svg").exists());
    let direct = read_csv(&figs.join("curves_direct.csv"));
    assert_eq!(direct.len(), 4, "tangent/tangent only (matrix and quat_plus states did not run): {direct:?}");
    let last = find(&direct, &[("env_steps", "256")]);
    assert!((num(last, "mean") - 0.92).abs() < 1e-9 && last["seeds"] == "3", "{last:?}");
    assert!(direct.iter().all(|r| r["source"] == "sweep"));
    let pick = read_csv(&figs.join("curves_pickplace.csv"));
    assert_eq!(pick.iter().filter(|r| r["source"] == "sweep").count(), 2 * 2);
    assert_eq!(pick.iter().filter(|r| r["source"] == "paper").count(), 2 * 80, "the paper's tangent and matrix curves");
    assert!(is_png(&figs.join("curves_pickplace.png")));
    let svg = std::fs::read_to_string(figs.join("curves_pickplace.svg")).unwrap();
    assert!(svg.contains("paper, mean of 5 runs"), "the paper's curves are in the legend");
}

/// A corrected finding names its winner and quotes P(winner > loser), also when the winner is the pair's
/// second action in the representations' order (euler after tangent).
#[test]
fn a_finding_quotes_the_winners_probability() {
    let dir = tempfile::tempdir().unwrap();
    let body = SMALL.replace(r#"action_reprs = ["tangent", "quat"]"#, r#"action_reprs = ["tangent", "euler"]"#).replace("seeds = 2", "seeds = 3");
    let grid = fake_grid(dir.path(), "later", &body);
    let out = lierl()
        .arg("run")
        .arg(&grid)
        .env("FAKE_WORKER_METRICS", "by_repr")
        .env("FAKE_WORKER_ACTION_SKILL", r#"{"tangent": 0.2, "euler": 0.9}"#)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let figures = dir.path().join("figures");
    let out = report(&dir.path().join("results"), &figures, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let summary = std::fs::read_to_string(figures.join("later/summary.md")).unwrap();
    let line = summary.lines().find(|l| l.starts_with("After Holm's correction: ") && l.contains("beats")).unwrap_or_else(|| panic!("{summary}"));
    assert!(line.contains("euler beats tangent (P(euler > tangent) = 1.00"), "{line}");
}

#[test]
fn report_is_reproducible_and_counts_unfinished_jobs() {
    let (dir, results) = sweep("live", SMALL);
    let first = dir.path().join("first");
    assert!(report(&results, &first, &[]).status.success());
    let again = dir.path().join("again");
    assert!(report(&results, &again, &[]).status.success());
    for file in ["cells.csv", "marginals.csv", "probability_of_improvement.csv", "time_table_direct.md", "curves_direct.csv"] {
        assert_eq!(
            std::fs::read(first.join("live").join(file)).unwrap(),
            std::fs::read(again.join("live").join(file)).unwrap(),
            "{file} is the same on a second report"
        );
    }

    // As if the sweep were still running: one job without DONE, one failed.
    std::fs::remove_file(results.join("direct/quat/quat/seed-1/DONE")).unwrap();
    let failed = results.join("direct/tangent/quat/seed-0");
    std::fs::remove_file(failed.join("DONE")).unwrap();
    std::fs::write(failed.join("FAILED.json"), "{}").unwrap();
    // A stale DONE from other settings does not count either.
    std::fs::write(results.join("direct/quat/tangent/seed-0/DONE"), "0123456789abcdef\n").unwrap();
    let figures = dir.path().join("figures");
    let out = report(&results, &figures, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("live: read 5 finished job(s), skipped 3 (2 running or interrupted, 1 failed)"), "{}", stderr(&out));
    assert_eq!(read_csv(&figures.join("live/jobs.csv")).len(), 5);
    let cells = read_csv(&figures.join("live/cells.csv"));
    assert_eq!(find(&cells, &[("state_repr", "quat"), ("action_repr", "quat")])["seeds"], "1");
    assert_eq!(find(&cells, &[("state_repr", "tangent"), ("action_repr", "tangent")])["seeds"], "2");
}

#[test]
fn curves_option_picks_combinations_and_rejects_unknown_names() {
    let (dir, results) = sweep("pick", SMALL);
    let figures = dir.path().join("figures");
    let out = report(&results, &figures, &["--curves", "quat/tangent,quat"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let curves = read_csv(&figures.join("pick/curves_direct.csv"));
    assert_eq!(curves.len(), 2 * 2, "two combinations × two evaluations");
    assert!(curves.iter().any(|r| r["state_repr"] == "quat" && r["action_repr"] == "tangent"));
    assert!(curves.iter().any(|r| r["state_repr"] == "quat" && r["action_repr"] == "quat"));

    let out = report(&results, &figures, &["--curves", "matrix/matrix"]);
    assert!(out.status.success());
    assert!(stderr(&out).contains("none of the curve combinations (matrix/matrix) ran"), "{}", stderr(&out));

    let out = report(&results, &figures, &["--curves", "tangent/quaternion"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("unknown action representation \"quaternion\""), "{}", stderr(&out));

    // More curves than colours: refused before anything is written (two curves would share a colour).
    let eight = "tangent,matrix,r6,quat,quat_plus,euler,tangent/rm,quat/rm";
    assert!(report(&results, &figures, &["--curves", "quat/tangent,quat"]).status.success());
    let before = std::fs::read(figures.join("pick/curves_direct.csv")).unwrap();
    let out = report(&results, &figures, &["--curves", eight]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--curves: 8 combinations, and a figure tells at most 7 apart by colour"), "{}", stderr(&out));
    assert_eq!(std::fs::read(figures.join("pick/curves_direct.csv")).unwrap(), before, "the earlier report is kept");
}

/// A job id of only digits, or a metric that happens to be integral, must not change a column's type
/// between files (per-file inference would read "0000000000000001" as an integer and fail the concat);
/// a file without a final newline must not run into the next one (the files are read as one CSV);
/// files of two metrics schemas (eval.csv gained `updates` in schema 2) read as one table.
#[test]
fn column_types_do_not_depend_on_the_values_of_one_file() {
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("results");
    std::fs::create_dir_all(&results).unwrap();
    std::fs::write(results.join("sweep.json"), r#"{"name": "types", "grid": "x", "lierl_version": "t"}"#).unwrap();
    let summary_cols = "schema_version,job_id,sweep,task,state_repr,action_repr,seed,total_steps,evaluations,\
final_success_rate,final_mean_reward,final_mean_final_angle,train_seconds,rollout_seconds,eval_seconds,\
checkpoint_seconds,wall_seconds,torch_threads";
    for (id, action, value) in [("0000000000000001", "tangent", "1"), ("abcdef0123456789", "quat", "0.5")] {
        let d = results.join(format!("direct/tangent/{action}/seed-0"));
        std::fs::create_dir_all(&d).unwrap();
        let eval = if action == "tangent" {
            format!("job_id,task,state_repr,action_repr,seed,env_steps,success_rate,mean_reward,mean_final_angle,wall_seconds\n\
                     {id},direct,tangent,{action},0,64,{value},0,1,2")
        } else {
            format!("job_id,task,state_repr,action_repr,seed,env_steps,updates,success_rate,mean_reward,mean_final_angle,wall_seconds\n\
                     {id},direct,tangent,{action},0,0,0,0,0,1,2\n{id},direct,tangent,{action},0,64,40,1,0,1,2\n")
        };
        std::fs::write(d.join("eval.csv"), eval).unwrap();
        std::fs::write(
            d.join("summary.csv"),
            // As many evaluations as eval.csv holds, the final numbers those of its last row.
            format!("{summary_cols}\n1,{id},types,direct,tangent,{action},0,64,{},1,0,1,2,1,0,0,3,2\n", if action == "tangent" { 1 } else { 2 }),
        )
        .unwrap();
        std::fs::write(d.join("result.json"), format!(r#"{{"job_id": "{id}", "machine": {{"cpu_affinity": [0, 1]}}}}"#)).unwrap();
        std::fs::write(d.join("job.json"), format!(r#"{{"job_id": "{id}"}}"#)).unwrap();
        std::fs::write(d.join("DONE"), format!("{id}\n")).unwrap();
    }
    let figures = dir.path().join("figures");
    let out = lierl().arg("report").arg(&results).arg("--out").arg(&figures).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let jobs = read_csv(&figures.join("types/jobs.csv"));
    assert_eq!(jobs.len(), 2);
    let one = find(&jobs, &[("job_id", "0000000000000001")]);
    assert_eq!((num(one, "avg_success_rate"), num(one, "final_success_rate")), (1.0, 1.0));
    assert_eq!(num(find(&jobs, &[("job_id", "abcdef0123456789")]), "avg_success_rate"), 0.5, "mean of the rows 0 and 1");
}

#[test]
fn a_damaged_metrics_file_is_named() {
    let (dir, results) = sweep("damaged", SMALL);
    let bad = results.join("direct/tangent/quat/seed-1/eval.csv");
    let text = std::fs::read_to_string(&bad).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.starts_with("job_id,task,state_repr,action_repr,seed,env_steps,updates,success_rate,"), "{header}");
    let id = std::fs::read_to_string(bad.with_file_name("DONE")).unwrap().trim().to_string();
    // Garbage where a number belongs, then rows of another job, then no rows: each time the job is
    // skipped and named, and the rest of the sweep is reported.
    for (body, why) in [
        (format!("{header}\n{id},direct,tangent,quat,1,64,40,oops,0,1,2\n"), "is not a number"),
        (format!("{header}\n0123456789abcdef,direct,tangent,quat,1,64,40,0.5,0,1,2\n"), "a row of job 0123456789abcdef"),
        (format!("{header}\n"), "eval.csv has no data rows"),
    ] {
        std::fs::write(&bad, body).unwrap();
        let figures = dir.path().join("figures");
        let out = report(&results, &figures, &[]);
        assert!(out.status.success(), "{}", stderr(&out));
        let err = stderr(&out);
        assert!(err.contains("1 damaged") && err.contains("direct/tangent/quat/seed-1: ") && err.contains(why), "{err}");
        let jobs = read_csv(&figures.join("damaged/jobs.csv"));
        assert!(!jobs.iter().any(|r| r["job_id"] == id), "the damaged job is not reported");
        // `plan` reads it as a corrupt result to run again, and changes nothing.
        let plan = lierl().arg("plan").arg(results.join("grid.toml")).arg("--results").arg(&results).output().unwrap();
        assert!(String::from_utf8_lossy(&plan.stdout).contains("corrupt result"), "{}", String::from_utf8_lossy(&plan.stdout));
        assert!(bad.with_file_name("DONE").exists(), "plan is read-only");
    }
}

#[test]
fn a_damaged_sweep_record_is_named_not_taken_for_no_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = dir.path().join("results/broken");
    std::fs::create_dir_all(&sweep).unwrap();
    std::fs::write(sweep.join("sweep.json"), r#"{"name": "broken""#).unwrap();
    let out = report(&dir.path().join("results"), &dir.path().join("figures"), &[]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains("broken/sweep.json is not a lierl sweep record") && err.contains("lierl run"), "{err}");
}

/// A sweep record's name becomes a folder of the report: one naming a path outside `--out` is
/// refused where it is read, and two sweeps of one name, which would overwrite each other, too.
#[test]
fn sweep_names_that_escape_or_collide_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("results");
    let sweep = results.join("evil");
    std::fs::create_dir_all(&sweep).unwrap();
    std::fs::write(sweep.join("sweep.json"), r#"{"name": "../../victim/x", "grid": "x", "lierl_version": "t"}"#).unwrap();
    let out = report(&results, &dir.path().join("figures"), &[]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("evil/sweep.json: name: \"../../victim/x\" is not a sweep name"), "{}", stderr(&out));
    assert!(!dir.path().join("victim").exists());

    std::fs::write(sweep.join("sweep.json"), r#"{"name": "twin", "grid": "x", "lierl_version": "t"}"#).unwrap();
    let other = results.join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("sweep.json"), r#"{"name": "twin", "grid": "y", "lierl_version": "t"}"#).unwrap();
    let out = report(&results, &dir.path().join("figures"), &[]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("are both sweep \"twin\""), "{}", stderr(&out));
}

/// Two sweeps of the same cells, B with another learning rate; `FAKE_WORKER_SHIFT` makes B learn better.
/// (Tangent's skill is lowered so that B's success rates stay rates: at most 1.)
fn compare_pair(shift: &str) -> (tempfile::TempDir, tempfile::TempDir, PathBuf, PathBuf) {
    const SKILL: &str = r#"{"tangent": 0.7}"#;
    let body = SMALL.replace("seeds = 2", "seeds = 3");
    let a_dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(a_dir.path(), "before", &body);
    let out = lierl().arg("run").arg(&grid).env("FAKE_WORKER_METRICS", "by_repr").env("FAKE_WORKER_ACTION_SKILL", SKILL).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let a = a_dir.path().join("results");
    let b_tmp = tempfile::tempdir().unwrap();
    let grid = fake_grid(b_tmp.path(), "after", &format!("{body}\n[algorithm]\nlearning_rate = 0.002\n"));
    let out = lierl().arg("run").arg(&grid).env("FAKE_WORKER_METRICS", "by_repr").env("FAKE_WORKER_ACTION_SKILL", SKILL).env("FAKE_WORKER_SHIFT", shift).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let b = b_tmp.path().join("results");
    (a_dir, b_tmp, a, b)
}

#[test]
fn compare_names_what_differs_and_finds_only_real_differences() {
    for (shift, pooled) in [("0.2", "after higher on final success rate"), ("0", "no difference detected")] {
        let (_a, _b, a, b) = compare_pair(shift);
        let figures = tempfile::tempdir().unwrap();
        // a findings file of an earlier report, when B ran fewer actions (listed as its own), and a
        // file of the user's
        let earlier = figures.path().join("compare_before_vs_after");
        std::fs::create_dir_all(&earlier).unwrap();
        std::fs::write(earlier.join("claims_direct_with_after.md"), "stale").unwrap();
        std::fs::write(earlier.join(lierl::report::REPORT_FILES), "# an earlier comparison's\nclaims_direct_with_after.md\n").unwrap();
        std::fs::write(earlier.join("notes.md"), "mine").unwrap();
        let out = lierl()
            .args(["report", "--out"]).arg(figures.path()).arg("--compare").arg(&a).arg(&b)
            .output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
        let dir = figures.path().join("compare_before_vs_after");
        let md = std::fs::read_to_string(dir.join("compare_before_vs_after.md")).unwrap();
        assert!(md.contains("`algorithm.learning_rate: 0.001 → 0.002`"), "{md}");
        // where the runs ran: both sides on this machine's CPU, 4 cells × 3 seeds each
        let cpu = lierl::backend::local::cpu_model().unwrap_or_else(|| "not recorded".into());
        assert!(md.contains(&format!("A, {cpu} (12 runs); B, {cpu} (12 runs).")), "{md}");
        assert!(!md.contains("different CPUs"), "{md}");
        assert!(stderr(&out).contains(pooled), "shift {shift}: {}", stderr(&out));
        let rows = read_csv(&dir.join("compare_before_vs_after.csv"));
        assert_eq!(rows.len(), 4 * 3 + 3, "4 cells and the pooled row, 3 metrics each");
        let cell = find(&rows, &[("state_repr", "tangent"), ("action_repr", "quat"), ("metric", "final_success_rate")]);
        assert!((num(cell, "difference") - shift.parse::<f64>().unwrap()).abs() < 1e-6);
        // 3 seeds against 3: no single cell can show a difference (smallest exact p 0.1, before Holm)
        assert!(num(cell, "p_value_holm") >= 0.1, "{cell:?}");
        assert!(rows.iter().filter(|r| r["state_repr"] != "all").all(|r| r["verdict"].contains("no difference detected")));
        assert!(is_png(&dir.join("compare_before_vs_after_curves.png")));
        assert!(!dir.join("claims_direct_with_after.md").exists(), "B ran every action of A's: no findings with B in A's place, the earlier one removed");
        assert!(stderr(&out).contains("removed 1 file(s) an earlier report wrote") && stderr(&out).contains("claims_direct_with_after.md"), "{}", stderr(&out));
        assert_eq!(std::fs::read_to_string(dir.join("notes.md")).unwrap(), "mine", "a file the comparison does not write stays");
    }
}

/// The variant tests' study: 4 states × 4 actions × 3 seeds of task A, two evaluations.
const BODY: &str = r#"
state_reprs = ["tangent", "matrix", "quat", "euler"]
action_reprs = ["tangent", "matrix", "r6", "quat_plus"]
seeds = 3
[eval]
every = 64
episodes = 8
[[tasks]]
name = "direct"
total_steps = 128
"#;

/// A fake-worker sweep `name` of `body` under `root`, tangent actions at `tangent`'s skill and every
/// success rate shifted by `shift`; its results directory.
fn variant_sweep(root: &Path, name: &str, body: &str, tangent: &str, shift: &str) -> PathBuf {
    std::fs::create_dir_all(root.join(name)).unwrap();
    let grid = fake_grid(&root.join(name), name, body);
    let out = lierl()
        .arg("run")
        .arg(&grid)
        .env("FAKE_WORKER_METRICS", "by_repr")
        .env("FAKE_WORKER_ACTION_SKILL", format!("{{\"tangent\": {tangent}}}"))
        .env("FAKE_WORKER_SHIFT", shift)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    root.join(name).join("results")
}

/// B ran a variant of one of A's actions (the box-bound tangent scale): the paper's findings are also
/// read with B's runs in place of A's, and there they can turn (A's tangent is beaten on the final
/// reward, B's beats the rest).
#[test]
fn compare_reads_the_findings_with_a_variant_of_some_actions_in_place() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, body: &str, tangent: &str| variant_sweep(tmp.path(), name, body, tangent, "0");
    let a = run("study", BODY, "0.5");
    let boxed = BODY
        .replace(r#"["tangent", "matrix", "quat", "euler"]"#, r#"["tangent", "matrix", "quat"]"#)
        .replace(r#"["tangent", "matrix", "r6", "quat_plus"]"#, r#"["tangent"]"#)
        + "[env]\ntangent_scale = \"rel_scale\"\n";
    let b = run("boxed", &boxed, "0.95");
    let figures = tempfile::tempdir().unwrap();
    let out = report(&a, figures.path(), &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let own = std::fs::read_to_string(figures.path().join("study/claims_direct.md")).unwrap();
    let row = |md: &str, finding: &str| md.lines().find(|l| l.starts_with(&format!("| {finding}"))).unwrap_or_else(|| panic!("{finding}: {md}")).to_string();
    const REWARD: &str = "Tangent actions' final reward is slightly lower";
    assert!(row(&own, REWARD).contains("**confirmed**"), "{own}");

    let out = lierl().args(["report", "--out"]).arg(figures.path()).arg("--compare").arg(&a).arg(&b).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("task direct, the paper's 6 findings on study with boxed's tangent actions in its place: 0 confirmed, 1 contradicted, 0 not shown, 5 not testable yet"),
        "{}",
        stderr(&out)
    );
    let dir = figures.path().join("compare_study_vs_boxed");
    let md = std::fs::read_to_string(dir.join("claims_direct_with_boxed.md")).unwrap();
    assert!(md.starts_with("# study with boxed's tangent action runs in place of its own: the paper's findings"), "{md}");
    assert!(md.contains("(`env.tangent_scale: 1.8137993642342178 → 0.3141592653589793`)"), "{md}");
    assert!(md.contains("Left out, boxed has not run them yet: euler→tangent."), "{md}");
    let reward = row(&md, REWARD);
    assert!(reward.contains("**contradicted**") && reward.contains("matrix > tangent: P = 0.00"), "{reward}");
    // A's euler→tangent cell is left out, not kept: the square of states × actions has a hole.
    assert!(row(&md, "The action representation matters more").contains("1 of the 16 cells of its 4 × 4 square"), "{md}");
    let compare = std::fs::read_to_string(dir.join("compare_study_vs_boxed.md")).unwrap();
    assert!(compare.contains("[`claims_direct_with_boxed.md`](claims_direct_with_boxed.md)"), "{compare}");
}

/// B ran a variant of one of A's states (the authors' quaternion sign for the quat state): the findings
/// are read with B's quat row in place of A's, the rest of A's cells kept; a row B has not finished
/// leaves A's cells of it out (the state is the side B covers less of: 1 of 4 states, 3 of 4 actions).
#[test]
fn compare_reads_the_findings_with_a_variant_of_a_state_row_in_place() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, body: &str, shift: &str| variant_sweep(tmp.path(), name, body, "0.7", shift);
    let a = run("study", BODY, "0");
    let signed = BODY.replace(r#"["tangent", "matrix", "quat", "euler"]"#, r#"["quat"]"#) + "[env]\nquat_sign = \"sign_preserving\"\n";
    for (actions, left_out) in [(None, None), (Some(r#"["tangent", "matrix", "r6"]"#), Some("Left out, signed has not run them yet: quat→quat_plus."))] {
        let body = match actions {
            Some(a) => signed.replace(r#"["tangent", "matrix", "r6", "quat_plus"]"#, a),
            None => signed.clone(),
        };
        let _ = std::fs::remove_dir_all(tmp.path().join("signed"));
        let b = run("signed", &body, "0.2");
        let figures = tempfile::tempdir().unwrap();
        let out = lierl().args(["report", "--out"]).arg(figures.path()).arg("--compare").arg(&a).arg(&b).output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
        assert!(stderr(&out).contains("task direct, the paper's 6 findings on study with signed's quat states in its place:"), "{}", stderr(&out));
        let dir = figures.path().join("compare_study_vs_signed");
        let md = std::fs::read_to_string(dir.join("claims_direct_with_signed.md")).unwrap();
        assert!(md.starts_with("# study with signed's quat state runs in place of its own: the paper's findings"), "{md}");
        assert!(md.contains("with every run of its quat states replaced by signed's quat state runs"), "{md}");
        assert!(md.contains(r#"(`env.quat_sign: "continuous" → "sign_preserving"`)"#), "{md}");
        assert_eq!(md.contains("Left out"), left_out.is_some(), "{md}");
        if let Some(line) = left_out {
            assert!(md.contains(line), "{md}");
        }
        // The other states' cells are A's, kept: the 4 × 4 square is whole, or has the one hole B left.
        let row = md.lines().find(|l| l.starts_with("| The action representation matters more")).unwrap();
        assert_eq!(row.contains("1 of the 16 cells of its 4 × 4 square"), left_out.is_some(), "{row}");
        let compare = std::fs::read_to_string(dir.join("compare_study_vs_signed.md")).unwrap();
        assert!(compare.contains("## The paper's findings with signed's quat states in place of study's"), "{compare}");
    }
}

#[test]
fn compare_refuses_unknown_sweeps_and_sweeps_without_common_cells() {
    let (_tmp, results) = sweep("only", SMALL);
    let figures = tempfile::tempdir().unwrap();
    let out = report(&results, figures.path(), &["--compare", "only", "missing"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("no sweep \"missing\"") && stderr(&out).contains("only"), "{}", stderr(&out));
    let other = SMALL.replace("action_reprs = [\"tangent\", \"quat\"]", "action_reprs = [\"matrix\"]");
    let (_tmp2, results2) = sweep("disjoint", &other);
    let out = lierl().args(["report", "--out"]).arg(figures.path()).arg("--compare").arg(&results).arg(&results2).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("no cell"), "{}", stderr(&out));
}

/// The paper's metrics are the report's, from the evaluations: the average success over every row of
/// eval.csv and the last row's success and reward — not the worker's own copies in summary.csv.
#[test]
fn the_papers_metrics_are_computed_from_the_evaluations() {
    let (dir, results) = sweep("metrics", SMALL);
    let job = results.join("direct/quat/tangent/seed-0");
    let evals = read_csv(&job.join("eval.csv"));
    // A summary.csv whose final numbers disagree with eval.csv's last evaluation: not a result.
    let tampered = results.join("direct/quat/tangent/seed-1/summary.csv");
    let text = std::fs::read_to_string(&tampered).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let mut row: Vec<String> = text.lines().nth(1).unwrap().split(',').map(str::to_string).collect();
    for column in ["final_success_rate", "final_mean_reward"] {
        row[header.iter().position(|h| *h == column).unwrap()] = "0.123".into();
    }
    std::fs::write(&tampered, format!("{}\n{}\n", header.join(","), row.join(","))).unwrap();
    let figures = dir.path().join("figures");
    let out = report(&results, &figures, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("1 damaged") && stderr(&out).contains("summary.csv's final_success_rate 0.123"), "{}", stderr(&out));
    let jobs = read_csv(&figures.join("metrics/jobs.csv"));
    assert!(jobs.iter().all(|r| !(r["state_repr"] == "quat" && r["action_repr"] == "tangent" && r["seed"] == "1")), "the damaged job is not read");
    let reported = find(&jobs, &[("state_repr", "quat"), ("action_repr", "tangent"), ("seed", "0")]);
    let last = evals.last().unwrap();
    assert_eq!(num(reported, "final_success_rate"), num(last, "success_rate"));
    assert_eq!(num(reported, "final_mean_reward"), num(last, "mean_reward"));
    let mean = evals.iter().map(|r| num(r, "success_rate")).sum::<f64>() / evals.len() as f64;
    assert!((num(reported, "avg_success_rate") - mean).abs() < 1e-12);
}

/// A report removes what an earlier report wrote and it no longer writes (a task gone from the
/// results), says so, and leaves every file it never wrote; its list of files is the files it wrote.
#[test]
fn a_report_removes_its_own_stale_files_and_nothing_else() {
    let body = format!("{SMALL}[[tasks]]\nname = \"pickplace\"\ntotal_steps = 128\nseeds = 1\n");
    let (dir, results) = sweep("stale", &body);
    let figures = dir.path().join("figures");
    assert!(report(&results, &figures, &[]).status.success());
    let out_dir = figures.join("stale");
    let names = |d: &Path| -> std::collections::BTreeSet<String> { std::fs::read_dir(d).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect() };
    let pickplace: Vec<String> = names(&out_dir).into_iter().filter(|n| n.contains("pickplace")).collect();
    assert!(pickplace.iter().any(|n| n == "heatmap_pickplace_final_success_rate.png"), "{pickplace:?}");
    std::fs::write(out_dir.join("my_notes_pickplace.md"), "mine").unwrap();
    std::fs::write(figures.join("outside.txt"), "mine").unwrap();
    // The task's jobs go (its results moved elsewhere): its figures must not stand beside the new ones.
    std::fs::remove_dir_all(results.join("pickplace")).unwrap();
    let out = report(&results, &figures, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains(&format!("stale: removed {} file(s) an earlier report wrote", pickplace.len())), "{err}");
    let now = names(&out_dir);
    assert_eq!(now.iter().filter(|n| n.contains("pickplace")).cloned().collect::<Vec<_>>(), vec!["my_notes_pickplace.md".to_string()], "{now:?}");
    assert!(now.contains("heatmap_direct_final_success_rate.png") && figures.join("outside.txt").is_file());
    // The list names exactly the files this report wrote (stdout), and a third report removes nothing.
    let written: std::collections::BTreeSet<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| Path::new(l).parent() == Some(out_dir.as_path()))
        .map(|l| Path::new(l).file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let listed: std::collections::BTreeSet<String> =
        std::fs::read_to_string(out_dir.join(".lierl-report-files")).unwrap().lines().filter(|l| !l.starts_with('#')).map(str::to_string).collect();
    assert_eq!(listed, written);
    let again = report(&results, &figures, &[]);
    assert!(again.status.success() && !stderr(&again).contains("removed"), "{}", stderr(&again));
}
