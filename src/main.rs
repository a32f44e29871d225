//! The `lierl` command line: `run`, `plan`, `status`, `report`, `completions`. Errors are mapped to
//! exit codes here only, by kind (`lierl::exit`): 0 success, 1 some jobs failed, 2 bad input (a bad
//! grid file, a results directory in use or holding other settings), 3 the time budget (`run
//! --time-budget`) ended before every job had run, 4 the environment failed (a cluster command, the
//! disk, permissions), 130 interrupted.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::builder::TypedValueParser as _;
use clap::{Args, Parser, Subcommand};

use lierl::backend::{self, local, Ended, Launch};
use lierl::grid::{Grid, SeedSelection};
use lierl::job::Job;
use lierl::store::{self, JobState};

#[derive(Parser)]
#[command(
    name = "lierl",
    version,
    about = "Run and report orientation-representation RL sweeps",
    after_help = "Examples:\n  lierl run experiments/smoke.toml\n  lierl plan experiments/quick.toml\n  lierl status results/smoke\n  lierl report results/smoke --out figures\n\nExit codes: 0 success, 1 a job failed, 2 bad input, 3 time budget used up (jobs left), 4 the environment failed (a cluster command, the disk, permissions), 130 interrupted."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run every job of a grid that is not finished yet (run it again to resume).
    #[command(after_help = "Examples:\n  lierl run experiments/smoke.toml --workers 1\n  lierl run experiments/study_direct.toml --seeds 0-2          # only seeds 0, 1 and 2\n  lierl run experiments/quick.toml experiments/smoke.toml       # a queue: one grid after the other\n  lierl run experiments/study_direct.toml --time-budget 2h30m   # start only what fits, stop at the end\n\nRunning it again skips finished jobs and resumes the rest.")]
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
    /// Print the job file's schema: every field with its type and allowed values (JSON, or the
    /// Markdown table of docs/protocol.md).
    #[command(after_help = "Example:\n  lierl schema > python_workers/lierl_worker/job_schema.json")]
    Schema {
        /// The Markdown table instead of JSON.
        #[arg(long)]
        markdown: bool,
    },
    /// Cancel the sweep's Slurm array tasks that are still queued or running (finished jobs stay).
    #[command(after_help = "Example:\n  lierl cancel experiments/paper_direct.toml\n\n`lierl run --backend slurm` later submits what is not finished; checkpoints are kept.")]
    Cancel(CancelArgs),
}

#[derive(Args)]
struct RunArgs {
    /// The grid file (TOML); several run one after another, as one queue (each grid's jobs in its
    /// order, the next grid when they have ended).
    #[arg(required = true, num_args = 1..)]
    grids: Vec<PathBuf>,
    /// Results directory (default: the grid's `results`, else results/<name>; one grid only).
    #[arg(long)]
    results: Option<PathBuf>,
    /// Run only the jobs of these seeds: 3, 0-2 or 0,2,4 (the others are left as they are).
    #[arg(long, value_name = "SEEDS")]
    seeds: Option<SeedSelection>,
    /// Number of parallel workers (default: ⌊cores / cores-per-worker⌋, at least 1).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    workers: Option<usize>,
    /// Cores pinned to each worker (torch threads follow); one uses this kind of machine best.
    #[arg(long, default_value_t = local::DEFAULT_CORES_PER_WORKER, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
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
    /// Per-job wall-clock limit in seconds (at most a year).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=31_622_400))]
    timeout: Option<u64>,
    /// Run for at most this long (2h30m, 90m, 45s, 1.5h; a bare number is seconds), the whole queue:
    /// a job starts only while its estimated time fits what is left (the rate measured on this CPU,
    /// as `lierl plan` shows it), and at the end the running workers are stopped, keeping their
    /// checkpoints. Exit code 3 if jobs are left: the same command continues. Local backend only.
    #[arg(long, value_name = "DURATION", value_parser = parse_duration)]
    time_budget: Option<Duration>,
    /// Move job directories whose settings changed under RESULTS/replaced/ and run the new settings.
    #[arg(long)]
    set_aside_changed: bool,
    /// Python interpreter for the worker (default: $LIERL_PYTHON, ./.venv/bin/python, $VIRTUAL_ENV, python3).
    #[arg(long)]
    python: Option<PathBuf>,
    /// Where the jobs run: this machine, or Slurm job arrays (default: the grid's [backend] name, else local).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(backend::NAMES)
        .map(|name| name.parse::<backend::Kind>().expect("one of the names")))]
    backend: Option<backend::Kind>,
    /// Follow the sweep until its jobs have ended, with the same progress display on every backend
    /// (the local backend always does; without it Slurm's returns once the arrays are submitted).
    #[arg(long)]
    wait: bool,
    /// Start nothing: show the jobs this command would run, how many are done, partial or new, and
    /// their estimate, as `lierl plan` with the same grids, results, seeds, workers and cores does.
    #[arg(long, short = 'n')]
    dry_run: bool,
}

