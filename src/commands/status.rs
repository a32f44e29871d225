//! `lierl status`: per job of a grid or a results directory, done, running, damaged or not started.

use std::process::ExitCode;

use anyhow::Result;

use lierl::store::{self};

use super::*;
use crate::cli::*;

pub fn status(args: StatusArgs) -> Result<ExitCode, BadInput> {
    let mut grid = None;
    let input = if let Some(results) = args.results {
        results
    } else if args.input.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml")) {
        grid = Some(load_grid(&args.input, None)?);
        grid.as_ref().expect("just loaded").results.clone()
    } else {
        args.input
    };
    utf8_path("the results directory", &input)?;
    if args.finished {
        // What to keep of a sweep (e.g. to commit it): the sweep record and the finished job
        // directories, one path a line (checkpoints and other transient files are not listed).
        for (_, dir) in lierl::report::find_sweeps(&input).map_err(BadInput)? {
            for file in [store::SWEEP_FILE, "grid.toml"] {
                if dir.join(file).is_file() {
                    lierl::outln!("{}", dir.join(file).display());
                }
            }
            // Each finished job's files, not its folder: `git add -f` of a folder would take its saved
            // policies too (`store::result_files`), which stay out of git.
            for job in store::finished_job_dirs(&dir).map_err(|e| BadInput(e.into()))? {
                for file in store::result_files(&job).map_err(|e| BadInput(e.into()))? {
                    lierl::outln!("{}", file.display());
                }
            }
        }
        return Ok(ExitCode::SUCCESS);
    }
    let mut sweeps = Vec::new();
    for (name, dir) in lierl::report::find_sweeps(&input).map_err(BadInput)? {
        sweeps.push(lierl::status::sweep_status(&name, &dir).map_err(|e| BadInput(e.into()))?);
    }
    if args.json {
        lierl::outln!("{}", serde_json::to_string_pretty(&sweeps).expect("serialises"));
        return Ok(ExitCode::SUCCESS);
    }
    lierl::out!("{}", lierl::status::describe(&sweeps));
    // Asked of a grid: its jobs that have no directory yet are part of it too.
    if let Some(grid) = grid {
        let started = grid.jobs.iter().filter(|j| j.dir(&grid.results).join(store::JOB_FILE).is_file()).count();
        if started < grid.jobs.len() {
            lierl::outln!(
                "grid {}: {} of its {} jobs not started yet (`lierl run {}` starts them)",
                grid.path.display(),
                grid.jobs.len() - started,
                grid.jobs.len(),
                grid.path.display()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

