//! `lierl report`: the paper's figures and tables from a results directory, at any time (also while
//! a sweep still runs: only jobs with a `DONE` marker are read).
//!
//! Reads every finished job's `summary.csv` and `eval.csv` with polars, writes the tidy per-job
//! table (CSV and Parquet), the per-cell aggregates over seeds, and the heatmaps (state × action,
//! per task and metric) with plotters.

mod heatmap;

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use polars::prelude::*;

use crate::store;

pub use heatmap::{Heatmap, Metric, METRICS};

/// The sweeps under `input`: the directory itself if it holds a sweep record, else its children that do.
pub fn find_sweeps(input: &Path) -> Result<Vec<(String, PathBuf)>> {
    if !input.is_dir() {
        bail!("{} is not a results directory (run `lierl run GRID.toml` first, or pass the sweep's results directory)", input.display());
    }
    if let Some(record) = store::read_sweep(input) {
        return Ok(vec![(record.name, input.to_owned())]);
    }
    let mut sweeps = Vec::new();
    for entry in fs::read_dir(input).with_context(|| format!("reading {}", input.display()))? {
        let path = entry?.path();
        if let Some(record) = store::read_sweep(&path) {
            sweeps.push((record.name, path));
        }
    }
    sweeps.sort();
    if sweeps.is_empty() {
        bail!("no sweep under {} (a sweep's results directory holds {})", input.display(), store::SWEEP_FILE);
    }
    Ok(sweeps)
}

fn scan_csvs(paths: &[PathBuf]) -> Result<LazyFrame> {
    let frames = paths
        .iter()
        .map(|p| {
            LazyCsvReader::new(PlRefPath::new(p.to_string_lossy().as_ref()))
                .with_has_header(true)
                .finish()
                .map_err(|e| anyhow::anyhow!("scanning {}: {e}", p.display()))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(concat(frames, UnionArgs::default())?)
}

/// One row per finished job: the grid columns, SPEC §5's metrics and the time split.
pub fn jobs_table(sweep_dir: &Path) -> Result<Option<DataFrame>> {
    let dirs = store::finished_job_dirs(sweep_dir)?;
    if dirs.is_empty() {
        return Ok(None);
    }
    let summaries = scan_csvs(&dirs.iter().map(|d| d.join("summary.csv")).collect::<Vec<_>>())?;
    let evals = scan_csvs(&dirs.iter().map(|d| d.join("eval.csv")).collect::<Vec<_>>())?;
    let average = evals
        .group_by([col("job_id")])
        .agg([col("success_rate").mean().alias("avg_success_rate")]);
    let jobs = summaries
        .join(average, [col("job_id")], [col("job_id")], JoinArgs::new(JoinType::Left))
        .sort(["task", "state_repr", "action_repr", "seed"], SortMultipleOptions::default())
        .collect()?;
    Ok(Some(jobs))
}

/// Mean over seeds of each metric per (task, state, action), with the seed count.
pub fn cells_table(jobs: &DataFrame) -> Result<DataFrame> {
    let mut aggs = vec![col("seed").count().alias("seeds")];
    for metric in METRICS {
        aggs.push(col(metric.column).mean().alias(metric.column));
    }
    Ok(jobs
        .clone()
        .lazy()
        .group_by([col("task"), col("state_repr"), col("action_repr")])
        .agg(aggs)
        .sort(["task", "state_repr", "action_repr"], SortMultipleOptions::default())
        .collect()?)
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

/// Write every table and figure for the sweeps under `input` into `out/<sweep>/`; returns the files.
pub fn report(input: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    for (name, dir) in find_sweeps(input)? {
        let Some(mut jobs) = jobs_table(&dir)? else {
            eprintln!("{name}: no finished jobs in {} yet; nothing to report", dir.display());
            continue;
        };
        let target = out.join(&name);
        fs::create_dir_all(&target).with_context(|| format!("creating {}", target.display()))?;
        written.extend(write_tables(&mut jobs, &target, "jobs")?);
        let mut cells = cells_table(&jobs)?;
        written.extend(write_tables(&mut cells, &target, "cells")?);

        let tasks = column_strings(&cells, "task")?;
        let states = column_strings(&cells, "state_repr")?;
        let actions = column_strings(&cells, "action_repr")?;
        let seeds = column_f64(&cells, "seeds")?;
        let mut task_names = tasks.clone();
        task_names.dedup();
        for metric in METRICS {
            let values = column_f64(&cells, metric.column)?;
            for task in &task_names {
                let mut map = Heatmap::new(&name, task, metric);
                for i in 0..tasks.len() {
                    if &tasks[i] == task {
                        map.set(&states[i], &actions[i], values[i], seeds[i].unwrap_or(0.0) as u64);
                    }
                }
                for ext in ["png", "svg"] {
                    let path = target.join(format!("heatmap_{task}_{}.{ext}", metric.column));
                    map.draw(&path)?;
                    written.push(path);
                }
            }
        }
    }
    Ok(written)
}
