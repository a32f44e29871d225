//! The report's input: the sweeps under a results directory, every finished job's CSV files read with
//! polars (one read per header, the columns' types from the finished rule's lists, a damaged file named), the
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

/// One CSV text (a header line, then rows) parsed with the header's column types.
fn parse_csv(header: &str, text: Vec<u8>) -> PolarsResult<DataFrame> {
    CsvReadOptions::default()
        .with_has_header(true)
        .with_schema(Some(header_schema(header)))
        .into_reader_with_file_handle(std::io::Cursor::new(text))
        .finish()
}

/// One frame of many CSV files. Files with the same header are joined into one in-memory CSV and
/// parsed once: one polars read for thousands of jobs, not one per file, and the groups are stacked.
/// A file that does not parse is named ([`name_bad_file`]).
pub(super) fn read_csvs(paths: &[PathBuf]) -> Result<DataFrame> {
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
    // Headers of different metrics schemas (a column added in a later version) stack on the union
    // of their columns, in first-seen order; a file without a column has nulls there.
    let mut union: Vec<String> = Vec::new();
    for (header, _) in &groups {
        for name in header.split(',') {
            if !union.iter().any(|u| u == name) {
                union.push(name.to_string());
            }
        }
    }
    let mut all: Option<DataFrame> = None;
    for (header, text) in groups {
        let frame = parse_csv(&header, text).map_err(|e| name_bad_file(e, paths))?;
        let columns = union
            .iter()
            .map(|name| match frame.column(name) {
                Ok(column) => column.clone(),
                Err(_) => Column::full_null(name.as_str().into(), frame.height(), &column_type(name)),
            })
            .collect::<Vec<_>>();
        let frame = DataFrame::new_infer_height(columns)?;
        match all.as_mut() {
            None => all = Some(frame),
            Some(all) => {
                all.vstack_mut(&frame).map_err(|e| anyhow::anyhow!("stacking the CSV files with header {header:?}: {e}"))?;
            }
        }
    }
    Ok(all.unwrap_or_default())
}

/// The error of reading `paths` as one table, naming the first file that fails on its own (the
/// joined read cannot say which file a bad value came from). Only runs once a joined read failed.
fn name_bad_file(error: PolarsError, paths: &[PathBuf]) -> anyhow::Error {
    for p in paths {
        let alone = read_csv_parts(p).and_then(|(header, body)| {
            let text = [format!("{header}\n").into_bytes(), body].concat();
            Ok(parse_csv(&header, text)?)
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

/// Every evaluation of the finished jobs in `dirs`, the columns named.
pub(super) fn evaluations(dirs: &[PathBuf], columns: &[&str]) -> Result<DataFrame> {
    Ok(read_csvs(&eval_paths(dirs))?.select(columns.iter().copied())?)
}

/// Every evaluation of the finished jobs, for the learning curves.
pub fn eval_points(dirs: &[PathBuf]) -> Result<Vec<EvalPoint>> {
    if dirs.is_empty() {
        return Ok(Vec::new());
    }
    let evals = evaluations(dirs, &["task", "state_repr", "action_repr", "env_steps", "success_rate"])?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let path = dir.join(name);
        fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn files_of_two_headers_stack_on_the_union_of_their_columns_with_typed_nulls() {
        let dir = tempfile::tempdir().unwrap();
        let old = write(dir.path(), "old.csv", "job_id,env_steps,success_rate\n0123,6400,0.5\n0123,12800,1\n");
        // A later version's column, and no final newline: its last row must not glue to the next file's first.
        let new = write(dir.path(), "new.csv", "job_id,env_steps,success_rate,mean_reward\nabcd,6400,0.25,-0.5");
        let more = write(dir.path(), "more.csv", "job_id,env_steps,success_rate\n0456,6400,0\n");
        let frame = read_csvs(&[old, new, more]).unwrap();
        assert_eq!(frame.get_column_names().iter().map(|n| n.as_str()).collect::<Vec<_>>(), ["job_id", "env_steps", "success_rate", "mean_reward"]);
        // Typed by the finished rule's lists, not inferred: an id of digits stays a string, "1" a float.
        assert_eq!(frame.column("job_id").unwrap().dtype(), &DataType::String);
        assert_eq!(frame.column("env_steps").unwrap().dtype(), &DataType::Int64);
        assert_eq!(frame.column("mean_reward").unwrap().dtype(), &DataType::Float64);
        // Files of one header are read together, then the other header's rows.
        assert_eq!(column_strings(&frame, "job_id").unwrap(), ["0123", "0123", "0456", "abcd"]);
        assert_eq!(column_f64(&frame, "success_rate").unwrap(), [Some(0.5), Some(1.0), Some(0.0), Some(0.25)]);
        assert_eq!(column_f64(&frame, "mean_reward").unwrap(), [None, None, None, Some(-0.5)]);
    }

    #[test]
    fn a_value_that_does_not_parse_names_its_file_and_the_fix() {
        let dir = tempfile::tempdir().unwrap();
        let good = write(dir.path(), "good.csv", "job_id,env_steps,success_rate\na,6400,0.5\n");
        let bad = write(dir.path(), "bad.csv", "job_id,env_steps,success_rate\nb,6400,half\n");
        let error = read_csvs(&[good, bad.clone()]).unwrap_err().to_string();
        assert!(error.starts_with(&format!("reading {}:", bad.display())), "{error}");
        assert!(error.contains("delete its job directory"), "{error}");
    }
}
