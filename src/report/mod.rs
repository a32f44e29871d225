//! `lierl report`: the paper's figures and tables from a results directory, at any time (also while
//! a sweep still runs: only jobs with a `DONE` marker are read).
//!
//! Reads every finished job's `summary.csv` and `eval.csv` with polars (lazy scans over the results
//! layout) and writes, per sweep: the tidy per-job table; the per-cell aggregates over seeds, the
//! marginals and the probability of improvement (`aggregate`, on `stats`); the heatmaps
//! (`heatmap`); the time table (`timetable`); the learning curves (`curves`); the performance
//! profiles, optimality gaps and seed-count notes (`profiles`); and a Markdown summary. The paper's published numbers (`reference`) are drawn or tabulated beside ours. Two
//! sweeps of the same cells with a setting changed are compared by `compare` (`--compare A B`).
//! Each sweep's directory lists what the report wrote there (`REPORT_FILES`); the next report
//! removes the listed files it no longer writes, and nothing else.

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
use polars::prelude::*;

use crate::store;

pub use aggregate::{Axis, Cells, Summary};
pub use curves::{Combination, Curves, EvalPoint, UnknownCombination};
/// How many curves a learning-curve figure can hold, a colour each (`--curves` takes no more).
pub const CURVE_COLOURS: usize = curves::PALETTE.len();
pub use heatmap::Heatmap;
pub use vocabulary::{Better, Metric, METRICS};
pub use stats::Bootstrap;
pub use timetable::TimeTable;

/// The sweeps under `input`: the directory itself if it holds a sweep record, and its children that do.
pub fn find_sweeps(input: &Path) -> Result<Vec<(String, PathBuf)>> {
    if !input.is_dir() {
        bail!("{} is not a results directory (run `lierl run GRID.toml` first, or pass the sweep's results directory)", input.display());
    }
    let sweeps = store::sweeps_in(input)?;
    if sweeps.is_empty() {
        bail!("no sweep under {} (a sweep's results directory holds {})", input.display(), store::SWEEP_FILE);
    }
    Ok(sweeps)
}

/// [`find_sweeps`] for a report: each sweep's report goes to OUT/<name>, so two sweeps of one name
/// (a grid run again into another `--results`) are refused, with the fix.
pub fn find_sweeps_to_report(input: &Path) -> Result<Vec<(String, PathBuf)>> {
    let sweeps = find_sweeps(input)?;
    let mut by_name = sweeps.clone();
    by_name.sort();
    if let Some(pair) = by_name.windows(2).find(|w| w[0].0 == w[1].0) {
        bail!(
            "{} and {} are both sweep {:?}: their reports would overwrite each other; report them one at a time \
             (`lierl report DIR --out OUT`) or rename one sweep (its grid's `name`, then `lierl run`)",
            pair[0].1.display(),
            pair[1].1.display(),
            pair[0].0
        );
    }
    Ok(sweeps)
}

/// Columns whose type must not be left to per-file inference: a hex job id of only digits would read
/// as an integer, a metric that happens to be integral ("1") as Int64, and files would not concatenate.
/// The finished rule (`store::finished`) holds a finished job's files to these types, so one odd file
/// is a damaged job the report leaves out, not a report that fails.
use crate::store::{FLOAT_COLUMNS, INT_COLUMNS};

/// A CSV file's text, split into its header line and the rest (ending in a newline).
fn read_csv_parts(path: &Path) -> Result<(String, Vec<u8>)> {
    let bytes = fs::read(path).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    let split = bytes.iter().position(|&b| b == b'\n').unwrap_or(bytes.len());
    let header = String::from_utf8_lossy(&bytes[..split]).trim_end().to_string();
    let mut body = bytes.get(split + 1..).unwrap_or_default().to_vec();
    if !body.is_empty() && body.last() != Some(&b'\n') {
        body.push(b'\n'); // a file without a final newline must not glue its last row to the next file's first
    }
    Ok((header, body))
}

/// The types of the columns a CSV header names: given, not inferred (inference costs a pass over
/// each file, and per file it could disagree). Columns the worker does not write read as strings.
fn column_type(name: &str) -> DataType {
    if FLOAT_COLUMNS.contains(&name) {
        DataType::Float64
    } else if INT_COLUMNS.contains(&name) {
        DataType::Int64
    } else {
        DataType::String // job_id, sweep, task, state_repr, action_repr, and columns this version does not know
    }
}

