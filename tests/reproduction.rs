//! The committed reproduction (REPRODUCTION.md, issue 9): `lierl report` on the per-job metrics
//! committed under experiments/results/ regenerates the figures and tables committed under figures/,
//! file for file and byte for byte, and no committed figure of those sweeps is left unexplained.

mod common;

use std::collections::BTreeSet;
use std::path::Path;

use common::*;

fn files(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .filter(|e| e.path().is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect()
}

#[test]
fn the_committed_figures_regenerate_from_the_committed_metrics() {
    let committed = repo().join("experiments/results");
    assert!(committed.is_dir(), "{} is missing: the reproduction's metrics are committed there", committed.display());
    let copy = tempfile::tempdir().unwrap();
    let results = committed_copy(copy.path(), &files_or_dirs(&committed));
    let out = tempfile::tempdir().unwrap();
    let report = lierl().arg("report").arg(&results).arg("--out").arg(out.path()).output().unwrap();
    assert!(report.status.success(), "{}", stderr(&report));
    let sweeps: Vec<String> = files_or_dirs(out.path());
    for sweep in ["quick_direct", "reduced_arm", "reduced_pickplace"] {
        assert!(sweeps.contains(&sweep.to_string()), "{sweep} was not reported: {sweeps:?}\n{}", stderr(&report));
    }
    for sweep in &sweeps {
        let made = out.path().join(sweep);
        let committed = repo().join("figures").join(sweep);
        let (new, old) = (files(&made), files(&committed));
        assert_eq!(new, old, "figures/{sweep} differs from what `lierl report experiments/results` writes");
        for name in &new {
            let (a, b) = (std::fs::read(made.join(name)).unwrap(), std::fs::read(committed.join(name)).unwrap());
            assert!(a == b, "figures/{sweep}/{name} is not what the committed metrics give: regenerate with \
                             `lierl report experiments/results --out figures`");
        }
    }
}

/// Every comparison committed under figures/ (`make figures`: the Makefile's COMPARISONS whose sweeps
/// have committed jobs; the precision comparison at least) is what `--compare` writes from the
/// committed metrics of both sweeps.
#[test]
fn the_committed_comparisons_regenerate_from_the_committed_metrics() {
    let mut pairs = Vec::new();
    for entry in std::fs::read_dir(repo().join("figures")).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if let Some((a, b)) = name.strip_prefix("compare_").and_then(|rest| rest.split_once("_vs_")) {
            pairs.push((name.clone(), a.to_string(), b.to_string()));
        }
    }
    assert!(
        pairs.iter().any(|(name, _, _)| name == "compare_study_direct_vs_precision_direct"),
        "figures/compare_study_direct_vs_precision_direct is missing: `make figures` writes it"
    );
    let makefile = std::fs::read_to_string(repo().join("Makefile")).unwrap();
    for (name, a, b) in pairs {
        assert!(makefile.contains(&format!("{a}:{b}")), "figures/{name} is not one of the Makefile's COMPARISONS: a stale folder?");
        let copy = tempfile::tempdir().unwrap();
        let results = committed_copy(copy.path(), &[a.clone(), b.clone()]);
        let out = tempfile::tempdir().unwrap();
        let done = lierl().arg("report").arg(&results).arg("--out").arg(out.path()).args(["--compare", &a, &b]).output().unwrap();
        assert!(done.status.success(), "{}", stderr(&done));
        let (made, committed) = (out.path().join(&name), repo().join("figures").join(&name));
        assert_eq!(files(&made), files(&committed));
        for file in files(&made) {
            assert!(
                std::fs::read(made.join(&file)).unwrap() == std::fs::read(committed.join(&file)).unwrap(),
                "figures/{name}/{file} is not what the committed metrics give: `make figures`"
            );
        }
    }
}

