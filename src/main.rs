//! The `lierl` command line: `run`, `plan`, `status`, `report`, `completions`. Errors are mapped to
//! exit codes here only: 0 success, 1 some jobs failed (or the sweep was interrupted: 130), 2 bad
//! input (a bad grid file, a results directory in use or holding other settings).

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
#[command(
    name = "lierl",
    version,
    about = "Run and report orientation-representation RL sweeps",
    after_help = "Examples:\n  lierl run experiments/smoke.toml\n  lierl plan experiments/quick.toml\n  lierl status results/smoke\n  lierl report results/smoke --out figures\n\nExit codes: 0 success, 1 a job failed, 2 bad input, 130 interrupted."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run every job of a grid that is not finished yet (run it again to resume).
    #[command(after_help = "Example:\n  lierl run experiments/smoke.toml --workers 1\n\nRunning it again skips finished jobs and resumes the rest.")]
    Run(RunArgs),
    /// Show the expanded jobs, how many are done, partial or new, and the estimated cost.
    #[command(after_help = "Example:\n  lierl plan experiments/paper_direct.toml --json")]
    Plan(PlanArgs),
    /// Show what a results directory's jobs are doing: done, running, failed (with why), interrupted.
    #[command(after_help = "Example:\n  lierl status results/smoke")]
    Status(StatusArgs),
    /// Print shell completions (bash, zsh, fish, elvish, powershell).
    #[command(after_help = "Example:\n  lierl completions bash > ~/.local/share/bash-completion/completions/lierl")]
    Completions {
        shell: clap_complete::Shell,
    },
    /// Write tables, heatmaps, the time table and learning curves from a results directory.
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
    /// Move job directories whose settings changed under RESULTS/replaced/ and run the new settings.
    #[arg(long)]
    set_aside_changed: bool,
    /// Python interpreter for the worker (default: $LIERL_PYTHON, ./.venv/bin/python, $VIRTUAL_ENV, python3).
    #[arg(long)]
    python: Option<PathBuf>,
}

