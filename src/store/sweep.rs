//! A sweep's record (`sweep.json`: its name, grid, layout) and the checks that a results directory and
//! a name can be this sweep's.

use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::*;

/// A sweep name that cannot name a folder ([`check_sweep_name`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "name: {0:?} is not a sweep name: use letters, digits, '.', '_' and '-', starting with a letter or digit (at most \
     128 characters; it names a folder)"
)]
pub struct BadSweepName(pub String);

/// The sweep's own record in its results directory: its name and the grid file that made it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepRecord {
    pub name: String,
    pub grid: PathBuf,
    pub lierl_version: String,
    /// Where and from what the last `lierl run` ran (absent in records of older versions).
    #[serde(default)]
    pub provenance: Option<Provenance>,
    /// The grid's variants, each a folder of the sweep's directory, in the grid's order (absent for a
    /// grid without axes).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub variants: Vec<String>,
    /// The variant the report compares the others with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<String>,
    /// The last `lierl run`'s `--set` overrides, "PATH=VALUE" each.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub overrides: Vec<String>,
}

/// What a sweep's record says of its grid beyond its name: variants, baseline, overrides.
#[derive(Debug, Clone, Default)]
pub struct SweepLayout {
    pub variants: Vec<String>,
    pub baseline: Option<String>,
    pub overrides: Vec<String>,
}

/// The sweep's record in `results` (its name, grid file, provenance) and a copy of the grid's text.
pub fn write_sweep(
    results: &Path, name: &str, grid_path: &Path, grid_source: &str, provenance: &Provenance, layout: &SweepLayout,
) -> Result<(), StoreError> {
    fs::create_dir_all(results).map_err(io_err(results))?;
    let record = SweepRecord {
        name: name.to_string(),
        grid: grid_path.to_path_buf(),
        lierl_version: env!("CARGO_PKG_VERSION").into(),
        provenance: Some(provenance.clone()),
        variants: layout.variants.clone(),
        baseline: layout.baseline.clone(),
        overrides: layout.overrides.clone(),
    };
    let text = serde_json::to_string_pretty(&record).expect("a record serialises") + "\n";
    write_atomic(&results.join(SWEEP_FILE), text.as_bytes())?;
    write_atomic(&results.join("grid.toml"), grid_source.as_bytes())
}

/// The sweeps at `dir`: itself if it is a sweep's results directory, and the sweeps directly inside
/// it (a folder of sweeps, or a sweep with another's results in a subfolder), by name and directory,
/// sorted. Never deeper: a folder of other data is not walked.
pub fn sweeps_in(dir: &Path) -> Result<Vec<(String, PathBuf)>, StoreError> {
    let mut sweeps = Vec::new();
    if let Some(record) = load_sweep(dir)? {
        sweeps.push((record.name, dir.to_owned()));
    }
    for entry in fs::read_dir(dir).map_err(io_err(dir))? {
        let path = entry.map_err(io_err(dir))?.path();
        if let Some(record) = load_sweep(&path)? {
            sweeps.push((record.name, path));
        }
    }
    sweeps.sort();
    Ok(sweeps)
}

/// The sweep record of `dir`: None where there is none, an error naming the file where one is
/// there but is not a sweep record (so a damaged file is not mistaken for "no sweep here").
pub fn load_sweep(dir: &Path) -> Result<Option<SweepRecord>, StoreError> {
    let path = dir.join(SWEEP_FILE);
    let Ok(text) = fs::read_to_string(&path) else { return Ok(None) };
    let record: SweepRecord = serde_json::from_str(&text).map_err(|e| StoreError::SweepRecord { path: path.clone(), message: e.to_string() })?;
    // The name becomes a folder of the report's output: checked where it is read, too.
    check_sweep_name(&record.name).map_err(|error| StoreError::SweepName { path: path.clone(), error })?;
    Ok(Some(record))
}

/// Whether `results` can be the results directory of sweep `name`: a directory or nothing yet (it is
/// created), and not a folder of other sweeps (`lierl status DIR` would count their jobs in this
/// sweep). The error names the fix.
pub fn check_results_dir(results: &Path, name: &str) -> Result<(), StoreError> {
    results_dir_problem(results, name)?.map_or(Ok(()), |problem| Err(StoreError::NotItsResults(problem)))
}

/// Why `results` cannot be sweep `name`'s results directory, if it cannot ([`check_results_dir`]).
fn results_dir_problem(results: &Path, name: &str) -> Result<Option<String>, StoreError> {
    if results.exists() && !results.is_dir() {
        return Ok(Some(format!("the results directory {} is a file, not a directory: give the sweep another `results` (or --results DIR)", results.display())));
    }
    if results.join(SWEEP_FILE).is_file() {
        // The sweep's own directory, or another sweep's: its record names which.
        return match load_sweep(results)? {
            Some(record) if record.name != name => Ok(Some(format!(
                "{} holds the results of sweep {:?} (its {SWEEP_FILE}), not of {name:?}: a sweep's results directory is \
                 its own; give this grid another `results` (or --results {}), or, if it is that sweep renamed, put the new \
                 name into {} too",
                results.display(),
                record.name,
                results.with_file_name(name).display(),
                results.join(SWEEP_FILE).display()
            ))),
            _ => Ok(None),
        };
    }
    // Inside another sweep's directory a sweep of its own is kept apart (its sweep.json), but one
    // whose directory already holds that sweep's jobs (its task folder, say) would count them as its own.
    let holds_jobs = results.is_dir() && job_dirs(results).is_ok_and(|dirs| !dirs.is_empty());
    if let (true, Ok(absolute)) = (holds_jobs, std::path::absolute(results)) {
        if let Some(outer) = absolute.ancestors().skip(1).find(|a| a.join(SWEEP_FILE).is_file()) {
            let other = load_sweep(outer).ok().flatten().map_or_else(|| "another sweep".to_string(), |r| format!("sweep {:?}", r.name));
            return Ok(Some(format!(
                "{} is inside the results directory of {other} ({}) and holds that sweep's jobs, which this sweep would \
                 count as its own; give this grid a `results` of its own (e.g. {})",
                results.display(),
                outer.display(),
                outer.with_file_name(name).display()
            )));
        }
    }
    let mut others: Vec<String> = fs::read_dir(results)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().join(SWEEP_FILE).is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    if !others.is_empty() {
        others.sort();
        return Ok(Some(format!(
            "{} is a folder of other sweeps' results ({}): a sweep's results directory is its own; use --results {}",
            results.display(),
            others.join(", "),
            results.join(name).display()
        )));
    }
    Ok(None)
}

/// A sweep's name is one path component of a safe character set: letters, digits, `.`, `_` and
/// `-`, starting with a letter or digit, at most 128 characters (so never `..`, never a path).
pub fn check_sweep_name(name: &str) -> Result<(), BadSweepName> {
    let ok = !name.is_empty()
        && name.len() <= 128
        && name.chars().next().is_some_and(|c| c.is_ascii_alphanumeric())
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(BadSweepName(name.to_string()))
    }
}
