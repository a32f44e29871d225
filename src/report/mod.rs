//! `lierl report`: the paper's figures and tables from a results directory, at any time (also while
//! a sweep still runs: only jobs with a `DONE` marker are read).
//!
//! Reads every finished job's `summary.csv` and `eval.csv` with polars (one read per header over the results
//! layout) and writes, per sweep: the tidy per-job table; the per-cell aggregates over seeds, the
//! marginals and the probability of improvement (`aggregate`, on `stats`); the heatmaps
//! (`heatmap`); the time table (`timetable`); the learning curves (`curves`); the performance
//! profiles, optimality gaps and seed-count notes (`profiles`); and a Markdown summary. The paper's published numbers (`reference`) are drawn or tabulated beside ours. Two
//! sweeps of the same cells with a setting changed are compared by `compare` (`--compare A B`).
//! Each sweep's directory lists what the report wrote there (`REPORT_FILES`); the next report
//! removes the listed files it no longer writes, and nothing else.
//!
//! This file makes the report (its options, the headline, each sweep's and each variant's report, the
//! stale files); `input` reads the results (sweeps, polars reads, job rows, machines); `metrics` defines
//! the paper's three metrics per job.

mod aggregate;
pub mod claims;
pub mod compare;
mod curves;
pub mod decomposition;
pub mod diagnostics;
pub mod exact;
mod font;
mod heatmap;
pub mod index;
mod panel;
pub mod profiles;
pub mod reference;
pub mod stats;
pub mod vocabulary;
mod summary;
mod timetable;

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::store;

pub use aggregate::{Axis, Cells, Summary};
pub use curves::{Combination, Curves, EvalPoint, UnknownCombination};
/// How many curves a learning-curve figure can hold, a colour each (`--curves` takes no more).
pub const CURVE_COLOURS: usize = curves::PALETTE.len();
pub use heatmap::Heatmap;
pub use vocabulary::{Better, Metric, METRICS};
pub use stats::Bootstrap;
pub use timetable::TimeTable;

mod input;
mod metrics;

pub use input::*;
pub use metrics::*;

/// How the report is made: which learning curves to draw and how the bootstrap runs.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    pub curves: Vec<Combination>,
    pub bootstrap: Bootstrap,
    /// Also draw each cell's training diagnostics (`diagnostics`, from the jobs' train.csv).
    pub diagnostics: bool,
}

impl Default for ReportOptions {
    fn default() -> ReportOptions {
        ReportOptions { curves: Combination::paper_defaults(), bootstrap: Bootstrap::default(), diagnostics: false }
    }
}

/// What the report did for one sweep.
#[derive(Debug)]
pub struct SweepReport {
    pub name: String,
    pub scan: JobScan,
    pub files: Vec<PathBuf>,
    /// Things worth telling: figures left out and why.
    pub notes: Vec<String>,
    /// The results in a few lines for the terminal: per task the final success by action (over the
    /// states), and the findings' verdicts where claims were written.
    pub headline: Vec<String>,
}

/// "task direct, final success rate by action (mean over states and seeds): tangent 0.99 > … (1 seed
/// per cell)": the line a terminal shows first.
fn headline(cells: &Cells, task: &str, boot: &stats::Bootstrap) -> String {
    let m = METRICS.iter().position(|m| m.column == "final_success_rate").expect("a metric");
    if cells.is_diagonal(task) {
        // A diagonal: by pair, as the summary compares it.
        let mut by: Vec<(f64, String)> = cells
            .cell_keys(task)
            .into_iter()
            .filter_map(|(s, a)| Some((cells.cell(task, m, s, a, boot)?.mean, format!("{}→{}", aggregate::state_name(s), aggregate::action_name(a)))))
            .collect();
        by.sort_by(|x, y| y.0.total_cmp(&x.0));
        return format!(
            "task {task}, final success rate by pair (state→action, mean over seeds; each state ran one action): {}",
            by.iter().map(|(v, p)| format!("{p} {v:.2}")).collect::<Vec<_>>().join(" > ")
        );
    }
    let mut by: Vec<(f64, &str)> = cells
        .present(task, aggregate::Axis::Action)
        .into_iter()
        .filter_map(|a| Some((cells.marginal(task, m, aggregate::Axis::Action, a, boot)?.mean, aggregate::action_name(a))))
        .collect();
    by.sort_by(|x, y| y.0.total_cmp(&x.0));
    let per_cell = match cells.seed_range(task) {
        (1, 1) => "1 seed per cell".to_string(),
        (lo, hi) if lo == hi => format!("{lo} seeds per cell"),
        (lo, hi) => format!("{lo}–{hi} seeds per cell"),
    };
    format!(
        "task {task}, final success rate by action (mean over states and seeds, {per_cell}): {}",
        by.iter().map(|(v, a)| format!("{a} {v:.2}")).collect::<Vec<_>>().join(" > ")
    )
}

