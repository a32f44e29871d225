//! `lierl report`: the report of every sweep under a results directory, or the comparison of two.

use std::process::ExitCode;

use anyhow::Result;


use super::*;
use crate::cli::*;

pub fn report(args: ReportArgs) -> Result<ExitCode, BadInput> {
    let input = if let Some(results) = args.results {
        results
    } else if args.input.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml")) {
        load_grid(&args.input, None)?.results
    } else {
        args.input
    };
    utf8_path("the results directory", &input)?;
    utf8_path("the output directory", &args.out)?;
    if args.out.exists() && !args.out.is_dir() {
        return Err(BadInput(anyhow::anyhow!(
            "--out {}: it is a file; give a directory for the figures (it is made if it does not exist)",
            args.out.display()
        )));
    }
    let mut options = lierl::report::ReportOptions::default();
    if let Some(curves) = args.curves {
        // A curve a colour: past the palette two curves would share one and the legend could not tell them apart.
        if curves.len() > lierl::report::CURVE_COLOURS {
            return Err(BadInput(anyhow::anyhow!(
                "--curves: {} combinations, and a figure tells at most {} apart by colour; draw them in two reports \
                 (`--out` another folder for the second)",
                curves.len(),
                lierl::report::CURVE_COLOURS
            )));
        }
        options.curves = curves;
    }
    options.bootstrap.resamples = args.resamples as usize;
    options.bootstrap.seed = args.bootstrap_seed;
    options.diagnostics = args.diagnostics;
    if let Some(names) = args.compare {
        let (a, b) = (
            lierl::report::compare::locate(&input, &names[0]).map_err(BadInput)?,
            lierl::report::compare::locate(&input, &names[1]).map_err(BadInput)?,
        );
        let comparison = lierl::report::compare::compare((&a.0, &a.1), (&b.0, &b.1), &options.bootstrap).map_err(BadInput)?;
        let dir = args.out.join(comparison.stem());
        let (files, removed) = comparison.write(&dir).map_err(BadInput)?;
        for path in &files {
            lierl::outln!("{}", path.display());
        }
        if let Some(note) = lierl::report::removed_note(&dir, &removed) {
            lierl::errln!("{note}");
        }
        for (task, row) in &comparison.pooled {
            lierl::errln!("task {task}, {} against {}: {}", comparison.b, comparison.a, lierl::report::compare::verdict(row, &comparison.b));
        }
        for s in &comparison.substituted {
            lierl::errln!(
                "task {}, the paper's {} findings on {} with {}'s {} in its place: {}",
                s.task,
                s.claims.len(),
                comparison.a,
                comparison.b,
                s.what(),
                s.counts()
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    let sweeps = lierl::report::report(&input, &args.out, &options).map_err(BadInput)?;
    let mut files = 0;
    for sweep in &sweeps {
        for path in &sweep.files {
            lierl::outln!("{}", path.display());
        }
        files += sweep.files.len();
        lierl::errln!("{}: {}", sweep.name, sweep.scan.describe());
        for note in &sweep.notes {
            lierl::errln!("{}: {note}", sweep.name);
        }
        for line in &sweep.headline {
            lierl::errln!("{}: {line}", sweep.name);
        }
    }
    lierl::errln!("wrote {files} file(s) under {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}