/// The committed part of `sweeps` under experiments/results, copied into `dir/results`: each sweep's
/// record and the finished jobs git holds (a study still running in this checkout has more, which git
/// ignores). Returns the copy's results directory.
fn committed_copy(dir: &Path, sweeps: &[String]) -> std::path::PathBuf {
    let committed = repo().join("experiments/results");
    let results = dir.join("results");
    for sweep in sweeps {
        let from = committed.join(sweep);
        for file in ["sweep.json", "grid.toml"] {
            if from.join(file).is_file() {
                std::fs::create_dir_all(results.join(sweep)).unwrap();
                std::fs::copy(from.join(file), results.join(sweep).join(file)).unwrap();
            }
        }
        for job in lierl::store::finished_job_dirs(&from).unwrap() {
            let rel = job.strip_prefix(repo()).unwrap().join("DONE");
            let tracked = std::process::Command::new("git").args(["ls-files", "--error-unmatch"]).arg(&rel).current_dir(repo()).output().unwrap();
            if !tracked.status.success() {
                continue;
            }
            let to = results.join(sweep).join(job.strip_prefix(&from).unwrap());
            std::fs::create_dir_all(&to).unwrap();
            for entry in std::fs::read_dir(&job).unwrap().flatten().filter(|e| e.path().is_file()) {
                std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
            }
        }
    }
    results
}