#[derive(Args)]
struct PlanArgs {
    grid: PathBuf,
    #[arg(long)]
    results: Option<PathBuf>,
    /// Workers to assume for the estimate (default: as `lierl run` would start).
    #[arg(long)]
    workers: Option<usize>,
    /// Cores per worker to assume for the estimate.
    #[arg(long, default_value_t = 2)]
    cores_per_worker: usize,
    /// Print the job table as JSON (for scripts).
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct StatusArgs {
    /// A sweep's results directory, a directory of sweeps, or a grid file (default: results).
    #[arg(default_value = "results")]
    input: PathBuf,
    /// Print as JSON (for scripts).
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ReportArgs {
    /// A sweep's results directory, a directory of sweeps, or a grid file (default: results).
    #[arg(default_value = "results")]
    input: PathBuf,
    /// Where the figures and tables go (one folder per sweep).
    #[arg(long, default_value = "figures")]
    out: PathBuf,
    /// Learning curves to draw, as STATE/ACTION (or one name for both), comma-separated
    /// (default: the paper's pick-and-place figure, tangent, matrix and quat_plus).
    #[arg(long, value_delimiter = ',', value_parser = parse_combination)]
    curves: Option<Vec<lierl::report::Combination>>,
    /// Bootstrap resamples for the 95 % confidence intervals.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..))]
    resamples: u32,
    /// Seed of the bootstrap (the same seed gives the same intervals).
    #[arg(long, default_value_t = 0)]
    bootstrap_seed: u64,
}

fn parse_combination(s: &str) -> Result<lierl::report::Combination, String> {
    s.parse()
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
    classify_or_set_aside(grid, false)
}

/// The state of every job; a job directory holding other settings is an error, or with
/// `set_aside` is moved under the results' `replaced/` folder (nothing is deleted) and run anew.
fn classify_or_set_aside(grid: &Grid, set_aside: bool) -> Result<Vec<(Job, JobState)>, BadInput> {
    let mut states = Vec::new();
    let mut conflicts = Vec::new();
    for job in &grid.jobs {
        match store::state_of(job, &grid.results) {
            Ok(state) => states.push((job.clone(), state)),
            Err(store::StoreError::Conflict { dir, found, .. }) if set_aside => {
                let target = grid.results.join("replaced").join(&found);
                std::fs::create_dir_all(target.parent().expect("has a parent")).map_err(|e| BadInput(e.into()))?;
                std::fs::rename(&dir, &target).map_err(|e| BadInput(anyhow::anyhow!("moving {} aside: {e}", dir.display())))?;
                eprintln!("set aside {} (other settings, id {found}) as {}", dir.display(), target.display());
                states.push((job.clone(), JobState::New));
            }
            Err(e) => conflicts.push(e.to_string()),
        }
    }
    if !conflicts.is_empty() {
        let n = conflicts.len();
        let shown: Vec<_> = conflicts.into_iter().take(5).collect();
        return Err(BadInput(anyhow::anyhow!(
            "{n} job(s) cannot be run:\n  {}\n(`lierl run --set-aside-changed` moves such directories under replaced/ and runs the new settings)",
            shown.join("\n  ")
        )));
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

fn state_name(state: &JobState) -> String {
    match state {
        JobState::Done => "done".to_string(),
        JobState::Partial { failure: Some(f) } => format!("failed ({})", f.exit),
        JobState::Partial { failure: None } => "partial".to_string(),
        JobState::New => "new".to_string(),
    }
}

fn plan(args: PlanArgs) -> Result<ExitCode, BadInput> {
    let grid = load_grid(&args.grid, args.results)?;
    let states = classify(&grid)?;
    if args.json {
        let jobs: Vec<_> = states
            .iter()
            .map(|(job, state)| serde_json::json!({"state": state_name(state), "dir": job.dir(&grid.results), "job": job}))
            .collect();
        let (done, partial, new) = counts(&states);
        let value = serde_json::json!({
            "sweep": grid.name, "results": grid.results, "done": done, "partial": partial, "new": new, "jobs": jobs,
        });
        println!("{}", serde_json::to_string_pretty(&value).expect("serialises"));
        return Ok(ExitCode::SUCCESS);
    }
    println!("{:<18} {:<10} {:<10} {:<10} {:>5} {:>10}  state", "job", "task", "state", "action", "seed", "steps");
    for (job, state) in &states {
        let state = state_name(state);
        println!("{:<18} {:<10} {:<10} {:<10} {:>5} {:>10}  {state}", job.job_id, job.task, job.state_repr, job.action_repr, job.seed, job.total_steps);
    }
    let (done, partial, new) = counts(&states);
    println!("sweep {}: {} jobs, {done} done, {partial} partial, {new} new; results in {}", grid.name, states.len(), grid.results.display());
    let finished = states.iter().filter(|(_, s)| matches!(s, JobState::Done)).map(|(j, _)| j);
    let rates = lierl::estimate::measured_rates(finished, &grid.results);
    let todo: Vec<&Job> = states.iter().filter(|(_, s)| !matches!(s, JobState::Done)).map(|(j, _)| j).collect();
    if !todo.is_empty() {
        let workers = scheduler::core_slots(&scheduler::available_cores(), args.cores_per_worker, args.workers).len();
        for line in lierl::estimate::describe(&todo, &rates, workers.min(todo.len())) {
            println!("{line}");
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn status(args: StatusArgs) -> Result<ExitCode, BadInput> {
    let input = if args.input.extension().is_some_and(|e| e == "toml") {
        load_grid(&args.input, None)?.results
    } else {
        args.input
    };
    let mut sweeps = Vec::new();
    for (name, dir) in lierl::report::find_sweeps(&input).map_err(BadInput)? {
        sweeps.push(lierl::status::sweep_status(&name, &dir).map_err(|e| BadInput(e.into()))?);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&sweeps).expect("serialises"));
        return Ok(ExitCode::SUCCESS);
    }
    for sweep in &sweeps {
        let running = match &sweep.locked_by {
            Some(h) => format!("; `lierl run` is running (pid {} on {}, since {})", h.pid, h.host, h.since),
            None => String::new(),
        };
        println!(
            "sweep {} in {}: {} done, {} running, {} failed, {} interrupted{running}",
            sweep.name, sweep.results.display(), sweep.done, sweep.running, sweep.failed, sweep.interrupted
        );
        for job in &sweep.jobs {
            match job.state {
                lierl::status::State::Running => {
                    let r = job.running.as_ref().expect("running");
                    println!("  running      {} [{}] pid {} on cores {:?} since {}", job.key, job.job_id, r.pid, r.cores, r.started);
                }
                lierl::status::State::Failed => {
                    let f = job.failure.as_ref().expect("failed");
                    let last = f.stderr_tail.lines().last().unwrap_or("");
                    println!("  failed       {} [{}]: {} after {} attempt(s): {last}", job.key, job.job_id, f.exit, f.attempts);
                }
                lierl::status::State::Interrupted => println!("  interrupted  {} [{}]", job.key, job.job_id),
                lierl::status::State::Done => {}
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

async fn run(args: RunArgs) -> Result<ExitCode, BadInput> {
    let grid = load_grid(&args.grid, args.results)?;
    // Held until this function returns; a second `lierl run` on the same results is refused.
    let _lock = store::lock(&grid.results).map_err(|e| BadInput(anyhow::anyhow!(e)))?;
    let states = classify_or_set_aside(&grid, args.set_aside_changed)?;
    let (done, partial, new) = counts(&states);
    let todo: Vec<Job> = states.into_iter().filter(|(_, s)| !matches!(s, JobState::Done)).map(|(j, _)| j).collect();
    eprintln!(
        "sweep {}: {} jobs, {done} done, {partial} partial, {new} new; results in {}",
        grid.name, grid.jobs.len(), grid.results.display()
    );
    let provenance = store::Provenance::here();
    store::write_sweep(&grid, &provenance).map_err(|e| BadInput(e.into()))?;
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
        provenance,
    };
    let progress = Progress::new(todo.len() as u64, slots.len());
    let total = todo.len();
    let children = scheduler::Children::default();
    let work = scheduler::run(todo, grid.results.clone(), launch, slots, progress.clone(), children.clone());
    let mut terminate = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .map_err(|e| BadInput(e.into()))?;
    let outcomes = tokio::select! {
        outcomes = work => outcomes,
        _ = tokio::signal::ctrl_c() => return Ok(interrupted(&children, &progress).await),
        _ = terminate.recv() => return Ok(interrupted(&children, &progress).await),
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
    let mut options = lierl::report::ReportOptions::default();
    if let Some(curves) = args.curves {
        options.curves = curves;
    }
    options.bootstrap.resamples = args.resamples as usize;
    options.bootstrap.seed = args.bootstrap_seed;
    let sweeps = lierl::report::report(&input, &args.out, &options).map_err(BadInput)?;
    let mut files = 0;
    for sweep in &sweeps {
        for path in &sweep.files {
            println!("{}", path.display());
        }
        files += sweep.files.len();
        eprintln!("{}: {}", sweep.name, sweep.scan.describe());
        for note in &sweep.notes {
            eprintln!("{}: {note}", sweep.name);
        }
    }
    eprintln!("wrote {files} file(s) under {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}

/// Ctrl-C or SIGTERM: stop the workers (their checkpoints stay), say how to resume.
async fn interrupted(children: &scheduler::Children, progress: &Progress) -> ExitCode {
    children.terminate(Duration::from_secs(5)).await;
    progress.finish();
    eprintln!("interrupted: the running workers were stopped; run the same command again to resume");
    ExitCode::from(130)
}

fn main() -> ExitCode {
    if std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty()) {
        console::set_colors_enabled(false);
        console::set_colors_enabled_stderr(false);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Status(args) => status(args),
        Command::Completions { shell } => {
            clap_complete::generate(shell, &mut <Cli as clap::CommandFactory>::command(), "lierl", &mut std::io::stdout());
            Ok(ExitCode::SUCCESS)
        }
        // One thread: the workers' parent-death signal is tied to the thread that spawned them.
        Command::Run(args) => tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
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
