//! Where jobs run. A [`Backend`] takes a sweep's unfinished jobs and reports what happens to them as
//! [`Event`]s; this module owns what every backend shares: the run of a sweep from the jobs to the
//! exit code ([`run`]: what is already held is not handed over again, one follow loop feeding one
//! progress display, one stop path, one failure printout), the [`Outcome`] of a job, and the names
//! the grid's `[backend] name` and `--backend` accept ([`NAMES`]).
//!
//! - [`local`]: this machine, each worker pinned to its own cores; it runs the jobs and reports
//!   them as they go.
//! - [`slurm`]: job arrays on a Slurm cluster; it submits and, when followed, polls `squeue` and the
//!   workers' log files.
//!
//! A new backend (Ray, Kubernetes, another cluster manager) is a module implementing [`Backend`]
//! and a line in [`create`]; `main.rs` knows no backend by name.

pub mod kind;
pub mod local;
pub mod progress;
pub mod slurm;

use std::collections::{BTreeMap, HashMap};
use std::future::Future;
use std::path::{Path, PathBuf};
use std::pin::Pin;

use anyhow::Result;
use tokio::sync::mpsc;

use crate::grid::Grid;
use crate::job::Job;
use crate::store::{self, Failure};
use progress::{Progress, WorkerEvent};

pub use kind::Kind;

/// The backends' names ([`Kind::NAMES`]).
pub const NAMES: &[&str] = Kind::NAMES;

/// The backend of a grid that names none and of `lierl run` without `--backend`.
pub const DEFAULT: Kind = Kind::Local;

/// How a job that was handed over ended: finished (`failure` is None) or not.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The [`Part`] it belongs to (its index in what was handed over).
    pub part: usize,
    pub job: Job,
    pub failure: Option<Failure>,
    pub seconds: f64,
}

/// What a backend reports about the jobs it was given; `part` is the job's [`Part`] (two grids of a
/// queue may hold the same job, so a job id alone does not say which).
#[derive(Debug)]
pub enum Event {
    /// The job's worker started.
    Started { part: usize, job: Job },
    /// A progress line of the job's worker (docs/protocol.md).
    Worker { part: usize, job_id: String, event: WorkerEvent },
    /// The job's worker failed and is started again.
    Retrying { part: usize, job: Job, failure: Failure },
    /// The job finished, failed for good, or left the backend unfinished.
    Finished(Outcome),
    /// The backend can no longer say what its jobs are doing (its queue does not answer); the jobs
    /// themselves go on.
    Lost(String),
}

pub type Events = mpsc::UnboundedSender<Event>;

/// How the worker is started and what is recorded about the code that runs it.
#[derive(Debug, Clone)]
pub struct Launch {
    /// The worker's argv prefix; `--job PATH` is appended.
    pub command: Vec<String>,
    pub provenance: store::Provenance,
}

/// What a stop request (Ctrl-C, SIGTERM) did: the exit code and what to tell the user.
pub struct Stopped {
    pub code: u8,
    pub message: String,
}

pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + 'a>>;

/// One grid's share of what a backend is given: its jobs to hand over (`jobs`, their directories
/// prepared as they start) and those it holds already (`held`: followed, not handed over again), how
/// its worker is started, and under a time budget each job's estimate. Parts handed over together
/// run as one queue, in order: a local worker that is free takes the next job, from the next grid
/// once this one's have all started.
#[derive(Clone)]
pub struct Part {
    pub grid: Grid,
    pub jobs: Vec<Job>,
    pub held: Vec<Job>,
    pub launch: Launch,
    pub estimate: Option<Estimate>,
}

impl Part {
    /// Every job of the part that is followed: those held and those handed over.
    pub fn followed(&self) -> Vec<Job> {
        self.held.iter().chain(&self.jobs).cloned().collect()
    }
}

