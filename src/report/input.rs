//! The report's input: the sweeps under a results directory, every finished job's CSV files read with
//! polars (lazy scans with the columns' types from the finished rule's lists, a damaged file named), the
//! per-job rows the time table and the comparisons read, and the CPU each job ran on.

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use polars::prelude::*;

use super::*;
use crate::store;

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
pub(super) fn scan_csvs(paths: &[PathBuf]) -> Result<LazyFrame> {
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
pub(super) fn name_bad_file(error: PolarsError, paths: &[PathBuf]) -> anyhow::Error {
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

pub(super) fn eval_paths(dirs: &[PathBuf]) -> Vec<PathBuf> {
    dirs.iter().map(|d| d.join("eval.csv")).collect()
}

pub(super) fn eval_scan(dirs: &[PathBuf]) -> Result<LazyFrame> {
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

pub(super) fn job_rows(jobs: &DataFrame, dirs: &[PathBuf]) -> Result<Vec<JobRow>> {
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

pub(super) fn write_tables(df: &mut DataFrame, out: &Path, stem: &str) -> Result<Vec<PathBuf>> {
    let csv = out.join(format!("{stem}.csv"));
    CsvWriter::new(fs::File::create(&csv).with_context(|| format!("creating {}", csv.display()))?).finish(df)?;
    let parquet = out.join(format!("{stem}.parquet"));
    ParquetWriter::new(fs::File::create(&parquet).with_context(|| format!("creating {}", parquet.display()))?).finish(df)?;
    Ok(vec![csv, parquet])
}

pub(super) fn column_strings(df: &DataFrame, name: &str) -> Result<Vec<String>> {
    let s = df.column(name)?.cast(&DataType::String)?;
    Ok(s.str()?.iter().map(|v| v.unwrap_or_default().to_string()).collect())
}

pub(super) fn column_f64(df: &DataFrame, name: &str) -> Result<Vec<Option<f64>>> {
    let s = df.column(name)?.cast(&DataType::Float64)?;
    Ok(s.f64()?.to_vec())
}
