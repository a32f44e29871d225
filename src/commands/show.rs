//! `lierl show`: a job's resolved settings as TOML, from a grid (with `--set`) or a job directory.

use std::process::ExitCode;

use anyhow::{anyhow, Context};

use lierl::job::Job;

use super::*;
use crate::cli::*;

pub fn show(args: ShowArgs) -> Result<ExitCode, BadInput> {
    let bad = |e: anyhow::Error| BadInput(e);
    if args.input.is_dir() {
        if !args.set.is_empty() || args.job.is_some() || args.all {
            return Err(bad(anyhow!("--set, --job and --all are for a grid file; {} is a job directory", args.input.display())));
        }
        let path = args.input.join(store::JOB_FILE);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("{} holds no job file ({}): give a job's directory or a grid file", args.input.display(), store::JOB_FILE))
            .map_err(bad)?;
        let value: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display())).map_err(bad)?;
        lierl::outln!("# {}", path.display());
        lierl::out!("{}", toml_text(&value).map_err(bad)?);
        return Ok(ExitCode::SUCCESS);
    }
    let grid = load_grid_with(&args.input, None, &args.set)?;
    let jobs: Vec<&Job> = match (&args.job, args.all) {
        (_, true) => grid.jobs.iter().collect(),
        (Some(key), _) => {
            let key = key.trim_matches('/');
            match grid.jobs.iter().find(|j| j.key() == key) {
                Some(job) => vec![job],
                None => {
                    let some: Vec<String> = grid.jobs.iter().take(3).map(Job::key).collect();
                    return Err(bad(anyhow!(
                        "--job {key}: no job of {} has that key (task/state/action/seed-N{}; for example {})",
                        grid.path.display(),
                        if grid.variants.is_empty() { "" } else { ", under its variant's folder" },
                        some.join(", ")
                    )));
                }
            }
        }
        (None, false) => vec![&grid.jobs[0]],
    };
    for (k, job) in jobs.iter().enumerate() {
        if k > 0 {
            lierl::outln!();
        }
        lierl::outln!("# job {} of {}: {} ({})", grid.jobs.iter().position(|j| j.job_id == job.job_id).map_or(0, |i| i + 1), grid.jobs.len(), job.label(), job.dir(&grid.results).display());
        let value = serde_json::to_value(job).expect("a job serialises");
        lierl::out!("{}", toml_text(&value).map_err(bad)?);
    }
    if !args.all && args.job.is_none() && grid.jobs.len() > 1 {
        lierl::errln!("({} jobs in all; `--job KEY` shows another, `--all` every one)", grid.jobs.len());
    }
    Ok(ExitCode::SUCCESS)
}

/// A job file's JSON as TOML (scalars first, then its tables, as a person reads it).
fn toml_text(value: &serde_json::Value) -> anyhow::Result<String> {
    let table: toml::Table = serde_json::from_value(value.clone()).context("the job file's values cannot be written as TOML")?;
    toml::to_string(&table).context("the job file's values cannot be written as TOML")
}