/// Where a sweep's jobs run.
pub trait Backend {
    /// Which backend it is.
    fn kind(&self) -> Kind;
    /// Its name, as in [`NAMES`].
    fn name(&self) -> &'static str {
        self.kind().name()
    }
    /// The jobs of `results` this backend holds now, queued or running: they are followed, not
    /// handed over again. By job id.
    fn held(&self, results: &Path) -> Result<BTreeMap<String, Held>>;
    /// How the jobs of `results` that left this backend unfinished ended, by job id, where the
    /// backend keeps that record (Slurm's accounting); None where it keeps none.
    fn ended(&self, _results: &Path) -> Option<BTreeMap<String, String>> {
        None
    }
    /// What `lierl status` says its queue information rests on (None: the files alone).
    fn status_note(&self, _ended_known: bool) -> Option<String> {
        None
    }
    /// Hand every part's `jobs` over, as one queue in the parts' order. Events about them go to
    /// `events` as they happen; returns lines saying what was done (e.g. the arrays submitted).
    fn submit(&mut self, parts: &[Part], events: &Events) -> Result<Vec<String>>;
    /// Whether `lierl run` follows the jobs to their end without being asked (`--wait`).
    fn follows_by_default(&self) -> bool;
    /// What it can do beyond running jobs: `lierl run` asks this, never which backend it is.
    fn capabilities(&self) -> Capabilities;
    /// Report on the parts' jobs, handed over now or earlier, until each has ended (a backend that
    /// reports as it runs, like the local one, has nothing to add). Closing `events` ends the following.
    fn follow(&mut self, parts: &[Part], events: Events);
    /// A stop request while following.
    fn stop(&mut self) -> BoxFuture<'_, Stopped>;
    /// Stop `results`' jobs that this backend holds, queued or running (finished ones stay);
    /// returns what it cancelled, in words (None: nothing was left to cancel).
    fn cancel(&self, results: &Path) -> Result<Option<String>>;
    /// The line after a run in which some jobs did not finish.
    fn again(&self) -> &'static str;
    /// How many progress lines to show while the parts' jobs run.
    fn display_lines(&self, parts: &[Part]) -> usize;
}

/// A job that a backend holds, queued or running ([`Backend::held`]), in the backend's own words:
/// `lierl status` shows it (and writes it as `held` in its JSON) without knowing the backend.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Held {
    /// The backend's name, as in [`NAMES`].
    pub backend: &'static str,
    /// The job's task there (a Slurm array task: `<array id>_<index>`).
    pub task: String,
    /// What the backend calls such a task, for people ("Slurm task").
    #[serde(skip)]
    pub noun: &'static str,
    /// The backend's word for its state (Slurm: PENDING, RUNNING, COMPLETING, REQUEUED, ...).
    pub state: String,
    /// Whether it runs now; else it waits.
    pub running: bool,
    /// Why it waits, where the backend says (Slurm's reason: Priority, Resources, ...).
    pub reason: Option<String>,
}

/// What a backend can do beyond taking and following jobs. `lierl run` asks for these instead of
/// testing which backend it has, so a new backend says what it supports in one place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Capabilities {
    /// It stops at a time budget (`--time-budget`), starting only jobs whose estimate fits.
    pub time_budget: bool,
    /// Its workers start on this machine: the worker's program is checked here before a sweep
    /// starts, and this CPU's bfloat16 units matter.
    pub workers_here: bool,
    /// Its jobs run at this CPU's measured rates, so `lierl run` estimates them (`estimate`).
    pub estimates: bool,
    /// The parts of consecutive grids handed over together run as one queue (a free worker goes
    /// on to the next grid's jobs); without it each grid is handed over alone.
    pub joins_grids: bool,
    /// How its jobs' time is limited instead, said where `--time-budget` is refused.
    pub time_limit: &'static str,
}

/// The backends that take `--time-budget`, in words ("the local backend").
pub fn with_time_budget() -> String {
    let names: Vec<&str> = Kind::ALL.iter().filter(|k| create(**k, &Options::default()).capabilities().time_budget).map(|k| k.name()).collect();
    match names.as_slice() {
        [one] => format!("the {one} backend"),
        many => format!("the {} backends", many.join(", ")),
    }
}

