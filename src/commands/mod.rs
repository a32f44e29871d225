//! The commands of `lierl` (one module each) and what they share: the failure that ends a command
//! (`BadInput`, mapped to an exit code by `main`), loading a grid with its flags applied, reading
//! the jobs' states, the async runtime.

pub mod cancel;
pub mod eval;
pub mod plan;
pub mod report;
pub mod run;
pub mod show;
pub mod status;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use lierl::grid::{Grid, SeedSelection};
use lierl::job::Job;
use lierl::store::{self, JobState};

/// A failure that ended the command (not a job's): exit 2 for bad input, 4 where its cause is the
/// environment (`lierl::exit::code_of` tells them apart).
pub struct BadInput(pub anyhow::Error);

/// A path lierl records (in sweep.json, job files, --json output) must be text: one that is not
/// UTF-8 is refused, naming it, before anything is written.
pub fn utf8_path(what: &str, path: &Path) -> Result<(), BadInput> {
    if path.to_str().is_none() {
        return Err(BadInput(anyhow::anyhow!(
            "{what} {} is not UTF-8 text, which lierl's records (sweep.json, job files, --json) cannot hold; rename it",
            path.display()
        )));
    }
    Ok(())
}

pub fn load_grid(path: &Path, results: Option<PathBuf>) -> Result<Grid, BadInput> {
    load_grid_with(path, results, &[])
}

/// [`load_grid`] with `--set` overrides.
pub fn load_grid_with(path: &Path, results: Option<PathBuf>, overrides: &[lierl::grid::Assignment]) -> Result<Grid, BadInput> {
    utf8_path("the grid file", path)?;
    if let Some(results) = &results {
        utf8_path("the results directory", results)?;
    }
    let mut grid = Grid::load_with(path, overrides).map_err(|e| BadInput(e.into()))?;
    if let Some(results) = results {
        grid.results = results;
    }
    Ok(grid)
}

/// Whether two paths name one directory ("r", "./r", "../x/r" from x, a symlink to it), also before
/// it exists: the deepest existing ancestor is resolved, the rest appended.
pub fn same_place(a: &Path, b: &Path) -> bool {
    fn resolved(path: &Path) -> Option<PathBuf> {
        let absolute = std::path::absolute(path).ok()?;
        let mut rest = Vec::new();
        let mut base = absolute.as_path();
        loop {
            if let Ok(real) = base.canonicalize() {
                return Some(rest.iter().rev().fold(real, |p, c| p.join(c)));
            }
            rest.push(base.file_name()?.to_owned());
            base = base.parent()?;
        }
    }
    a == b || resolved(a).is_some_and(|r| Some(r) == resolved(b))
}

/// A grid with `--set` and `--seeds` applied.
pub fn load_selected(
    path: &Path, results: Option<PathBuf>, seeds: Option<&SeedSelection>, overrides: &[lierl::grid::Assignment],
) -> Result<Grid, BadInput> {
    let mut grid = load_grid_with(path, results, overrides)?;
    if let Some(seeds) = seeds {
        grid.select_seeds(seeds).map_err(|e| BadInput(anyhow::anyhow!(e)))?;
    }
    Ok(grid)
}

/// The jobs' states, read only (`plan`).
pub fn classify(grid: &Grid) -> Result<Vec<(Job, JobState)>, BadInput> {
    store::classify(&grid.jobs, &grid.results, false, false).map_err(|e| BadInput(e.into()))
}

/// The jobs' states as `run` takes them, under its lock (restoring and setting aside, see
/// `store::classify`).
pub fn classify_to_run(grid: &Grid, set_aside: bool) -> Result<Vec<(Job, JobState)>, BadInput> {
    store::classify(&grid.jobs, &grid.results, set_aside, true).map_err(|e| BadInput(e.into()))
}


/// The finished jobs of the seeds `--seeds` left out: they measure rates too.
pub fn finished_of_other_seeds(grid: &Grid) -> Result<Vec<Job>, BadInput> {
    let states = store::classify(&grid.other_seeds, &grid.results, false, false).map_err(|e| BadInput(e.into()))?;
    Ok(states.into_iter().filter(|(_, s)| matches!(s, JobState::Done)).map(|(j, _)| j).collect())
}

pub fn counts(states: &[(Job, JobState)]) -> (usize, usize, usize) {
    let done = states.iter().filter(|(_, s)| matches!(s, JobState::Done)).count();
    let partial = states.iter().filter(|(_, s)| matches!(s, JobState::Partial { .. })).count();
    (done, partial, states.len() - done - partial)
}

pub fn state_name(state: &JobState) -> String {
    match state {
        JobState::Done => "done".to_string(),
        JobState::Partial { failure: Some(f) } => format!("failed ({})", f.exit),
        JobState::Partial { failure: None } => "partial".to_string(),
        JobState::New => "new".to_string(),
    }
}

/// The async runtime, on this thread only: the workers' parent-death signal is tied to the thread
/// that spawned them.
pub fn runtime() -> Result<tokio::runtime::Runtime, BadInput> {
    tokio::runtime::Builder::new_current_thread().enable_all().build().context("starting the async runtime").map_err(BadInput)
}