/// Write every table and figure for the sweeps under `input` into `out/<sweep>/`.
pub fn report(input: &Path, out: &Path, options: &ReportOptions) -> Result<Vec<SweepReport>> {
    if options.curves.len() > CURVE_COLOURS {
        bail!("{} curve combinations, and a figure tells at most {CURVE_COLOURS} apart by colour: draw them in two reports", options.curves.len());
    }
    let mut reports = Vec::new();
    for (name, dir) in find_sweeps_to_report(input)? {
        match store::load_sweep(&dir)? {
            Some(record) if !record.variants.is_empty() => reports.extend(report_variants(&name, &dir, &record, out, options)?),
            _ => reports.push(report_sweep(&name, &dir, out, options)?),
        }
    }
    Ok(reports)
}

/// A sweep whose grid has axes: each variant's report in OUT/<sweep>/<variant>/, as a sweep's own, then
/// each variant against the baseline (`compare`, per cell and pooled, Holm over each comparison's
/// cells × metrics) in OUT/<sweep>/compare_<baseline>_vs_<variant>/, and `variants.md`, the table of
/// the pooled differences. The last report returned is the sweep's: its headline holds the verdicts.
fn report_variants(name: &str, dir: &Path, record: &store::SweepRecord, out: &Path, options: &ReportOptions) -> Result<Vec<SweepReport>> {
    let mut reports = Vec::new();
    let present: Vec<&String> = record.variants.iter().filter(|v| dir.join(v).is_dir()).collect();
    for v in &present {
        reports.push(report_sweep(&format!("{name}/{v}"), &dir.join(v), out, options)?);
    }
    let target = out.join(name);
    fs::create_dir_all(&target).with_context(|| format!("creating {}", target.display()))?;
    let mut scan = JobScan::default();
    for r in &reports {
        scan.finished.extend(r.scan.finished.iter().cloned());
        scan.unfinished += r.scan.unfinished;
        scan.failed += r.scan.failed;
        scan.damaged.extend(r.scan.damaged.iter().cloned());
    }
    let mut sweep = SweepReport { name: name.into(), scan, files: Vec::new(), notes: Vec::new(), headline: Vec::new() };
    let base = record.baseline.clone().or_else(|| record.variants.first().cloned()).unwrap_or_default();
    let mut md = format!(
        "# {name}: each variant against the baseline\n\nWritten by `lierl report`. The baseline is `{base}`; each row is the \
         variant − the baseline, pooled over the cells both ran (the mean of the cells' differences, its 95 % t interval, the \
         exact permutation p-value Holm-corrected over that comparison's metrics; per cell in its `compare_*` folder). \
         The comparisons are not corrected for each other.\n\n| variant | settings that differ | task | {} | verdict |\n|---|---|---|{}---|\n",
        METRICS.iter().map(|m| m.title).collect::<Vec<_>>().join(" | "),
        "---|".repeat(METRICS.len())
    );
    if !present.iter().any(|v| **v == base) {
        sweep.notes.push(format!("the baseline variant {base} has no results yet; no comparison"));
    }
    for v in present.iter().filter(|v| ***v != base && present.iter().any(|w| **w == base)) {
        let comparison = match compare::compare((&base, &dir.join(&base)), (v, &dir.join(v)), &options.bootstrap) {
            Ok(c) => c,
            Err(e) => {
                sweep.notes.push(format!("{v} against {base}: not compared ({e})"));
                continue;
            }
        };
        let (files, _) = comparison.write(&target.join(comparison.stem()))?;
        sweep.files.extend(files);
        for (task, row) in &comparison.pooled {
            let verdict = compare::verdict(row, v);
            let cells: Vec<String> = row
                .iter()
                .map(|m| match m {
                    Some((d, p, _)) => format!("{:+.3} {} p {}", d.difference, compare::signed_interval(d), stats::p_text(*p, d.sampled, d.p_value)),
                    None => "n/a".into(),
                })
                .collect();
            md.push_str(&format!("| {v} | {} | {task} | {} | {verdict} |\n", comparison.settings.join("; "), cells.join(" | ")));
            sweep.headline.push(format!("task {task}, {v} against {base}: {verdict}"));
        }
    }
    let path = target.join("variants.md");
    fs::write(&path, md).with_context(|| format!("writing {}", path.display()))?;
    sweep.files.push(path);
    let pages: Vec<PathBuf> = reports.iter().flat_map(|r| r.files.iter().filter(|f| f.file_name().is_some_and(|n| n == index::INDEX)).cloned()).collect();
    let title = format!("{name}: {} variants, {}", present.len(), sweep.scan.describe());
    let listed: Vec<PathBuf> = pages.into_iter().chain(sweep.files.iter().cloned()).collect();
    sweep.files.push(index::write(&target, &title, &sweep.headline, &sweep.notes, &listed)?);
    if let Some(note) = removed_note(&target, &prune_stale(&target, &sweep.files)?) {
        sweep.notes.push(note);
    }
    reports.push(sweep);
    Ok(reports)
}