/// Options of `lierl run` that are about the backend.
#[derive(Clone, Default)]
pub struct Options {
    pub cores_per_worker: usize,
    pub workers: Option<usize>,
    pub retries: u32,
    pub fail_fast: bool,
    pub timeout: Option<std::time::Duration>,
    /// The time budget's deadline (`StopRequests::deadline`): from then on nothing starts, and before
    /// it a job starts only if its estimate (its part's `estimate`: seconds, asked as the job is about
    /// to start; None: it starts) fits what is left.
    pub deadline: Option<tokio::time::Instant>,
}

/// Whether a job with this estimate fits `left` seconds of a time budget: its estimate and a tenth
/// more (jobs of one kind vary around their median), or, without an estimate, any time left.
pub fn fits(estimate: Option<f64>, left: f64) -> bool {
    left > 0.0 && estimate.is_none_or(|seconds| seconds * 1.1 <= left)
}

/// The estimated seconds of each of these jobs, from what has finished by now (see `Options::estimate`).
pub type Estimate = std::sync::Arc<dyn Fn(&[&Job]) -> Vec<Option<f64>> + Send + Sync>;

/// The worker's interpreter: `explicit` (`--python`), else $LIERL_PYTHON, ./.venv/bin/python,
/// $VIRTUAL_ENV's, the .venv of the checkout this binary was built from (so `lierl run` works from
/// any directory after `make setup`), python3.
pub fn python(explicit: Option<PathBuf>) -> PathBuf {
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
    let checkout = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    if checkout.exists() {
        return checkout;
    }
    PathBuf::from("python3")
}

/// The worker's argv prefix: the grid's `[worker] command`, else this checkout's worker module.
pub fn worker_command(grid: &Grid, explicit_python: Option<PathBuf>) -> Vec<String> {
    match &grid.worker.command {
        Some(c) if !c.is_empty() => c.clone(),
        _ => vec![python(explicit_python).to_string_lossy().into_owned(), "-m".into(), "lierl_worker".into(), "run".into()],
    }
}

/// Whether the worker command's program can be started here: an existing executable file (a path),
/// or a name found on PATH. Checked before a local sweep starts, so that a missing interpreter is
/// one clear error, not a failure per job.
pub fn check_program(command: &[String]) -> Result<(), ProgramError> {
    use std::os::unix::fs::PermissionsExt;
    let program = command.first().map(String::as_str).unwrap_or("");
    if program.trim().is_empty() {
        return Err(ProgramError::Empty);
    }
    let executable = |p: &Path| p.metadata().is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0);
    let path = Path::new(program);
    if program.contains('/') {
        if !path.exists() {
            return Err(ProgramError::Missing(program.to_string()));
        }
        if !executable(path) {
            return Err(ProgramError::NotExecutable(program.to_string()));
        }
        return Ok(());
    }
    let on_path = std::env::var_os("PATH").is_some_and(|paths| std::env::split_paths(&paths).any(|dir| executable(&dir.join(program))));
    if on_path { Ok(()) } else { Err(ProgramError::NotOnPath(program.to_string())) }
}

/// Why the worker command's program cannot be started ([`check_program`]); each names the fix.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProgramError {
    #[error("the worker command's program is empty ({PROGRAM_FIX})")]
    Empty,
    #[error("the worker's program {0} does not exist ({PROGRAM_FIX})")]
    Missing(String),
    #[error("the worker's program {0} is not an executable file ({PROGRAM_FIX})")]
    NotExecutable(String),
    #[error("the worker's program {0:?} is not on PATH ({PROGRAM_FIX})")]
    NotOnPath(String),
}

const PROGRAM_FIX: &str = "`make setup` creates the checkout's .venv; or give --python PATH, $LIERL_PYTHON, or the grid's [worker] command";

