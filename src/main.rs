//! The `lierl` command line: `run`, `plan` and `report`. Errors are mapped to exit codes here only:
//! 0 success, 1 some jobs failed (or the sweep was interrupted), 2 bad input.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use lierl::grid::Grid;
use lierl::job::Job;
use lierl::progress::Progress;
use lierl::scheduler::{self, Launch};
use lierl::store::{self, JobState};

#[derive(Parser)]
#[command(name = "lierl", version, about = "Run and report orientation-representation RL sweeps")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run every job of a grid that is not finished yet (run it again to resume).
    Run(RunArgs),
    /// Show the expanded jobs and how many are done, partial or new.
    Plan(PlanArgs),
    /// Write tables and heatmaps from a results directory.
    Report(ReportArgs),
}

#[derive(Args)]
struct RunArgs {
    /// The grid file (TOML).
    grid: PathBuf,
    /// Results directory (default: the grid's `results`, else results/<name>).
    #[arg(long)]
    results: Option<PathBuf>,
    /// Number of parallel workers (default: ⌊cores / cores-per-worker⌋, at least 1).
    #[arg(long)]
    workers: Option<usize>,
    /// Cores pinned to each worker.
    #[arg(long, default_value_t = 2)]
    cores_per_worker: usize,
    /// How often a crashed job is started again before it counts as failed.
    #[arg(long, default_value_t = 1)]
    retries: u32,
    /// Stop starting new jobs after the first failure.
    #[arg(long, conflicts_with = "keep_going")]
    fail_fast: bool,
    /// Run every job even if some fail (the default).
    #[arg(long)]
    keep_going: bool,
    /// Per-job wall-clock limit in seconds.
    #[arg(long)]
    timeout: Option<u64>,
    /// Python interpreter for the worker (default: $LIERL_PYTHON, ./.venv/bin/python, $VIRTUAL_ENV, python3).
    #[arg(long)]
    python: Option<PathBuf>,
}

#[derive(Args)]
struct PlanArgs {
    grid: PathBuf,
    #[arg(long)]
    results: Option<PathBuf>,
}

#[derive(Args)]
struct ReportArgs {
    /// A sweep's results directory, a directory of sweeps, or a grid file (default: results).
    #[arg(default_value = "results")]
    input: PathBuf,
    /// Where the figures and tables go (one folder per sweep).
    #[arg(long, default_value = "figures")]
    out: PathBuf,
}

/// A failure that is the user's input, not a job: exit 2.
struct BadInput(anyhow::Error);

fn load_grid(path: &Path, results: Option<PathBuf>) -> Result<Grid, BadInput> {
    let mut grid = Grid::load(path).map_err(|e| BadInput(e.into()))?;
    if let Some(results) = results {
        grid.results = results;
    }
    Ok(grid)
}

fn classify(grid: &Grid) -> Result<Vec<(Job, JobState)>, BadInput> {
    let mut states = Vec::new();
    let mut conflicts = Vec::new();
    for job in &grid.jobs {
        match store::state_of(job, &grid.results) {
            Ok(state) => states.push((job.clone(), state)),
            Err(e) => conflicts.push(e.to_string()),
        }
    }
    if !conflicts.is_empty() {
        let n = conflicts.len();
        let shown: Vec<_> = conflicts.into_iter().take(5).collect();
        return Err(BadInput(anyhow::anyhow!("{n} job(s) cannot be run:\n  {}", shown.join("\n  "))));
    }
    Ok(states)
}

fn python(explicit: Option<PathBuf>) -> PathBuf {
    if let Some(p) = explicit.or_else(|| std::env::var_os("LIERL_PYTHON").map(PathBuf::from)) {
        return p;
    }
    let local = PathBuf::from(".venv/bin/python");
    if local.exists() {
        return local;
    }
    if let Some(venv) = std::env::var_os("VIRTUAL_ENV") {
        return PathBuf::from(venv).join("bin/python");
    }
    PathBuf::from("python3")
}

fn counts(states: &[(Job, JobState)]) -> (usize, usize, usize) {
    let done = states.iter().filter(|(_, s)| matches!(s, JobState::Done)).count();
    let partial = states.iter().filter(|(_, s)| matches!(s, JobState::Partial { .. })).count();
    (done, partial, states.len() - done - partial)
}

