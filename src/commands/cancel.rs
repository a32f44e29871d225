//! `lierl cancel`: ends a sweep's jobs on its backend (Slurm's scancel), keeping what finished.

use std::process::ExitCode;

use anyhow::Result;

use lierl::backend::{self};

use super::*;
use crate::cli::*;

pub fn cancel(args: CancelArgs) -> Result<ExitCode, BadInput> {
    let results = match (args.results, args.input) {
        (Some(results), _) => results,
        (None, Some(input)) if input.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml")) => load_grid(&input, None)?.results,
        (None, Some(input)) => input,
        (None, None) => return Err(BadInput(anyhow::anyhow!("give the grid file or the sweep's results directory (or --results DIR)"))),
    };
    if !results.is_dir() {
        return Err(BadInput(anyhow::anyhow!("{} is not a results directory: give the grid file or the sweep's results directory", results.display())));
    }
    let name = backend::of_results(&results);
    let cancelled = backend::create(name, &Default::default()).cancel(&results).map_err(BadInput)?;
    match cancelled {
        None => lierl::errln!("nothing to cancel: none of the sweep's {name} jobs is queued or running"),
        Some(what) => lierl::errln!("cancelled {what}; `lierl run` hands the unfinished jobs over again (checkpoints are kept)"),
    }
    Ok(ExitCode::SUCCESS)
}