/// The backend of this kind.
pub fn create(kind: Kind, options: &Options) -> Box<dyn Backend> {
    match kind {
        Kind::Local => Box::new(local::Local::new(options)),
        Kind::Slurm => Box::new(slurm::Slurm::default()),
    }
}

/// The backend a results directory was run on: Slurm where it holds Slurm submissions, else local.
pub fn of_results(results: &Path) -> Kind {
    if slurm::submissions(results).map(|s| !s.is_empty()).unwrap_or(false) {
        Kind::Slurm
    } else {
        Kind::Local
    }
}

/// Stop requests (SIGINT, SIGTERM), listened to from when this is made until the process ends: one
/// listener for a whole queue of grids, so that a request between two grids, or while a grid is being
/// prepared, is kept and stops the queue instead of waiting for the next grid's workers. A time
/// budget (`lierl run --time-budget`) is a stop request too, made in advance: at its deadline the
/// queue stops the same way, and until then no job starts whose estimate does not fit what is left.
#[derive(Clone)]
pub struct StopRequests {
    signal: tokio::sync::watch::Receiver<bool>,
    deadline: Option<tokio::time::Instant>,
}

/// Why a stop came.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    /// Ctrl-C or SIGTERM.
    Signal,
    /// The time budget's deadline passed.
    Deadline,
}

/// The exit code of a run that ended because its time budget did (jobs are left to run).
pub const OUT_OF_TIME: u8 = crate::exit::OUT_OF_TIME;

impl StopRequests {
    /// Start listening (inside the tokio runtime).
    pub fn listen() -> std::io::Result<StopRequests> {
        use tokio::signal::unix::{signal, SignalKind};
        let mut interrupt = signal(SignalKind::interrupt())?;
        let mut terminate = signal(SignalKind::terminate())?;
        let (requested, receiver) = tokio::sync::watch::channel(false);
        tokio::spawn(async move {
            tokio::select! {
                _ = interrupt.recv() => {}
                _ = terminate.recv() => {}
            }
            let _ = requested.send(true);
            // Keep the sender (and with it the value) for the rest of the process.
            std::future::pending::<()>().await;
        });
        Ok(StopRequests { signal: receiver, deadline: None })
    }

    /// The same, and a stop at `budget` from now.
    pub fn with_budget(self, budget: std::time::Duration) -> StopRequests {
        StopRequests { deadline: Some(tokio::time::Instant::now() + budget), ..self }
    }

    /// Whether a stop was requested since `listen` (a signal first: it is the user's latest word).
    pub fn requested(&self) -> Option<StopReason> {
        if *self.signal.borrow() {
            Some(StopReason::Signal)
        } else if self.deadline.is_some_and(|d| tokio::time::Instant::now() >= d) {
            Some(StopReason::Deadline)
        } else {
            None
        }
    }

    /// The time budget's deadline, if there is one.
    pub fn deadline(&self) -> Option<tokio::time::Instant> {
        self.deadline
    }

    /// Seconds left of the time budget (None: no budget; 0 once it has passed).
    pub fn time_left(&self) -> Option<f64> {
        self.deadline.map(|d| d.saturating_duration_since(tokio::time::Instant::now()).as_secs_f64())
    }

    /// Wait until a stop is requested (at once if one was) and say why.
    pub async fn wait(&mut self) -> StopReason {
        let deadline = async {
            match self.deadline {
                Some(d) => tokio::time::sleep_until(d).await,
                None => std::future::pending::<()>().await,
            }
        };
        let signal = async {
            if self.signal.wait_for(|stop| *stop).await.is_err() {
                std::future::pending::<()>().await;
            }
        };
        tokio::select! {
            biased;
            _ = signal => StopReason::Signal,
            _ = deadline => StopReason::Deadline,
        }
    }
}

/// What a run stopped by its time budget says.
pub fn out_of_time(what: &str) -> String {
    format!("time budget used up: {what}; run the same command again to continue (finished jobs are kept, the others resume from their checkpoints)")
}