#[derive(Args)]
struct CancelArgs {
    /// The grid file, or the sweep's results directory.
    input: Option<PathBuf>,
    /// The sweep's results directory (as for `run`, `plan`, `status` and `report`).
    #[arg(long)]
    results: Option<PathBuf>,
}

#[derive(Args)]
struct PlanArgs {
    /// The grid file (TOML); several are planned as `lierl run` would run them, one after another.
    #[arg(required = true, num_args = 1..)]
    grids: Vec<PathBuf>,
    #[arg(long)]
    results: Option<PathBuf>,
    /// Only the jobs of these seeds, as `lierl run --seeds` would run them: 3, 0-2 or 0,2,4.
    #[arg(long, value_name = "SEEDS")]
    seeds: Option<SeedSelection>,
    /// Workers to assume for the estimate (default: as `lierl run` would start).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    workers: Option<usize>,
    /// Cores per worker to assume for the estimate.
    #[arg(long, default_value_t = local::DEFAULT_CORES_PER_WORKER, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    cores_per_worker: usize,
    /// Print the job table as JSON (for scripts).
    #[arg(long)]
    json: bool,
    /// List every job (by default a grid of more than 24 jobs lists the unfinished ones it runs first).
    #[arg(long, conflicts_with = "json")]
    jobs: bool,
    /// Measure before estimating: one short run (three training calls) of each kind of job left
    /// (task, action, algorithm, precision, batch) with the real worker on this machine, in a
    /// temporary directory; the sweep's results are not touched.
    #[arg(long, conflicts_with = "json")]
    calibrate: bool,
}

#[derive(Args)]
struct StatusArgs {
    /// A sweep's results directory, a directory of sweeps, or a grid file (default: results).
    #[arg(default_value = "results")]
    input: PathBuf,
    /// The results directory (as for `run` and `plan`; overrides INPUT).
    #[arg(long)]
    results: Option<PathBuf>,
    /// Print as JSON (for scripts).
    #[arg(long)]
    json: bool,
    /// Only list what a finished result consists of: each sweep's record and its finished job
    /// directories, one path a line (`git add $(lierl status RESULTS --finished)` keeps a sweep's
    /// results without its checkpoints or unfinished jobs).
    #[arg(long, conflicts_with = "json")]
    finished: bool,
}

#[derive(Args)]
struct ReportArgs {
    /// A sweep's results directory, a directory of sweeps, or a grid file (default: results).
    #[arg(default_value = "results")]
    input: PathBuf,
    /// The results directory (as for `run` and `plan`; overrides INPUT).
    #[arg(long)]
    results: Option<PathBuf>,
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
    /// Compare two sweeps cell by cell instead (sweep names under INPUT, or sweep results
    /// directories): B − A per cell and pooled, with intervals, corrected p-values and a verdict;
    /// writes OUT/compare_A_vs_B/.
    #[arg(long, num_args = 2, value_names = ["A", "B"])]
    compare: Option<Vec<String>>,
}

/// The longest duration a flag takes.
const MAX_DURATION_DAYS: f64 = 366.0;