fn report_sweep(name: &str, dir: &Path, out: &Path, options: &ReportOptions) -> Result<SweepReport> {
    let scan = scan_jobs(dir)?;
    let mut report = SweepReport { name: name.into(), files: Vec::new(), notes: Vec::new(), headline: Vec::new(), scan };
    let dirs = &report.scan.finished;
    let Some(mut jobs) = jobs_table(dirs)? else {
        report.notes.push(format!("no finished jobs in {} yet; nothing to report", dir.display()));
        return Ok(report);
    };
    let target = out.join(name);
    fs::create_dir_all(&target).with_context(|| format!("creating {}", target.display()))?;
    let files = &mut report.files;
    files.extend(write_tables(&mut jobs, &target, "jobs")?);

    let rows = job_rows(&jobs, dirs)?;
    let boot = &options.bootstrap;
    let cells = Cells::new(&rows);
    cells.summarize_all(boot);
    files.extend(write_tables(&mut aggregate::cells_table(&cells, boot)?, &target, "cells")?);
    files.extend(write_tables(&mut aggregate::marginals_table(&cells, boot)?, &target, "marginals")?);
    files.extend(write_tables(&mut aggregate::improvement_table(&cells, boot)?, &target, "probability_of_improvement")?);
    files.extend(write_tables(&mut decomposition::table(&cells, boot)?, &target, "decomposition")?);
    let summary = target.join("summary.md");
    fs::write(&summary, summary::summary_markdown(name, &cells, boot, &format!("{name}: {}.", report.scan.describe())))
        .with_context(|| format!("writing {}", summary.display()))?;
    files.push(summary);
    // The paper's findings, where the task has a heatmap's worth of cells (several states and actions).
    for task in cells.tasks() {
        report.headline.push(headline(&cells, &task, boot));
        if claims::has_heatmap(&cells, &task) {
            let path = target.join(format!("claims_{task}.md"));
            let found = claims::claims(&cells, &task, boot);
            fs::write(&path, claims::markdown(name, &task, &cells, &found)).with_context(|| format!("writing {}", path.display()))?;
            report.headline.push(format!("task {task}, the paper's {} findings: {} ({})", found.len(), claims::tally(&found), path.display()));
            files.push(path);
        }
    }

    for task in cells.tasks() {
        let mut maps = Vec::new();
        for (m, metric) in METRICS.iter().enumerate() {
            let mut map = Heatmap::new(name, &task, *metric);
            for ((t, s, a), (_, n)) in &cells.values {
                if *t == task {
                    map.set(aggregate::state_name(*s), aggregate::action_name(*a), cells.cell(&task, m, *s, *a, boot), *n);
                }
            }
            // A diagonal's marginals would repeat its cells: none drawn.
            let axes = if cells.is_diagonal(&task) { Vec::new() } else { vec![Axis::Action, Axis::State] };
            for (axis, index) in axes.into_iter().flat_map(|ax| cells.present(&task, ax).into_iter().map(move |i| (ax, i))) {
                if let Some(summary) = cells.marginal(&task, m, axis, index, boot) {
                    match axis {
                        Axis::Action => map.set_action_marginal(axis.name(index), summary),
                        Axis::State => map.set_state_marginal(axis.name(index), summary),
                    }
                }
            }
            maps.push(map);
        }
        // Drawn side by side on every core of the CPU mask (a PNG, its filtering and compression mostly,
        // is the costliest figure to write).
        let drawings: Vec<(&Heatmap, PathBuf)> = maps
            .iter()
            .zip(METRICS.iter())
            .flat_map(|(map, metric)| ["png", "svg"].map(|ext| (map, target.join(format!("heatmap_{task}_{}.{ext}", metric.column)))))
            .collect();
        for (drawn, (_, path)) in stats::parallel_map(&drawings, |(map, path)| map.draw(path)).into_iter().zip(drawings.iter()) {
            drawn?;
            files.push(path.clone());
        }
        match TimeTable::new(&task, &rows) {
            Some(table) => files.extend(table.write(&target)?),
            None => report.notes.push(format!("task {task}: no run with the same state and action representation (or RM); no time table")),
        }
        files.extend(profiles::write(&cells, &task, name, boot, &target)?);
    }

    let evals = eval_points(dirs)?;
    for task in cells.tasks() {
        match Curves::new(name, &task, &options.curves, &evals, boot) {
            Some(curves) => files.extend(curves.write(&target)?),
            None => report.notes.push(format!(
                "task {task}: none of the curve combinations ({}) ran; no learning curves (choose others with --curves)",
                options.curves.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(", ")
            )),
        }
    }
    if options.diagnostics {
        let (drawn, note) = diagnostics::write(dirs, &target)?;
        report.files.extend(drawn);
        report.notes.extend(note);
    }
    let title = format!("{name}: {}", report.scan.describe());
    report.files.push(index::write(&target, &title, &report.headline, &report.notes, &report.files)?);
    if let Some(note) = removed_note(&target, &prune_stale(&target, &report.files)?) {
        report.notes.push(note);
    }
    Ok(report)
}