/// How `run` ended, for one part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ended {
    /// Every job handed over finished (or there was nothing to do).
    AllFinished,
    /// Handed over and not followed (`--wait` not given).
    HandedOver,
    /// Some jobs failed or did not start.
    SomeFailed,
    /// None of its jobs started: the queue stopped at an earlier part's failure (`--fail-fast`).
    NotReached,
    /// Stopped on request; the exit code to return.
    Stopped(u8),
    /// Every job that fitted the time budget finished; the others were not started (their estimates
    /// exceed what was left of it).
    OutOfTime,
}

/// Run the unfinished jobs (`Part::jobs`) of a queue of `parts` on `backend`: what it holds already
/// is followed, the rest handed over (directories prepared, old failure records cleared), all parts
/// at once so that a free worker goes on to the next grid's jobs; with `follow` (or a backend that
/// always follows) the jobs are followed to their end with one progress display, a stop request
/// stops, and each part's outcome is printed, failures with their stderr tails. How each part
/// ended, in order (all `Stopped` after a stop request).
pub async fn run(backend: &mut dyn Backend, mut parts: Vec<Part>, follow: bool, fail_fast: bool, stop: &StopRequests) -> Result<Vec<Ended>> {
    for part in &mut parts {
        let held = backend.held(&part.grid.results)?;
        let todo = std::mem::take(&mut part.jobs);
        (part.held, part.jobs) = todo.into_iter().partition(|j| held.contains_key(&j.job_id));
        if !part.held.is_empty() {
            crate::errln!("{} job(s) are already queued or running in {}; not handed over again", part.held.len(), backend.name());
        }
    }
    if parts.iter().all(|p| p.jobs.is_empty() && p.held.is_empty()) {
        crate::errln!("nothing to run");
        return Ok(vec![Ended::AllFinished; parts.len()]);
    }
    if !(follow || backend.follows_by_default()) {
        let (events, _) = mpsc::unbounded_channel();
        for line in backend.submit(&parts, &events)? {
            crate::errln!("{line}");
        }
        for part in &parts {
            crate::errln!(
                "follow it with `lierl status {0}` (or `lierl run ... --wait`); stop it with `lierl cancel {0}`",
                part.grid.results.display()
            );
        }
        return Ok(vec![Ended::HandedOver; parts.len()]);
    }
    let outcomes = match follow_to_end(backend, &parts, stop).await? {
        Ok(outcomes) => outcomes,
        Err(stopped) => {
            crate::errln!("{}", stopped.message);
            return Ok(vec![Ended::Stopped(stopped.code); parts.len()]);
        }
    };
    let any_failed = outcomes.iter().any(|o| o.failure.is_some());
    let out_of_time = !(fail_fast && any_failed) && stop.time_left().is_some();
    let why = if out_of_time { "their estimates exceed what is left of the time budget" } else { "--fail-fast" };
    let mut ended = Vec::new();
    for (k, part) in parts.iter().enumerate() {
        let mine: Vec<&Outcome> = outcomes.iter().filter(|o| o.part == k).collect();
        let total = part.jobs.len() + part.held.len();
        if total == 0 {
            ended.push(Ended::AllFinished);
            continue;
        }
        if mine.is_empty() && fail_fast && any_failed {
            ended.push(Ended::NotReached);
            continue;
        }
        let failed: Vec<&Outcome> = mine.iter().copied().filter(|o| o.failure.is_some()).collect();
        let not_started = total - mine.len();
        crate::errln!(
            "sweep {}: {} finished, {} failed{}",
            part.grid.name,
            mine.len() - failed.len(),
            failed.len(),
            if not_started > 0 { format!(", {not_started} not started ({why})") } else { String::new() }
        );
        // Each failure with its stderr tail; a big sweep's many failures (a broken environment) as
        // the first few and a count.
        const SHOWN: usize = 10;
        for outcome in failed.iter().take(SHOWN) {
            print_failure(outcome, &part.grid.results);
        }
        if failed.len() > SHOWN {
            crate::errln!("\n… and {} more failed job(s): `lierl status {}` lists them all", failed.len() - SHOWN, part.grid.results.display());
        }
        ended.push(if failed.is_empty() && not_started == 0 {
            crate::errln!("report: lierl report {}", part.grid.results.display());
            Ended::AllFinished
        } else if failed.is_empty() && out_of_time {
            Ended::OutOfTime
        } else {
            Ended::SomeFailed
        });
    }
    if ended.contains(&Ended::SomeFailed) {
        crate::errln!("\n{}", backend.again());
    }
    Ok(ended)
}