/// "2h30m", "90m", "45s", "1.5h", "5400" (seconds): a positive duration, at most a year.
fn parse_duration(text: &str) -> Result<Duration, String> {
    let usage = "write it as 2h30m, 90m, 45s or 1.5h (a bare number is seconds)";
    let t = text.trim().to_ascii_lowercase();
    if t.is_empty() {
        return Err(format!("an empty duration: {usage}"));
    }
    let mut seconds = 0.0;
    let mut rest = t.as_str();
    while !rest.is_empty() {
        let number_end = rest.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(rest.len());
        let (number, after) = rest.split_at(number_end);
        let value: f64 = number.parse().map_err(|_| format!("{text:?} is not a duration: {usage}"))?;
        let unit_end = after.find(|c: char| c.is_ascii_digit() || c == '.').unwrap_or(after.len());
        let (unit, next) = after.split_at(unit_end);
        let scale = match unit.trim() {
            "" if next.is_empty() && seconds == 0.0 => 1.0,
            "s" | "sec" | "secs" | "second" | "seconds" => 1.0,
            "m" | "min" | "mins" | "minute" | "minutes" => 60.0,
            "h" | "hr" | "hrs" | "hour" | "hours" => 3600.0,
            "d" | "day" | "days" => 86_400.0,
            "" => return Err(format!("{text:?}: {number} has no unit ({usage})")),
            other => return Err(format!("{text:?}: unknown unit {other:?} ({usage})")),
        };
        seconds += value * scale;
        rest = next;
    }
    if !(seconds.is_finite() && seconds >= 1.0) {
        return Err(format!("{text:?} is shorter than a second: {usage}"));
    }
    // Past a year no sweep runs on one machine, and far past it the time arithmetic would overflow.
    if seconds > MAX_DURATION_DAYS * 86_400.0 {
        return Err(format!("{text:?} is longer than {MAX_DURATION_DAYS} days: leave the option out for no limit"));
    }
    Ok(Duration::from_secs_f64(seconds))
}

fn parse_combination(s: &str) -> Result<lierl::report::Combination, String> {
    s.parse()
}

/// A failure that ended the command (not a job's): exit 2 for bad input, 4 where its cause is the
/// environment (`lierl::exit::code_of` tells them apart).
struct BadInput(anyhow::Error);

/// A path lierl records (in sweep.json, job files, --json output) must be text: one that is not
/// UTF-8 is refused, naming it, before anything is written.
fn utf8_path(what: &str, path: &Path) -> Result<(), BadInput> {
    if path.to_str().is_none() {
        return Err(BadInput(anyhow::anyhow!(
            "{what} {} is not UTF-8 text, which lierl's records (sweep.json, job files, --json) cannot hold; rename it",
            path.display()
        )));
    }
    Ok(())
}

fn load_grid(path: &Path, results: Option<PathBuf>) -> Result<Grid, BadInput> {
    utf8_path("the grid file", path)?;
    if let Some(results) = &results {
        utf8_path("the results directory", results)?;
    }
    let mut grid = Grid::load(path).map_err(|e| BadInput(e.into()))?;
    if let Some(results) = results {
        grid.results = results;
    }
    Ok(grid)
}

