//! The command line's words: every subcommand, flag and argument as clap parses them, with the
//! parsers of the values clap cannot read alone (durations, curve combinations). The commands
//! themselves are `commands::*`.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use clap::builder::TypedValueParser as _;
use clap::{Args, Parser, Subcommand};

use lierl::backend::{self, local};
use lierl::grid::SeedSelection;

#[derive(Parser)]
#[command(
    name = "lierl",
    version,
    about = "Run and report orientation-representation RL sweeps",
    after_help = "Examples:\n  lierl run experiments/smoke.toml\n  lierl plan experiments/quick.toml\n  lierl status results/smoke\n  lierl report results/smoke --out figures\n\nExit codes: 0 success, 1 a job failed, 2 bad input, 3 time budget used up (jobs left), 4 the environment failed (a cluster command, the disk, permissions), 130 interrupted."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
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
    /// Print a job's resolved settings as TOML: what the worker reads, the paper's defaults included.
    #[command(after_help = "Examples:\n  lierl show experiments/smoke.toml                       # the grid's first job\n  lierl show experiments/smoke.toml --job direct/quat/tangent/seed-0\n  lierl show experiments/smoke.toml --set algorithm.batch_size=1024\n  lierl show results/smoke/direct/tangent/tangent/seed-0  # a job directory")]
    Show(ShowArgs),
    /// Re-evaluate a finished job's saved policy with the worker's own evaluation and print its metrics
    /// (by default its final evaluation, checked against the job's row).
    #[command(after_help = "Examples:\n  lierl eval results/smoke/direct/tangent/tangent/seed-0\n  lierl eval results/smoke/direct/tangent/tangent/seed-0 --episodes 1000 --seed 7")]
    Eval(EvalArgs),
    /// Cancel the sweep's Slurm array tasks that are still queued or running (finished jobs stay).
    #[command(after_help = "Example:\n  lierl cancel experiments/paper_direct.toml\n\n`lierl run --backend slurm` later submits what is not finished; checkpoints are kept.")]
    Cancel(CancelArgs),
}

/// What `run` and `plan` (and so `run -n`) share: the grids' jobs as they would run — where, with which
/// settings changed and which seeds — on how many workers of how many cores.
#[derive(Args, Clone)]
pub struct QueueArgs {
    /// Results directory (default: the grid's `results`, else results/<name>; one grid only).
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Change a setting of every job, over the grid's own: PATH=VALUE, as algorithm.batch_size=1024
    /// or env.action_mode=rel_scale (repeatable; recorded in the sweep's sweep.json). The jobs are
    /// other jobs then (their ids hash the settings): run them into another --results.
    #[arg(long = "set", value_name = "PATH=VALUE", value_parser = lierl::grid::parse_override)]
    pub set: Vec<lierl::grid::Assignment>,
    /// Only the jobs of these seeds: 3, 0-2 or 0,2,4 (the others are left as they are).
    #[arg(long, value_name = "SEEDS")]
    pub seeds: Option<SeedSelection>,
    /// Number of parallel workers (default: ⌊cores / cores-per-worker⌋, at least 1; `plan` estimates
    /// with as many).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    pub workers: Option<usize>,
    /// Cores pinned to each worker (torch threads follow); one uses this kind of machine best.
    #[arg(long, default_value_t = local::DEFAULT_CORES_PER_WORKER, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    pub cores_per_worker: usize,
}

#[derive(Args)]
pub struct RunArgs {
    /// The grid file (TOML); several run one after another, as one queue (each grid's jobs in its
    /// order, the next grid when they have ended).
    #[arg(required = true, num_args = 1..)]
    pub grids: Vec<PathBuf>,
    #[command(flatten)]
    pub queue: QueueArgs,
    /// How often a crashed job is started again before it counts as failed.
    #[arg(long, default_value_t = 1)]
    pub retries: u32,
    /// Stop starting new jobs after the first failure.
    #[arg(long, conflicts_with = "keep_going")]
    pub fail_fast: bool,
    /// Run every job even if some fail (the default).
    #[arg(long)]
    pub keep_going: bool,
    /// Per-job wall-clock limit in seconds (at most a year).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=31_622_400))]
    pub timeout: Option<u64>,
    /// Run for at most this long (2h30m, 90m, 45s, 1.5h; a bare number is seconds), the whole queue:
    /// a job starts only while its estimated time fits what is left (the rate measured on this CPU,
    /// as `lierl plan` shows it), and at the end the running workers are stopped, keeping their
    /// checkpoints. Exit code 3 if jobs are left: the same command continues. Local backend only.
    #[arg(long, value_name = "DURATION", value_parser = parse_duration)]
    pub time_budget: Option<Duration>,
    /// Move job directories whose settings changed under RESULTS/replaced/ and run the new settings.
    #[arg(long)]
    pub set_aside_changed: bool,
    /// Python interpreter for the worker (default: $LIERL_PYTHON, ./.venv/bin/python, $VIRTUAL_ENV, python3).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Where the jobs run: this machine, or Slurm job arrays (default: the grid's [backend] name, else local).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(backend::NAMES)
        .map(|name| name.parse::<backend::Kind>().expect("one of the names")))]
    pub backend: Option<backend::Kind>,
    /// Follow the sweep until its jobs have ended, with the same progress display on every backend
    /// (the local backend always does; without it Slurm's returns once the arrays are submitted).
    #[arg(long)]
    pub wait: bool,
    /// Also write TensorBoard event files into each job's tensorboard/ folder (the training
    /// diagnostics and evaluations; `tensorboard --logdir RESULTS`). Needs `make tensorboard`.
    #[arg(long)]
    pub tensorboard: bool,
    /// Start nothing: show the jobs this command would run, how many are done, partial or new, and
    /// their estimate, as `lierl plan` with the same grids, results, seeds, workers and cores does.
    #[arg(long, short = 'n')]
    pub dry_run: bool,
}