/// "removed N file(s) an earlier report wrote into DIR and this one did not: …", where any were.
pub fn removed_note(dir: &Path, removed: &[String]) -> Option<String> {
    (!removed.is_empty()).then(|| {
        format!(
            "removed {} file(s) an earlier report wrote into {} and this one did not (of tasks, figures or findings the results no longer have): {}",
            removed.len(),
            dir.display(),
            removed.join(", ")
        )
    })
}

/// The list, in each sweep's output directory, of the files `lierl report` wrote there last.
pub const REPORT_FILES: &str = ".lierl-report-files";

/// Removes from `target` the files the previous report listed in [`REPORT_FILES`] that this one
/// (`written`) did not write — a task gone from the results, a figure another option left out — so
/// that no stale figure stands beside the new ones; files it never wrote (a user's notes) stay.
/// Then lists this report's files. Returns the names removed. (A sweep's report and a comparison
/// each own their directory's list.)
pub fn prune_stale(target: &Path, written: &[PathBuf]) -> Result<Vec<String>> {
    let list = target.join(REPORT_FILES);
    let mut names: Vec<String> = written
        .iter()
        .filter(|p| p.parent() == Some(target))
        .filter_map(|p| p.file_name()?.to_str().map(str::to_string))
        .collect();
    names.sort();
    names.dedup();
    let mut removed = Vec::new();
    if let Ok(before) = fs::read_to_string(&list) {
        for old in before.lines().filter(|l| !l.starts_with('#') && !l.is_empty()) {
            // Only a plain name of this directory (never a path out of it), not written this time.
            let plain = !old.contains('/') && old != "." && old != ".." && old != REPORT_FILES;
            if plain && names.binary_search(&old.to_string()).is_err() && target.join(old).is_file() {
                fs::remove_file(target.join(old)).with_context(|| format!("removing the stale {}", target.join(old).display()))?;
                removed.push(old.to_string());
            }
        }
    }
    let text = format!("# The files `lierl report` wrote here last; the next report removes those it no longer writes.\n{}\n", names.join("\n"));
    fs::write(&list, text).with_context(|| format!("writing {}", list.display()))?;
    Ok(removed)
}