/// Whether two paths name one directory ("r", "./r", "../x/r" from x, a symlink to it), also before
/// it exists: the deepest existing ancestor is resolved, the rest appended.
fn same_place(a: &Path, b: &Path) -> bool {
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

/// A grid with `--seeds` applied.
fn load_selected(path: &Path, results: Option<PathBuf>, seeds: Option<&SeedSelection>) -> Result<Grid, BadInput> {
    let mut grid = load_grid(path, results)?;
    if let Some(seeds) = seeds {
        grid.select_seeds(seeds).map_err(|e| BadInput(anyhow::anyhow!(e)))?;
    }
    Ok(grid)
}

/// The jobs' states, read only (`plan`).
fn classify(grid: &Grid) -> Result<Vec<(Job, JobState)>, BadInput> {
    store::classify(&grid.jobs, &grid.results, false, false).map_err(|e| BadInput(e.into()))
}

/// The jobs' states as `run` takes them, under its lock (restoring and setting aside, see
/// `store::classify`).
fn classify_to_run(grid: &Grid, set_aside: bool) -> Result<Vec<(Job, JobState)>, BadInput> {
    store::classify(&grid.jobs, &grid.results, set_aside, true).map_err(|e| BadInput(e.into()))
}


/// The finished jobs of the seeds `--seeds` left out: they measure rates too.
fn finished_of_other_seeds(grid: &Grid) -> Result<Vec<Job>, BadInput> {
    let states = store::classify(&grid.other_seeds, &grid.results, false, false).map_err(|e| BadInput(e.into()))?;
    Ok(states.into_iter().filter(|(_, s)| matches!(s, JobState::Done)).map(|(j, _)| j).collect())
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

/// The async runtime, on this thread only: the workers' parent-death signal is tied to the thread
/// that spawned them.
fn runtime() -> Result<tokio::runtime::Runtime, BadInput> {
    tokio::runtime::Builder::new_current_thread().enable_all().build().context("starting the async runtime").map_err(BadInput)
}

fn plan(args: PlanArgs) -> Result<ExitCode, BadInput> {
    if args.grids.len() > 1 {
        if args.results.is_some() || args.json {
            return Err(BadInput(anyhow::anyhow!(
                "{} takes one grid, and {} were given: plan them one at a time",
                if args.json { "--json" } else { "--results" },
                args.grids.len()
            )));
        }
        // A queue, as `lierl run A B …` runs it: each grid's plan in order (every grid read and
        // checked first, so that a mistake in the last is found before anything is printed).
        let grids = args.grids.iter().map(|path| load_selected(path, None, args.seeds.as_ref())).collect::<Result<Vec<_>, _>>()?;
        let mut left = 0;
        for (k, (path, grid)) in args.grids.iter().zip(&grids).enumerate() {
            lierl::outln!("{}== grid {} of {}: {} ==", if k > 0 { "\n" } else { "" }, k + 1, grids.len(), path.display());
            left += plan_grid(grid, &args)?;
        }
        lierl::outln!("\nqueue: {left} job(s) left in {} grids, run one grid after the other by `lierl run` with the same grids", grids.len());
        return Ok(ExitCode::SUCCESS);
    }
    let grid = load_selected(&args.grids[0], args.results.clone(), args.seeds.as_ref())?;
    plan_grid(&grid, &args).map(|_| ExitCode::SUCCESS)
}

/// One grid's plan (its job table, counts and estimates, or with `--json` the table as JSON); returns
/// how many of its jobs are left.
fn plan_grid(grid: &Grid, args: &PlanArgs) -> Result<usize, BadInput> {
    let states = classify(grid)?;
    if args.json {
        let jobs: Vec<_> = states
            .iter()
            .map(|(job, state)| serde_json::json!({"state": state_name(state), "dir": job.dir(&grid.results), "job": job}))
            .collect();
        let (done, partial, new) = counts(&states);
        let value = serde_json::json!({
            "sweep": grid.name, "results": grid.results, "done": done, "partial": partial, "new": new, "jobs": jobs,
        });
        lierl::outln!("{}", serde_json::to_string_pretty(&value).expect("serialises"));
        return Ok(partial + new);
    }
    let (done, partial, new) = counts(&states);
    lierl::outln!("sweep {}: {} jobs, {done} done, {partial} partial, {new} new; results in {}", grid.name, states.len(), grid.results.display());
    let todo: Vec<&Job> = states.iter().filter(|(_, s)| !matches!(s, JobState::Done)).map(|(j, _)| j).collect();
    let prior = || lierl::estimate::Prior::for_results(&grid.results);
    if !todo.is_empty() {
        // The estimates `lierl run` would start these jobs by (the finished jobs of the seeds
        // `--seeds` leaves out measure rates too).
        let finished = states.iter().filter(|(_, s)| matches!(s, JobState::Done)).map(|(j, _)| j.clone());
        let jobs = finished.chain(finished_of_other_seeds(grid)?).collect();
        let estimates = lierl::estimate::JobEstimates::new(jobs, &grid.results, args.cores_per_worker as u64);
        let rates = estimates.task_rates();
        let workers = local::core_slots(&local::available_cores(), args.cores_per_worker, args.workers).len();
        for line in estimates.describe_tasks(&todo, workers.min(todo.len())) {
            lierl::outln!("{line}");
        }
        // Before a task has a measured rate on this machine (and beside it, to compare): the prior from other sweeps.
        if todo.iter().any(|j| !rates.contains_key(j.task.name())) || rates.values().all(|r| r.jobs < 3 || !r.other_cpus.is_empty() || !r.here) {
            let prior = prior();
            let threads = args.cores_per_worker as u64;
            for line in lierl::estimate::describe_prior(&todo, &prior, workers.min(todo.len()), threads, &grid.results) {
                lierl::outln!("{line}");
            }
            let totals = (lierl::estimate::prior_total(&todo, &prior, threads), lierl::estimate::measured_total(&todo, &rates));
            if let (Some(p), Some(m)) = totals {
                if m > 0.0 {
                    lierl::outln!("  the prior estimate is {:.2}× the one from this sweep's own finished jobs", p / m);
                }
            }
        }
    }
    if args.calibrate && !todo.is_empty() {
        let workers = local::core_slots(&local::available_cores(), args.cores_per_worker, args.workers).len();
        let lines = runtime()?
            .block_on(lierl::estimate::calibrate::measure(grid, &todo, args.cores_per_worker, workers.min(todo.len())))
            .map_err(BadInput)?;
        for line in lines {
            lierl::outln!("{line}");
        }
    }
    // The prior (made without this sweep's jobs) against what this sweep's finished jobs took: how far
    // to trust it on the next grid.
    let finished: Vec<&Job> = states.iter().filter(|(_, s)| matches!(s, JobState::Done)).map(|(j, _)| j).collect();
    if !finished.is_empty() {
        if let Some(line) = lierl::estimate::check_prior(&finished, &prior(), &grid.results) {
            lierl::outln!("{line}");
        }
    }
    // The jobs after the summary: every one with --jobs or in a small grid; in a large one the
    // unfinished ones it runs first (partial and failed ones always), and how many are not shown.
    const SHOWN: usize = 24;
    let listed: Vec<&(Job, JobState)> = if args.jobs || states.len() <= SHOWN {
        states.iter().collect()
    } else {
        let mut news = 0;
        states
            .iter()
            .filter(|(_, s)| match s {
                JobState::Done => false,
                JobState::New => {
                    news += 1;
                    news <= SHOWN / 2
                }
                _ => true,
            })
            .collect()
    };
    lierl::outln!("\n{:<18} {:<10} {:<10} {:<10} {:>5} {:>10}  state", "job", "task", "state", "action", "seed", "steps");
    for (job, state) in &listed {
        let state = state_name(state);
        lierl::outln!("{:<18} {:<10} {:<10} {:<10} {:>5} {:>10}  {state}", job.job_id, job.task, job.state_repr, job.action_repr, job.seed, job.total_steps);
    }
    if listed.len() < states.len() {
        lierl::outln!(
            "… {} more job(s) not shown ({done} done, {} new after these); `lierl plan {} --jobs` lists every job",
            states.len() - listed.len(),
            new.saturating_sub(SHOWN / 2),
            grid.path.display()
        );
    }
    Ok(todo.len())
}

fn status(args: StatusArgs) -> Result<ExitCode, BadInput> {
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
            for job in store::finished_job_dirs(&dir).map_err(|e| BadInput(e.into()))? {
                lierl::outln!("{}", job.display());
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

/// The queue `lierl run` would run, every grid read and checked as the run checks it (`run` and
/// `run --dry-run` alike): nothing is written.
fn checked_queue(args: &RunArgs) -> Result<Vec<Grid>, BadInput> {
    if args.results.is_some() && args.grids.len() > 1 {
        return Err(BadInput(anyhow::anyhow!(
            "--results names one sweep's directory, and {} grids were given: leave it out (each grid has its own `results`) or run them one at a time",
            args.grids.len()
        )));
    }
    // Every grid of the queue is read, checked and locked before any job starts: a mistake in the
    // last one is found now, not after the first has run for hours.
    let mut grids = Vec::new();
    for path in &args.grids {
        let grid = load_selected(path, args.results.clone(), args.seeds.as_ref())?;
        if let Some(other) = grids.iter().find(|g: &&Grid| same_place(&g.path, &grid.path)) {
            return Err(BadInput(anyhow::anyhow!("{} is given twice (as {} too): give each grid once", grid.path.display(), other.path.display())));
        }
        if let Some(other) = grids.iter().find(|g: &&Grid| same_place(&g.results, &grid.results)) {
            return Err(BadInput(anyhow::anyhow!(
                "{} and {} write to the same results directory {}: give each grid its own `results`",
                other.path.display(),
                grid.path.display(),
                grid.results.display()
            )));
        }
        store::check_results_dir(&grid.results, &grid.name).map_err(|e| BadInput(anyhow::anyhow!(e)))?;
        let name = args.backend.or(grid.backend.name).unwrap_or(backend::Kind::Local);
        if args.time_budget.is_some() && name != backend::Kind::Local {
            return Err(BadInput(anyhow::anyhow!(
                "--time-budget is for the local backend; on {name} each job's limit is the grid's [backend] time_limit"
            )));
        }
        if args.wait && backend::create(name, &Default::default()).follows_by_default() {
            // Refused before anything is written (no results directory, no lock file).
            return Err(BadInput(anyhow::anyhow!("--wait is for --backend slurm (the {name} backend always waits)")));
        }
        for line in grid.untrained() {
            lierl::errln!("lierl: warning: {}: {line}", grid.path.display());
        }
        if name == backend::Kind::Local {
            backend::check_program(&backend::worker_command(&grid, args.python.clone())).map_err(|e| BadInput(anyhow::anyhow!(e)))?;
        }
        grids.push(grid);
    }
    Ok(grids)
}

async fn run(args: RunArgs) -> Result<ExitCode, BadInput> {
    let grids = checked_queue(&args)?;
    let available = local::available_cores().len();
    if args.cores_per_worker > available {
        lierl::errln!(
            "lierl: warning: --cores-per-worker {} is more than the {available} core(s) this process may use; each worker gets all {available}",
            args.cores_per_worker
        );
    }
    // Held until this function returns; a second `lierl run` on the same results is refused.
    let mut locks = Vec::new();
    for grid in &grids {
        locks.push(store::lock(&grid.results).map_err(|e| BadInput(e.into()))?);
    }
    let mut queue = Vec::new();
    for grid in grids {
        let states = classify_to_run(&grid, args.set_aside_changed)?;
        queue.push((grid, states));
    }
    let mut stop = backend::StopRequests::listen().map_err(|e| BadInput(anyhow::anyhow!("listening for Ctrl-C: {e}")))?;
    if let Some(budget) = args.time_budget {
        stop = stop.with_budget(budget);
        lierl::errln!(
            "time budget {}: a job starts only while its estimate fits what is left; at the end the running workers stop, keeping their checkpoints",
            lierl::estimate::human(budget.as_secs_f64())
        );
    }
    let options = backend::Options {
        cores_per_worker: args.cores_per_worker,
        workers: args.workers,
        retries: args.retries,
        fail_fast: args.fail_fast,
        timeout: args.timeout.map(Duration::from_secs),
        deadline: stop.deadline(),
    };
    let kind_of = |grid: &Grid| args.backend.or(grid.backend.name).unwrap_or(backend::Kind::Local);
    let slots = local::core_slots(&local::available_cores(), args.cores_per_worker, args.workers).len();
    // When each local worker is free of the jobs queued so far, estimated (for the budget line).
    let mut busy = vec![0.0; slots];
    let count = queue.len();
    let (mut failed, mut left_for_lack_of_time) = (false, 0);
    // Consecutive local grids are gathered and run as one queue (a free worker goes on to the next
    // grid's jobs once the previous grid's have all started); a Slurm grid runs on its own. What is
    // gathered runs when the next grid cannot join it (or there is none).
    let (mut gathered, mut gathered_kind): (Vec<backend::Part>, backend::Kind) = (Vec::new(), backend::Kind::Local);
    let mut queue = queue.into_iter().enumerate().peekable();
    loop {
        let next_is_local = queue.peek().is_some_and(|(_, (grid, _))| kind_of(grid) == backend::Kind::Local);
        if !gathered.is_empty() && (!next_is_local || gathered_kind != backend::Kind::Local) {
            let parts = std::mem::take(&mut gathered);
            let mut backend = backend::create(gathered_kind, &options);
            let ended = backend::run(backend.as_mut(), parts, args.wait, args.fail_fast, &stop).await.map_err(BadInput)?;
            match tally(&ended, queue.len(), &mut failed, &mut left_for_lack_of_time, args.fail_fast) {
                Some(code) => return Ok(ExitCode::from(code)),
                None if failed && args.fail_fast => break,
                None => {}
            }
        }
        let Some((k, (grid, states))) = queue.next() else { break };
        match stop.requested() {
            Some(backend::StopReason::Signal) => {
                lierl::errln!("interrupted before grid {} of {count} ({}); run the same command again to resume", k + 1, grid.name);
                return Ok(ExitCode::from(lierl::exit::INTERRUPTED));
            }
            Some(backend::StopReason::Deadline) => {
                lierl::errln!("{}", backend::out_of_time(&format!("grid {} of {count} ({}) and any after it were not started", k + 1, grid.name)));
                return Ok(ExitCode::from(backend::OUT_OF_TIME));
            }
            None => {}
        }
        let (done, partial, new) = counts(&states);
        let (finished, todo): (Vec<_>, Vec<_>) = states.into_iter().partition(|(_, s)| matches!(s, JobState::Done));
        let (finished, todo): (Vec<Job>, Vec<Job>) = (finished.into_iter().map(|(j, _)| j).collect(), todo.into_iter().map(|(j, _)| j).collect());
        let place = if count > 1 { format!(" (grid {} of {count})", k + 1) } else { String::new() };
        let selected = args.seeds.as_ref().map_or(String::new(), |s| format!(" of seeds {s}"));
        lierl::errln!(
            "sweep {}{place}: {} jobs{selected}, {done} done, {partial} partial, {new} new; results in {}",
            grid.name,
            grid.jobs.len(),
            grid.results.display()
        );
        if todo.is_empty() {
            lierl::errln!("nothing to run");
            continue;
        }
        let name = kind_of(&grid);
        let bfloat16 = todo.iter().filter(|j| j.algorithm.update_precision == lierl::job::Precision::Bfloat16).count();
        if name == backend::Kind::Local && bfloat16 > 0 && local::native_bfloat16() == Some(false) {
            lierl::errln!(
                "lierl: warning: {bfloat16} job(s) of {} train with update_precision = \"bfloat16\", but this CPU has no \
                 bfloat16 matrix units (no amx_bf16 or avx512_bf16 in /proc/cpuinfo): with AVX-512 torch emulates \
                 bfloat16, slower than float32, and without it the worker refuses such jobs (oneDNN cannot \
                 multiply bfloat16 there); on this machine set update_precision = \"float32\" (other job ids) \
                 or run them where the CPU has AMX-BF16",
                grid.name
            );
        }
        let mut estimate = None;
        if name == backend::Kind::Local {
            let jobs = finished.iter().chain(&finished_of_other_seeds(&grid)?).chain(&todo).cloned().collect();
            let estimates = lierl::estimate::JobEstimates::new(jobs, &grid.results, args.cores_per_worker as u64);
            let (line, fit) = estimates.describe(&todo, slots.min(todo.len()), stop.time_left(), &mut busy);
            lierl::errln!("{line}");
            if fit == 0 {
                // Nothing of this grid fits what is left; a later grid's jobs may.
                lierl::errln!("sweep {}: none of its {} job(s) left is started (their estimates exceed what is left of the time budget)", grid.name, todo.len());
                left_for_lack_of_time += 1;
                continue;
            }
            if stop.time_left().is_some() {
                estimate = Some(std::sync::Arc::new(move |jobs: &[&Job]| estimates.seconds(jobs)) as backend::Estimate);
            }
        }
        let provenance = store::Provenance::here();
        if let Some(problem) = &provenance.code_mismatch {
            lierl::errln!("lierl: warning: {problem} (recorded in each job's provenance.json)");
        }
        store::write_sweep(&grid.results, &grid.name, &grid.path, &grid.source, &provenance).map_err(|e| BadInput(e.into()))?;
        let launch = Launch { command: backend::worker_command(&grid, args.python.clone()), provenance };
        // Run at the top of the next turn: with the local grids after it, or (Slurm) alone.
        gathered.push(backend::Part { grid, jobs: todo, held: Vec::new(), launch, estimate });
        gathered_kind = name;
    }
    drop(locks);
    if failed {
        return Ok(ExitCode::from(lierl::exit::JOBS_FAILED));
    }
    if left_for_lack_of_time > 0 {
        lierl::errln!("{}", backend::out_of_time("what was left of it was too short for the remaining jobs"));
        return Ok(ExitCode::from(backend::OUT_OF_TIME));
    }
    Ok(ExitCode::SUCCESS)
}

/// What a group of a queue's grids that ran together (`backend::run`) means for the queue: failures
/// and grids left for lack of time are counted into `failed` and `left_for_lack_of_time`; returns the
/// exit code when the queue must end now (a stop request). Under `--fail-fast` a failure ends the
/// queue: the grids it did not reach, `later` of them after this group, are named in one line.
fn tally(ended: &[Ended], later: usize, failed: &mut bool, left_for_lack_of_time: &mut usize, fail_fast: bool) -> Option<u8> {
    if let Some(Ended::Stopped(code)) = ended.iter().find(|e| matches!(e, Ended::Stopped(_))) {
        return Some(*code);
    }
    for e in ended {
        match e {
            Ended::SomeFailed => *failed = true,
            // Jobs too long for what was left of the time budget; a later grid's may still fit.
            Ended::OutOfTime => *left_for_lack_of_time += 1,
            _ => {}
        }
    }
    let not_reached = ended.iter().filter(|e| **e == Ended::NotReached).count() + if *failed && fail_fast { later } else { 0 };
    if *failed && fail_fast && not_reached > 0 {
        lierl::errln!("--fail-fast: the queue's {not_reached} later grid(s) are not started");
    }
    None
}

fn report(args: ReportArgs) -> Result<ExitCode, BadInput> {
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
        options.curves = curves;
    }
    options.bootstrap.resamples = args.resamples as usize;
    options.bootstrap.seed = args.bootstrap_seed;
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
                "task {}, the paper's {} findings on {} with {}'s {} actions in its place: {}",
                s.task,
                s.claims.len(),
                comparison.a,
                comparison.b,
                s.actions.join(", "),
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

fn cancel(args: CancelArgs) -> Result<ExitCode, BadInput> {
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
        Command::Run(args) if args.dry_run => checked_queue(&args).and_then(|_| plan(PlanArgs {
            grids: args.grids,
            results: args.results,
            seeds: args.seeds,
            workers: args.workers,
            cores_per_worker: args.cores_per_worker,
            json: false,
            jobs: false,
            calibrate: false,
        })),
        Command::Run(args) => runtime().and_then(|rt| rt.block_on(run(args))),
        Command::Plan(args) => plan(args),
        Command::Schema { markdown } => {
            lierl::out!("{}", if markdown { lierl::schema::markdown() } else { lierl::schema::json() });
            Ok(ExitCode::SUCCESS)
        }
        Command::Report(args) => report(args),
        Command::Cancel(args) => cancel(args),
    };
    match result {
        Ok(code) => code,
        Err(BadInput(e)) => {
            lierl::errln!("error: {e:#}");
            ExitCode::from(lierl::exit::code_of(&e))
        }
    }
}

#[cfg(test)]
mod tests {
    /// The time budget's spellings, each the same number of seconds.
    #[test]
    fn durations_read_as_people_write_them() {
        for (text, seconds) in [("2h30m", 9000.0), ("1h 30m", 5400.0), ("1.5h", 5400.0), ("90min", 5400.0), ("5400", 5400.0), ("45s", 45.0), ("1d", 86_400.0), (" 2H ", 7200.0)] {
            assert_eq!(super::parse_duration(text).map(|d| d.as_secs_f64()), Ok(seconds), "{text:?}");
        }
        for text in ["", "0", "0.5s", "h", "2x", "1h30", "-5m", "1..5h", "99999999999999999999", "9999999999999999999", "400d", "1e400"] {
            assert!(super::parse_duration(text).is_err(), "{text:?}");
        }
    }
}