#[derive(Args)]
pub struct ShowArgs {
    /// A grid file, or a job's directory (its job.json).
    pub input: PathBuf,
    /// Which of the grid's jobs: its key (task/state/action/seed-N, under its variant's folder where
    /// the grid has axes); default: the first.
    #[arg(long, value_name = "KEY")]
    pub job: Option<String>,
    /// Every job of the grid, one TOML document each (separated by a `# job` comment line).
    #[arg(long, conflicts_with = "job")]
    pub all: bool,
    /// Change a setting of every job, over the grid's own: PATH=VALUE, as algorithm.batch_size=1024
    /// or env.action_mode=rel_scale (repeatable; recorded in the sweep's sweep.json). The jobs are
    /// other jobs then (their ids hash the settings): run them into another --results.
    #[arg(long = "set", value_name = "PATH=VALUE", value_parser = lierl::grid::parse_override)]
    pub set: Vec<lierl::grid::Assignment>,
}

#[derive(Args)]
pub struct EvalArgs {
    /// A finished job's directory (its job.json and policy/).
    pub job_dir: PathBuf,
    /// Which saved policy: final (the trained policy) or step-<env steps> (the last checkpoint's).
    #[arg(long, default_value = "final")]
    pub policy: String,
    /// Evaluation episodes (default: the job's eval.episodes).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
    pub episodes: Option<u64>,
    /// The evaluation's seed (default: the one the run used for that policy's evaluation).
    #[arg(long, value_parser = clap::value_parser!(u64).range(0..=u32::MAX as u64))]
    pub seed: Option<u64>,
    /// Python interpreter for the worker (default: as `lierl run`).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Print the worker's result as JSON (with `matches_row`).
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct CancelArgs {
    /// The grid file, or the sweep's results directory.
    pub input: Option<PathBuf>,
    /// The sweep's results directory (as for `run`, `plan`, `status` and `report`).
    #[arg(long)]
    pub results: Option<PathBuf>,
}

#[derive(Args)]
pub struct PlanArgs {
    /// The grid file (TOML); several are planned as `lierl run` would run them, one after another.
    #[arg(required = true, num_args = 1..)]
    pub grids: Vec<PathBuf>,
    #[command(flatten)]
    pub queue: QueueArgs,
    /// Print the job table as JSON (for scripts).
    #[arg(long)]
    pub json: bool,
    /// List every job (by default a grid of more than 24 jobs lists the unfinished ones it runs first).
    #[arg(long, conflicts_with = "json")]
    pub jobs: bool,
    /// Measure before estimating: one short run (three training calls) of each kind of job left
    /// (task, action, algorithm, precision, batch) with the real worker on this machine, in a
    /// temporary directory; the sweep's results are not touched.
    #[arg(long, conflicts_with = "json")]
    pub calibrate: bool,
}

#[derive(Args)]
pub struct StatusArgs {
    /// A sweep's results directory, a directory of sweeps, or a grid file (default: results).
    #[arg(default_value = "results")]
    pub input: PathBuf,
    /// The results directory (as for `run` and `plan`; overrides INPUT).
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Print as JSON (for scripts).
    #[arg(long)]
    pub json: bool,
    /// Only list what a finished result consists of: each sweep's record and its finished job
    /// directories, one path a line (`git add $(lierl status RESULTS --finished)` keeps a sweep's
    /// results without its checkpoints or unfinished jobs).
    #[arg(long, conflicts_with = "json")]
    pub finished: bool,
}

#[derive(Args)]
pub struct ReportArgs {
    /// A sweep's results directory, a directory of sweeps, or a grid file (default: results).
    #[arg(default_value = "results")]
    pub input: PathBuf,
    /// The results directory (as for `run` and `plan`; overrides INPUT).
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Where the figures and tables go (one folder per sweep).
    #[arg(long, default_value = "figures")]
    pub out: PathBuf,
    /// Learning curves to draw, as STATE/ACTION (or one name for both), comma-separated
    /// (default: the paper's pick-and-place figure, tangent, matrix and quat_plus).
    #[arg(long, value_delimiter = ',', value_parser = parse_combination)]
    pub curves: Option<Vec<lierl::report::Combination>>,
    /// Bootstrap resamples for the 95 % confidence intervals.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..))]
    pub resamples: u32,
    /// Seed of the bootstrap (the same seed gives the same intervals).
    #[arg(long, default_value_t = 0)]
    pub bootstrap_seed: u64,
    /// Compare two sweeps cell by cell instead (sweep names under INPUT, or sweep results
    /// directories): B − A per cell and pooled, with intervals, corrected p-values and a verdict;
    /// writes OUT/compare_A_vs_B/.
    #[arg(long, num_args = 2, value_names = ["A", "B"])]
    pub compare: Option<Vec<String>>,
    /// Also draw each cell's training diagnostics from the jobs' train.csv (losses, mean Q, action
    /// saturation, gradient norms): OUT/<sweep>/diagnostics/ and diagnostics_<task>.csv.
    #[arg(long, conflicts_with = "compare")]
    pub diagnostics: bool,
}

/// The longest duration a flag takes.
const MAX_DURATION_DAYS: f64 = 366.0;

/// "2h30m", "90m", "45s", "1.5h", "5400" (seconds): a positive duration, at most a year.
pub fn parse_duration(text: &str) -> Result<Duration, String> {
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

pub fn parse_combination(s: &str) -> Result<lierl::report::Combination, lierl::report::UnknownCombination> {
    s.parse()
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