/// Hand the parts' `jobs` over and follow them and those `held` to their end with the progress
/// display: the outcome of every job that ended, or what a stop request did.
pub async fn follow_to_end(backend: &mut dyn Backend, parts: &[Part], stop: &StopRequests) -> Result<std::result::Result<Vec<Outcome>, Stopped>> {
    let total: usize = parts.iter().map(|p| p.held.len() + p.jobs.len()).sum();
    // The env steps the jobs have left (a resumed one's from its checkpoint): the ETA's measure.
    let steps_left: u64 = parts
        .iter()
        .flat_map(|p| p.held.iter().chain(p.jobs.iter()).map(move |job| job.total_steps.saturating_sub(crate::store::steps_done(job, &p.grid.results))))
        .sum();
    let progress = Progress::new(total as u64, backend.display_lines(parts), steps_left);
    let (events, mut received) = mpsc::unbounded_channel();
    if parts.iter().any(|p| !p.jobs.is_empty()) {
        match backend.submit(parts, &events) {
            Ok(lines) => lines.iter().for_each(|line| progress.println(line)),
            Err(e) => {
                progress.finish();
                return Err(e);
            }
        }
    }
    backend.follow(parts, events);
    let grids: Vec<Option<String>> = parts.iter().map(|p| (parts.len() > 1).then(|| p.grid.name.clone())).collect();
    let mut display = Display::new(progress.clone(), grids);
    let mut stop = stop.clone();
    let stop_requested = loop {
        tokio::select! {
            event = received.recv() => match event {
                Some(Event::Lost(why)) => {
                    progress.finish();
                    let places: Vec<String> = parts.iter().map(|p| p.grid.results.display().to_string()).collect();
                    anyhow::bail!(
                        "stopped following: {why}; the jobs go on (`lierl status {}`; `lierl run` again to follow them)",
                        places.join("`, `lierl status ")
                    );
                }
                Some(event) => display.show(event),
                None => break None,
            },
            reason = stop.wait() => break Some(reason),
        }
    };
    if let Some(reason) = stop_requested {
        let mut stopped = backend.stop().await;
        progress.finish();
        if reason == StopReason::Deadline {
            stopped = Stopped { code: OUT_OF_TIME, message: out_of_time("the running workers were stopped") };
        }
        return Ok(Err(stopped));
    }
    progress.finish();
    Ok(Ok(display.outcomes))
}

/// A failed job, its logs and the tail of its stderr.
pub fn print_failure(outcome: &Outcome, results: &Path) {
    let f = outcome.failure.as_ref().expect("a failed outcome");
    let attempts = if f.attempts > 1 { format!(" after {} attempts", f.attempts) } else { String::new() };
    crate::errln!(
        "\njob {} ({}) failed: {}{attempts}; logs in {}\n--- stderr tail ---\n{}\n-------------------",
        outcome.job.job_id,
        outcome.job.key(),
        f.exit,
        outcome.job.dir(results).display(),
        f.stderr_tail
    );
}

/// The follow loop's side of the progress display: a line for each running job while there are
/// free lines (a Slurm sweep runs more jobs at once than it shows), the outcomes collected.
struct Display {
    progress: Progress,
    free: Vec<usize>,
    /// The line of each running job, by part and job id.
    line_of: HashMap<(usize, String), usize>,
    outcomes: Vec<Outcome>,
    /// Each part's grid name where lines name it (a queue of several).
    grids: Vec<Option<String>>,
}