fn header_schema(header: &str) -> SchemaRef {
    let fields = header.split(',').map(|name| Field::new(name.into(), column_type(name)));
    std::sync::Arc::new(Schema::from_iter(fields))
}

/// One lazy frame over many CSV files. Files with the same header are joined into one in-memory
/// CSV and scanned once: one polars plan for thousands of jobs, not one per file (which costs
/// ~0.3 ms of planning and thread hand-offs each), and the groups are concatenated.
fn scan_csvs(paths: &[PathBuf]) -> Result<LazyFrame> {
    let mut groups: Vec<(String, Vec<u8>)> = Vec::new();
    for p in paths {
        let (header, body) = read_csv_parts(p)?;
        let group = match groups.iter().position(|(h, _)| *h == header) {
            Some(i) => i,
            None => {
                groups.push((header.clone(), format!("{header}\n").into_bytes()));
                groups.len() - 1
            }
        };
        groups[group].1.extend_from_slice(&body);
    }
    // Headers of different metrics schemas (a column added in a later version) concatenate on the
    // union of their columns, in first-seen order; a file without a column has nulls there.
    let mut union: Vec<String> = Vec::new();
    for (header, _) in &groups {
        for name in header.split(',') {
            if !union.iter().any(|u| u == name) {
                union.push(name.to_string());
            }
        }
    }
    let frames = groups
        .into_iter()
        .map(|(header, text)| {
            let frame = LazyCsvReader::new_with_sources(ScanSources::Buffers(std::sync::Arc::from([text.into()])))
                .with_has_header(true)
                .with_schema(Some(header_schema(&header)))
                .finish()
                .map_err(|e| anyhow::anyhow!("scanning the CSV files with header {header:?}: {e}"))?;
            let present: Vec<&str> = header.split(',').collect();
            Ok(frame.select(
                union
                    .iter()
                    .map(|name| match present.contains(&name.as_str()) {
                        true => col(name.as_str()),
                        false => lit(NULL).cast(column_type(name)).alias(name.as_str()),
                    })
                    .collect::<Vec<_>>(),
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(concat(frames, UnionArgs::default())?)
}


/// The error of reading `paths` as one table, naming the first file that fails on its own (the
/// joined scan cannot say which file a bad value came from). Only runs once a joined read failed.
fn name_bad_file(error: PolarsError, paths: &[PathBuf]) -> anyhow::Error {
    for p in paths {
        let alone = read_csv_parts(p).and_then(|(header, _)| {
            Ok(LazyCsvReader::new(PlRefPath::new(p.to_string_lossy().as_ref()))
                .with_has_header(true)
                .with_schema(Some(header_schema(&header)))
                .finish()?
                .collect()?)
        });
        if let Err(e) = alone {
            return anyhow::anyhow!("reading {}: {e}\n(a damaged metrics file: delete its job directory and `lierl run` the grid again to redo that job)", p.display());
        }
    }
    anyhow::anyhow!("reading the metrics files: {error}")
}

/// What a sweep's results directory holds right now: only finished jobs are read, so a report can
/// be written while the sweep still runs.
#[derive(Debug, Default)]
pub struct JobScan {
    /// Finished job directories (a `DONE` holding the job's id, and its metrics files).
    pub finished: Vec<PathBuf>,
    /// Started but not finished: running, interrupted, or waiting for a retry.
    pub unfinished: usize,
    /// Not finished, with a `FAILED.json` beside them.
    pub failed: usize,
    /// A `DONE` beside metrics that are not sound (the directory and what is wrong): skipped.
    pub damaged: Vec<String>,
}

impl JobScan {
    pub fn skipped(&self) -> usize {
        self.unfinished + self.failed + self.damaged.len()
    }

    /// "read 10 finished job(s), skipped 2 (1 running or interrupted, 1 failed)".
    pub fn describe(&self) -> String {
        let mut text = format!("read {} finished job(s), skipped {}", self.finished.len(), self.skipped());
        if self.skipped() > 0 {
            text.push_str(&format!(" ({} running or interrupted, {} failed", self.unfinished, self.failed));
            if !self.damaged.is_empty() {
                text.push_str(&format!(
                    ", {} damaged: {}; `lierl run` the grid to redo them",
                    self.damaged.len(),
                    self.damaged.join("; ")
                ));
            }
            text.push(')');
        }
        text
    }
}

/// Walk a sweep's results directory for job directories (those with a job file or a `DONE`).
pub fn scan_jobs(sweep_dir: &Path) -> Result<JobScan> {
    let mut scan = JobScan::default();
    for dir in store::job_dirs(sweep_dir)? {
        if !dir.is_dir() {
            continue; // removed since it was listed
        }
        // As `store::state_of`: only a DONE holding the job's id counts (a stale DONE from other
        // settings does not); the worker writes it after its metrics, so those are complete.
        // The store's one rule (`store::finished`): DONE of this job, metrics sound and of this job.
        let state = match store::misplaced(&dir) {
            Some(problem) => store::Finished::Damaged(problem),
            None => store::finished(&dir),
        };
        if let store::Finished::Done(_) = state {
            scan.finished.push(dir);
        } else if let store::Finished::Damaged(problem) = state {
            scan.damaged.push(format!("{}: {problem}", dir.display()));
        } else if dir.join(store::FAILED_FILE).is_file() {
            scan.failed += 1;
        } else {
            scan.unfinished += 1;
        }
    }
    scan.finished.sort();
    Ok(scan)
}

/// One row per finished job: the grid columns, SPEC §5's metrics and the time split.
///
/// The paper's three metrics are defined here, from the job's evaluations (eval.csv, a row per
/// evaluation in the order they ran): the average success rate over all evaluations, and the
/// success rate and reward per step of the last one (the final policy). Each is the count it is
/// (successful episodes, steps short of the goal) divided once ([`exact::mean_of_counts`]), so runs
/// with the same counts tie to the bit, as the tests compare them. The worker's summary.csv
/// supplies the rest (the time split, the run's facts); its own `final_*` copies are not read.
pub fn jobs_table(dirs: &[PathBuf]) -> Result<Option<DataFrame>> {
    if dirs.is_empty() {
        return Ok(None);
    }
    let summary_paths: Vec<PathBuf> = dirs.iter().map(|d| d.join("summary.csv")).collect();
    let summaries = scan_csvs(&summary_paths)?;
    // Summed in the order of each eval.csv: a parallel group-by would sum in an order that depends
    // on the thread split and differ in the last digit from one run to the next (the committed
    // figures must regenerate byte for byte).
    let evals = eval_scan(dirs)?
        .select([col("job_id"), col("success_rate"), col("mean_reward")])
        .collect()
        .map_err(|e| name_bad_file(e, &eval_paths(dirs)))?;
    let (ids, rates, rewards) = (column_strings(&evals, "job_id")?, column_f64(&evals, "success_rate")?, column_f64(&evals, "mean_reward")?);
    struct Metrics {
        id: String,
        rates: Vec<f64>,
        last_rate: Option<f64>,
        last_reward: Option<f64>,
    }
    let mut per_job: Vec<Metrics> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    for ((id, rate), reward) in ids.into_iter().zip(rates).zip(rewards) {
        let k = *index.entry(id.clone()).or_insert_with(|| {
            per_job.push(Metrics { id, rates: Vec::new(), last_rate: None, last_reward: None });
            per_job.len() - 1
        });
        let m = &mut per_job[k];
        if let Some(rate) = rate {
            m.rates.push(rate);
        }
        (m.last_rate, m.last_reward) = (rate, reward);
    }
    // Where each job ran: the runs of one sweep can come from machines of different CPU kinds, whose
    // seconds do not compare and whose numbers differ in the last bits.
    // And the share of its cores it had (below 1: other work on them, so its seconds are longer).
    let cpu_of: HashMap<String, (Option<String>, Option<f64>)> = dirs
        .iter()
        .filter_map(|d| {
            let value: serde_json::Value = serde_json::from_str(&fs::read_to_string(d.join("result.json")).ok()?).ok()?;
            Some((value.get("job_id")?.as_str()?.to_string(), (crate::store::recorded_cpu(d, &value), crate::store::cpu_share(&value))))
        })
        .collect();
    let metrics = DataFrame::new_infer_height(vec![
        Column::new("job_id".into(), per_job.iter().map(|m| m.id.clone()).collect::<Vec<_>>()),
        Column::new("avg_success_rate".into(), per_job.iter().map(|m| exact::mean_of_counts(&m.rates)).collect::<Vec<_>>()),
        Column::new("eval_final_success_rate".into(), per_job.iter().map(|m| m.last_rate.map(exact::as_fraction)).collect::<Vec<_>>()),
        Column::new("eval_final_mean_reward".into(), per_job.iter().map(|m| m.last_reward.map(exact::as_fraction)).collect::<Vec<_>>()),
        Column::new("cpu_model".into(), per_job.iter().map(|m| cpu_of.get(&m.id).and_then(|c| c.0.clone())).collect::<Vec<_>>()),
        Column::new("cpu_share".into(), per_job.iter().map(|m| cpu_of.get(&m.id).and_then(|c| c.1).map(|s| (s * 1000.0).round() / 1000.0)).collect::<Vec<_>>()),
    ])?
    .lazy();
    let jobs = summaries
        .join(metrics, [col("job_id")], [col("job_id")], JoinArgs::new(JoinType::Left))
        // In place of the summary's copies (same position, so the table's columns keep their order).
        .with_columns([
            col("eval_final_success_rate").alias("final_success_rate"),
            col("eval_final_mean_reward").alias("final_mean_reward"),
        ])
        .drop(cols(["eval_final_success_rate", "eval_final_mean_reward"]))
        .sort(["task", "state_repr", "action_repr", "seed"], SortMultipleOptions::default())
        .collect()
        .map_err(|e| name_bad_file(e, &[summary_paths, eval_paths(dirs)].concat()))?;
    Ok(Some(jobs))
}

fn eval_paths(dirs: &[PathBuf]) -> Vec<PathBuf> {
    dirs.iter().map(|d| d.join("eval.csv")).collect()
}

fn eval_scan(dirs: &[PathBuf]) -> Result<LazyFrame> {
    scan_csvs(&eval_paths(dirs))
}

/// Every evaluation of the finished jobs, for the learning curves.
pub fn eval_points(dirs: &[PathBuf]) -> Result<Vec<EvalPoint>> {
    if dirs.is_empty() {
        return Ok(Vec::new());
    }
    let evals = eval_scan(dirs)?
        .select([col("task"), col("state_repr"), col("action_repr"), col("env_steps"), col("success_rate")])
        .collect()
        .map_err(|e| name_bad_file(e, &eval_paths(dirs)))?;
    let (task, state, action) = (column_strings(&evals, "task")?, column_strings(&evals, "state_repr")?, column_strings(&evals, "action_repr")?);
    let (steps, rate) = (column_f64(&evals, "env_steps")?, column_f64(&evals, "success_rate")?);
    Ok((0..evals.height())
        .filter_map(|i| {
            Some(EvalPoint {
                task: task[i].clone(),
                state: state[i].clone(),
                action: action[i].clone(),
                env_steps: steps[i]?,
                success_rate: rate[i]?,
            })
        })
        .collect())
}

/// The machine a job ran on, from its `result.json`.
#[derive(Debug, Clone)]
pub struct Machine {
    pub hostname: String,
    pub processor: String,
    /// The CPU's model name (`/proc/cpuinfo`); None in results from before the worker recorded it.
    pub cpu_model: Option<String>,
    /// The size of the job's CPU affinity set.
    pub cores: Option<usize>,
    /// The share of its cores the job had (`store::cpu_share`); None before the record.
    pub cpu_share: Option<f64>,
}

fn read_machine(dir: &Path) -> Option<Machine> {
    let value: serde_json::Value = serde_json::from_str(&fs::read_to_string(dir.join("result.json")).ok()?).ok()?;
    let machine = value.get("machine")?;
    let text = |k: &str| machine.get(k).and_then(|v| v.as_str()).unwrap_or("unknown").to_string();
    Some(Machine {
        hostname: text("hostname"),
        processor: text("processor"),
        cpu_model: crate::store::recorded_cpu(dir, &value),
        cores: machine.get("cpu_affinity").and_then(|v| v.as_array()).map(|a| a.len()),
        cpu_share: crate::store::cpu_share(&value),
    })
}

/// A finished job as the aggregates see it: its grid position, the heatmap metrics (in `METRICS`
/// order), its times and where it ran.
#[derive(Debug, Clone)]
pub struct JobRow {
    pub task: String,
    pub state: String,
    pub action: String,
    pub metrics: [Option<f64>; vocabulary::METRIC_COUNT],
    /// The run's seed: the same seed gives the same torch seed and the same training and evaluation
    /// goals in every cell, so runs of one seed in two cells are a pair (`aggregate::paired`).
    pub seed: Option<i64>,
    /// Per metric that is a success rate, the evaluation episodes it counts (`Metric::episodes`);
    /// None for the others, or where the job's files do not say.
    pub episodes: [Option<u64>; vocabulary::METRIC_COUNT],
    pub train_seconds: Option<f64>,
    pub rollout_seconds: Option<f64>,
    pub total_steps: Option<f64>,
    pub torch_threads: Option<f64>,
    pub machine: Option<Machine>,
}

fn optional_f64(df: &DataFrame, name: &str) -> Result<Vec<Option<f64>>> {
    if df.column(name).is_ok() {
        column_f64(df, name)
    } else {
        Ok(vec![None; df.height()])
    }
}

fn job_rows(jobs: &DataFrame, dirs: &[PathBuf]) -> Result<Vec<JobRow>> {
    let by_id: HashMap<String, &PathBuf> = dirs
        .iter()
        .filter_map(|d| Some((fs::read_to_string(d.join(store::DONE_FILE)).ok()?.trim().to_string(), d)))
        .collect();
    let ids = column_strings(jobs, "job_id")?;
    let (task, state, action) = (column_strings(jobs, "task")?, column_strings(jobs, "state_repr")?, column_strings(jobs, "action_repr")?);
    let metrics = METRICS.iter().map(|m| optional_f64(jobs, m.column)).collect::<Result<Vec<_>>>()?;
    let train = optional_f64(jobs, "train_seconds")?;
    let rollout = optional_f64(jobs, "rollout_seconds")?;
    let steps = optional_f64(jobs, "total_steps")?;
    let threads = optional_f64(jobs, "torch_threads")?;
    let evaluations = optional_f64(jobs, "evaluations")?;
    let seeds = optional_f64(jobs, "seed")?;
    // The episodes of one evaluation, from the job's own settings.
    let per_evaluation = |id: &str| -> Option<u64> {
        let job: serde_json::Value = serde_json::from_str(&fs::read_to_string(by_id.get(id)?.join("job.json")).ok()?).ok()?;
        job.get("eval")?.get("episodes")?.as_u64()
    };
    Ok((0..jobs.height())
        .map(|i| JobRow {
            task: task[i].clone(),
            state: state[i].clone(),
            action: action[i].clone(),
            metrics: std::array::from_fn(|m| metrics[m][i]),
            seed: seeds[i].map(|s| s as i64),
            episodes: std::array::from_fn(|m| {
                let per = per_evaluation(&ids[i])?;
                let episodes = match METRICS[m].episodes? {
                    vocabulary::Episodes::AllEvaluations => per * evaluations[i].filter(|e| *e >= 1.0)? as u64,
                    vocabulary::Episodes::LastEvaluation => per,
                };
                // Only where the rate is a whole count of them (else the files disagree: no count).
                let count = metrics[m][i]? * episodes as f64;
                ((count - count.round()).abs() < 1e-6).then_some(episodes)
            }),
            train_seconds: train[i],
            rollout_seconds: rollout[i],
            total_steps: steps[i],
            torch_threads: threads[i],
            machine: by_id.get(&ids[i]).and_then(|d| read_machine(d)),
        })
        .collect())
}

fn write_tables(df: &mut DataFrame, out: &Path, stem: &str) -> Result<Vec<PathBuf>> {
    let csv = out.join(format!("{stem}.csv"));
    CsvWriter::new(fs::File::create(&csv).with_context(|| format!("creating {}", csv.display()))?).finish(df)?;
    let parquet = out.join(format!("{stem}.parquet"));
    ParquetWriter::new(fs::File::create(&parquet).with_context(|| format!("creating {}", parquet.display()))?).finish(df)?;
    Ok(vec![csv, parquet])
}

fn column_strings(df: &DataFrame, name: &str) -> Result<Vec<String>> {
    let s = df.column(name)?.cast(&DataType::String)?;
    Ok(s.str()?.iter().map(|v| v.unwrap_or_default().to_string()).collect())
}

fn column_f64(df: &DataFrame, name: &str) -> Result<Vec<Option<f64>>> {
    let s = df.column(name)?.cast(&DataType::Float64)?;
    Ok(s.f64()?.to_vec())
}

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