fn files_or_dirs(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

/// REPRODUCTION.md's study status (written by `make figures` through experiments/study_status.py)
/// says what is committed: "N of M jobs done" with N the committed finished jobs of study_direct and
/// M its grid's jobs, and the findings table exactly as the committed `claims_direct.md` has it.
#[test]
fn the_study_status_says_what_is_committed() {
    let committed = repo().join("experiments/results");
    let copy = tempfile::tempdir().unwrap();
    let results = committed_copy(copy.path(), &files_or_dirs(&committed));
    let done = lierl::store::finished_job_dirs(&results.join("study_direct")).unwrap().len();
    assert!(done > 0, "no committed study job under {}", results.display());
    let plan = lierl()
        .args(["plan", "experiments/study_direct.toml", "--json", "--results"])
        .arg(results.join("study_direct"))
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(plan.status.success(), "{}", stderr(&plan));
    let plan: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    assert_eq!(plan["done"].as_u64(), Some(done as u64), "lierl plan and the store agree on what is finished");
    let total = plan["jobs"].as_array().unwrap().len();
    let text = std::fs::read_to_string(repo().join("REPRODUCTION.md")).unwrap();
    let (begin, end) = ("<!-- study status: written by `make figures`", "<!-- end of the study status -->");
    let block = &text[text.find(begin).expect("REPRODUCTION.md has the study status block")..text.find(end).expect("… and its end")];
    let line = format!("**Status: {done} of {total} jobs done**");
    assert!(block.contains(&line), "REPRODUCTION.md should say {line:?}: run `make figures` after committing the study's jobs");
    let claims = std::fs::read_to_string(repo().join("figures/study_direct/claims_direct.md")).unwrap();
    let table: Vec<&str> = claims.lines().filter(|l| l.starts_with('|')).collect();
    assert_eq!(table.len(), 2 + 6, "the findings table: header, rule and the paper's 6 findings");
    assert!(block.contains(&table.join("\n")), "REPRODUCTION.md's findings table is not figures/study_direct/claims_direct.md's: `make figures`");
    // The opening page's verdict table has every finding with the table's two verdicts.
    let (vbegin, vend) = ("<!-- verdicts: written by `make figures`", "<!-- end of the verdicts -->");
    let opening = &text[text.find(vbegin).expect("REPRODUCTION.md opens with the verdicts")..text.find(vend).expect("… and their end")];
    assert!(text.find(vbegin).unwrap() < text.find(begin).unwrap(), "the verdicts come first");
    for row in &table[2..] {
        let cells: Vec<&str> = row.split(" | ").collect();
        let line = format!("{} | {} | {} |", cells[0], cells[2], cells[3]);
        assert!(opening.contains(&line), "the opening page lacks {line:?}: `make figures`");
    }
    // The prose reads each finding ("- **<finding>: <verdict>…") as the table's verdict has it.
    let prose = &text[text.find(end).unwrap()..];
    for row in &table[2..] {
        let cells: Vec<&str> = row.split(" | ").collect();
        let (finding, verdict) = (cells[0].trim_start_matches("| "), cells[2].trim_matches('*'));
        let bullet = prose.lines().find(|l| l.starts_with(&format!("- **{finding}: "))).unwrap_or_else(|| panic!("REPRODUCTION.md reads no finding {finding:?}"));
        assert!(bullet.starts_with(&format!("- **{finding}: {verdict}")), "REPRODUCTION.md reads {finding:?} otherwise than claims_direct.md ({verdict}): {bullet}");
    }
    // The marginal means: every task-A marginal of marginals.csv, its mean as the row's numbers.
    let marginals = std::fs::read_to_string(repo().join("figures/study_direct/marginals.csv")).unwrap();
    let header: Vec<&str> = marginals.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let (axis, repr, metric, mean) = (col("axis"), col("repr"), col("metric"), col("mean"));
    for fields in marginals.lines().skip(1).map(|l| l.split(',').collect::<Vec<_>>()).filter(|f| f[metric] == "final_success_rate") {
        let word = if fields[axis] == "action_repr" { "action, over states" } else { "state, over actions" };
        let row = block.lines().find(|l| l.starts_with(&format!("| {word} | {} |", fields[repr]))).unwrap_or_else(|| panic!("no {word} {} row", fields[repr]));
        let value: f64 = fields[mean].parse().unwrap();
        assert!(row.contains(&format!("| {value:.3} [")), "{row} should hold {value:.3}: `make figures`");
    }
}

/// How many finished jobs of `sweep` git holds (a study running in this checkout has more).
fn committed_done(sweep: &str) -> usize {
    committed_jobs(sweep).len()
}

/// The finished job directories of `sweep` whose DONE is committed.
fn committed_jobs(sweep: &str) -> Vec<std::path::PathBuf> {
    lierl::store::finished_job_dirs(&repo().join("experiments/results").join(sweep))
        .unwrap()
        .into_iter()
        .filter(|job| {
            let rel = job.strip_prefix(repo()).unwrap().join("DONE");
            std::process::Command::new("git").args(["ls-files", "--error-unmatch"]).arg(&rel).current_dir(repo()).output().unwrap().status.success()
        })
        .collect()
}

/// REPRODUCTION.md's generated block `name` (`make figures`, experiments/study_status.py).
fn block(name: &str) -> String {
    let text = std::fs::read_to_string(repo().join("REPRODUCTION.md")).unwrap();
    let (begin, end) = (format!("<!-- {name}: written by `make figures`"), format!("<!-- end of the {name} -->"));
    let (a, b) = (text.find(&begin).unwrap_or_else(|| panic!("REPRODUCTION.md has no {name} block")), text.find(&end).unwrap_or_else(|| panic!("… nor its end")));
    text[a..b].to_string()
}

/// REPRODUCTION.md's rel_scale block says what is committed of `study_direct_rel_scale` ("N of 126
/// `rel_scale` runs done", and that it is a mixed comparison until every action has run) and holds the
/// committed findings: the comparison's, with its runs in place of the study's, until every action has
/// run in `rel_scale`; from then on the sweep's own.
#[test]
fn the_box_bound_block_says_what_is_committed() {
    let sweep = "study_direct_rel_scale";
    let (done, block) = (committed_done(sweep), block("box-bound comparison"));
    if done == 0 {
        assert!(block.contains("Not run yet"), "{block}");
        return;
    }
    let line = format!("**{done} of 126 `rel_scale` runs done**");
    assert!(block.contains(&line), "REPRODUCTION.md should say {line:?}: run `make figures` after committing the rel_scale jobs");
    let actions: std::collections::BTreeSet<String> = committed_jobs(sweep)
        .iter()
        .map(|d| d.parent().unwrap().file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(block.contains("a mixed comparison"), actions.len() < 7, "{actions:?}: {block}");
    let claims = match actions.len() < 7 {
        true => format!("figures/compare_study_direct_vs_{sweep}/claims_direct_with_{sweep}.md"),
        false => format!("figures/{sweep}/claims_direct.md"),
    };
    assert!(block.contains(&format!("]({claims})")), "the box-bound block should link {claims}: {block}");
    let claims = std::fs::read_to_string(repo().join(&claims)).unwrap_or_else(|e| panic!("{claims}: {e}"));
    let table: Vec<&str> = claims.lines().filter(|l| l.starts_with('|')).collect();
    assert_eq!(table.len(), 2 + 6, "the findings table: header, rule and the paper's 6 findings");
    assert!(block.contains(&table.join("\n")), "REPRODUCTION.md's box-bound findings are not the committed comparison's: `make figures`");
}

/// REPRODUCTION.md's TD3 block says what is committed of `study_direct_td3` and holds each compared
/// cell's TD3 final success as the committed comparison has it.
#[test]
fn the_td3_block_says_what_is_committed() {
    let sweep = "study_direct_td3";
    let (done, block) = (committed_done(sweep), block("TD3 comparison"));
    if done == 0 {
        assert!(block.contains("Not run yet"), "{block}");
        return;
    }
    let line = format!("**{done} of 21 TD3 runs done**");
    assert!(block.contains(&line), "REPRODUCTION.md should say {line:?}: run `make figures` after committing the TD3 jobs");
    let csv = std::fs::read_to_string(repo().join(format!("figures/compare_study_direct_vs_{sweep}/compare_study_direct_vs_{sweep}.csv"))).unwrap();
    for fields in csv.lines().skip(1).map(|l| l.split(',').collect::<Vec<_>>()).filter(|f| f[3] == "final_success_rate" && f[1] != "all") {
        let td3: f64 = fields[7].parse().unwrap();
        let row = format!("| {} → {} | {} |", fields[1], fields[2], fields[5]);
        let line = block.lines().find(|l| l.starts_with(&row)).unwrap_or_else(|| panic!("no {row} row in {block}"));
        assert!(line.contains(&format!("| {td3:.3} |")), "{line} should hold TD3's {td3:.3}: `make figures`");
    }
}

/// The committed re-runs: the Intel Xeon time table's runs (`study_direct_time`) are the study's first 21
/// jobs again, with the same job ids, run on an otherwise idle machine of the kind that made them; and
/// `study_direct_time_avx2_rerun` runs two of the AMD EPYC table's jobs again on an EPYC. Each committed
/// re-run came from its job file to its original's numbers, every evaluation to the last digit; only the
/// seconds differ.
#[test]
fn the_time_tables_runs_re_ran_the_studys_jobs_to_the_same_numbers() {
    let copy = tempfile::tempdir().unwrap();
    let pairs = [("study_direct_time", "study_direct", true), ("study_direct_time_avx2_rerun", "study_direct_time_avx2", false)];
    let sweeps: Vec<String> = pairs.iter().flat_map(|(rerun, original, _)| [rerun.to_string(), original.to_string()]).collect();
    let results = committed_copy(copy.path(), &sweeps);
    let id = |dir: &Path| -> String {
        let job: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("job.json")).unwrap()).unwrap();
        job["job_id"].as_str().unwrap().to_string()
    };
    // eval.csv without its wall_seconds column (the last): the numbers a re-run must give again.
    let numbers = |dir: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        assert_eq!(header.last(), Some(&"wall_seconds"), "{}", dir.display());
        text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect()
    };
    for (rerun, original, required) in pairs {
        let originals: std::collections::HashMap<String, std::path::PathBuf> =
            lierl::store::finished_job_dirs(&results.join(original)).unwrap_or_default().into_iter().map(|d| (id(&d), d)).collect();
        let reruns = lierl::store::finished_job_dirs(&results.join(rerun)).unwrap_or_default();
        assert!(!required || !reruns.is_empty(), "no committed {rerun} job: its finished jobs are committed with {original}'s");
        for dir in &reruns {
            let job = id(dir);
            let twin = originals.get(&job).unwrap_or_else(|| panic!("{}: job {job} is not a finished {original} job", dir.display()));
            assert_eq!(numbers(dir), numbers(twin), "{} re-ran job {job} to other numbers than {}", dir.display(), twin.display());
        }
    }
    // REPRODUCTION.md's time tables are the committed ones of these runs and of their AVX2 twin's
    // (`study_direct_time_avx2`, the same jobs on an AMD EPYC), once that has committed runs.
    let text = std::fs::read_to_string(repo().join("REPRODUCTION.md")).unwrap();
    let (begin, end) = ("<!-- time table: written by `make figures`", "<!-- end of the time table -->");
    let block = &text[text.find(begin).expect("REPRODUCTION.md has the time table block")..text.find(end).expect("… and its end")];
    let twin_ran = repo().join("experiments/results/study_direct_time_avx2").is_dir()
        && !lierl::store::finished_job_dirs(&committed_copy(copy.path(), &["study_direct_time_avx2".to_string()]).join("study_direct_time_avx2"))
        .unwrap_or_default()
        .is_empty();
    for (sweep, expected) in [("study_direct_time", true), ("study_direct_time_avx2", twin_ran)] {
        let path = repo().join(format!("figures/{sweep}/time_table_direct.md"));
        assert_eq!(path.is_file(), expected, "{}: `make figures` writes it once {sweep} has committed runs, and only then", path.display());
        if expected {
            let md = std::fs::read_to_string(&path).unwrap();
            let table: Vec<&str> = md.lines().filter(|l| l.starts_with('|')).collect();
            assert!(table.len() > 2 && block.contains(&table.join("\n")), "REPRODUCTION.md's time table is not figures/{sweep}'s: `make figures`");
        }
    }
}