fn plan(args: PlanArgs) -> Result<ExitCode, BadInput> {
    let grid = load_grid(&args.grid, args.results)?;
    let states = classify(&grid)?;
    println!("{:<18} {:<10} {:<10} {:<10} {:>5} {:>10}  state", "job", "task", "state", "action", "seed", "steps");
    for (job, state) in &states {
        let state = match state {
            JobState::Done => "done".to_string(),
            JobState::Partial { failure: Some(f) } => format!("failed ({})", f.exit),
            JobState::Partial { failure: None } => "partial".to_string(),
            JobState::New => "new".to_string(),
        };
        println!("{:<18} {:<10} {:<10} {:<10} {:>5} {:>10}  {state}", job.job_id, job.task, job.state_repr, job.action_repr, job.seed, job.total_steps);
    }
    let (done, partial, new) = counts(&states);
    println!("sweep {}: {} jobs, {done} done, {partial} partial, {new} new; results in {}", grid.name, states.len(), grid.results.display());
    Ok(ExitCode::SUCCESS)
}

async fn run(args: RunArgs) -> Result<ExitCode, BadInput> {
    let grid = load_grid(&args.grid, args.results)?;
    let states = classify(&grid)?;
    let (done, partial, new) = counts(&states);
    let todo: Vec<Job> = states.into_iter().filter(|(_, s)| !matches!(s, JobState::Done)).map(|(j, _)| j).collect();
    eprintln!(
        "sweep {}: {} jobs, {done} done, {partial} partial, {new} new; results in {}",
        grid.name, grid.jobs.len(), grid.results.display()
    );
    store::write_sweep(&grid).map_err(|e| BadInput(e.into()))?;
    if todo.is_empty() {
        eprintln!("nothing to run");
        return Ok(ExitCode::SUCCESS);
    }
    let command = match &grid.worker.command {
        Some(c) if !c.is_empty() => c.clone(),
        _ => vec![python(args.python).to_string_lossy().into_owned(), "-m".into(), "lierl_worker".into(), "run".into()],
    };
    let slots = scheduler::core_slots(&scheduler::available_cores(), args.cores_per_worker, args.workers);
    let slots: Vec<_> = slots.into_iter().take(todo.len()).collect();
    eprintln!(
        "running {} job(s) on {} worker(s), cores {}",
        todo.len(),
        slots.len(),
        slots.iter().map(|s| format!("{s:?}")).collect::<Vec<_>>().join(" ")
    );
    let launch = Launch {
        command,
        workers: slots.len(),
        cores_per_worker: args.cores_per_worker,
        retries: args.retries,
        fail_fast: args.fail_fast,
        timeout: args.timeout.map(Duration::from_secs),
    };
    let progress = Progress::new(todo.len() as u64, slots.len());
    let total = todo.len();
    let work = scheduler::run(todo, grid.results.clone(), launch, slots, progress.clone());
    let outcomes = tokio::select! {
        outcomes = work => outcomes,
        _ = tokio::signal::ctrl_c() => {
            progress.finish();
            eprintln!("interrupted: running workers were stopped; run the same command again to resume");
            return Ok(ExitCode::from(130));
        }
    };
    progress.finish();
    let failed: Vec<_> = outcomes.iter().filter(|o| o.failure.is_some()).collect();
    let skipped = total - outcomes.len();
    eprintln!(
        "sweep {}: {} finished, {} failed{}",
        grid.name,
        outcomes.len() - failed.len(),
        failed.len(),
        if skipped > 0 { format!(", {skipped} not started (--fail-fast)") } else { String::new() }
    );
    for outcome in &failed {
        let f = outcome.failure.as_ref().expect("failed");
        eprintln!(
            "\njob {} ({}) failed: {} after {} attempt(s); logs in {}\n--- stderr tail ---\n{}\n-------------------",
            outcome.job.job_id,
            outcome.job.key(),
            f.exit,
            f.attempts,
            outcome.job.dir(&grid.results).display(),
            f.stderr_tail
        );
    }
    if failed.is_empty() && skipped == 0 {
        eprintln!("report: lierl report {}", grid.results.display());
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!("\nrun the same command again to retry what failed; finished jobs are kept");
        Ok(ExitCode::from(1))
    }
}

fn report(args: ReportArgs) -> Result<ExitCode, BadInput> {
    let input = if args.input.extension().is_some_and(|e| e == "toml") {
        load_grid(&args.input, None)?.results
    } else {
        args.input
    };
    let written = lierl::report::report(&input, &args.out).map_err(BadInput)?;
    for path in &written {
        println!("{}", path.display());
    }
    eprintln!("wrote {} file(s) under {}", written.len(), args.out.display());
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => tokio::runtime::Runtime::new()
            .context("starting the async runtime")
            .map_err(BadInput)
            .and_then(|rt| rt.block_on(run(args))),
        Command::Plan(args) => plan(args),
        Command::Report(args) => report(args),
    };
    match result {
        Ok(code) => code,
        Err(BadInput(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