impl Display {
    fn new(progress: Progress, grids: Vec<Option<String>>) -> Display {
        let free = (0..progress.lines()).rev().collect();
        Display { progress, free, line_of: HashMap::new(), outcomes: Vec::new(), grids }
    }

    fn show(&mut self, event: Event) {
        let grid = |part: usize| self.grids.get(part).and_then(|g| g.clone());
        match event {
            Event::Started { part, job } => {
                if !self.line_of.contains_key(&(part, job.job_id.clone())) {
                    if let Some(line) = self.free.pop() {
                        self.line_of.insert((part, job.job_id.clone()), line);
                        self.progress.job_started(line, &job, grid(part).as_deref());
                    }
                }
            }
            Event::Worker { part, job_id, event } => {
                if let Some(&line) = self.line_of.get(&(part, job_id)) {
                    self.progress.worker_event(line, event);
                }
            }
            Event::Retrying { part, job, failure } => self.progress.job_retrying(&job, &failure, grid(part).as_deref()),
            Event::Lost(_) => {}
            Event::Finished(outcome) => {
                let name = grid(outcome.part);
                match self.line_of.remove(&(outcome.part, outcome.job.job_id.clone())) {
                    Some(line) => {
                        self.progress.job_finished(line, &outcome, name.as_deref());
                        self.free.push(line);
                    }
                    None => self.progress.job_finished_elsewhere(&outcome, name.as_deref()),
                }
                self.outcomes.push(outcome);
            }
        }
    }
}


#[cfg(test)]
mod tests {
    use super::{StopReason, StopRequests};
    use std::time::Duration;

    /// A job fits a time budget with a tenth to spare; one without an estimate while time is left.
    #[test]
    fn a_job_fits_with_a_tenth_to_spare() {
        assert!(!super::fits(Some(100.0), 109.0));
        assert!(super::fits(Some(100.0), 111.0));
        assert!(super::fits(None, 1.0));
        assert!(!super::fits(None, 0.0));
        assert!(!super::fits(Some(0.0), 0.0), "nothing starts once the budget has passed");
    }

    /// A request is kept from the moment it arrives, also while nobody waits for it (between two
    /// grids of a queue), and every clone sees it.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_stop_request_is_kept_until_asked_for() {
        // A time budget (first: the signal below would reach this listener too): nothing until its
        // deadline, then a stop that says so; a signal before it is the reason instead.
        let mut budget = StopRequests::listen().unwrap().with_budget(Duration::from_millis(300));
        assert_eq!(budget.requested(), None);
        assert!(budget.time_left().is_some_and(|left| left > 0.0 && left <= 0.3));
        let reason = tokio::time::timeout(Duration::from_secs(5), budget.wait()).await.expect("the deadline ends the wait");
        assert_eq!(reason, StopReason::Deadline);
        assert_eq!(budget.requested(), Some(StopReason::Deadline));
        assert_eq!(budget.time_left(), Some(0.0));

        let stop = StopRequests::listen().unwrap();
        let long_budget = stop.clone().with_budget(Duration::from_secs(3600));
        let mut clone = stop.clone();
        assert_eq!(stop.requested(), None);
        // SIGTERM, not SIGINT: a test binary's other tests never listen for it, and once tokio has its
        // handler installed it no longer ends the process.
        unsafe { libc::raise(libc::SIGTERM) };
        tokio::time::sleep(Duration::from_millis(200)).await;
        assert_eq!(stop.requested(), Some(StopReason::Signal), "the request arrived while nothing waited and was lost");
        let reason = tokio::time::timeout(Duration::from_secs(5), clone.wait()).await.expect("wait() returns at once after a request");
        assert_eq!(reason, StopReason::Signal);
        assert_eq!(long_budget.requested(), Some(StopReason::Signal), "a signal is the reason while budget is left");
        assert!(StopRequests::listen().is_ok());
    }
}
