//! `lierl run`: a queue of grids checked as a whole, then run one after the other on the chosen
//! backend, under the time budget and the stop requests, with the exit code the outcomes add up to.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;

use lierl::backend::{self, local, Ended, Launch};
use lierl::grid::Grid;
use lierl::job::Job;
use lierl::store::{self, JobState};

use super::*;
use crate::cli::*;

/// The queue `lierl run` would run, every grid read and checked as the run checks it (`run` and
/// `run --dry-run` alike): nothing is written.
pub fn checked_queue(args: &RunArgs) -> Result<Vec<Grid>, BadInput> {
    if args.queue.results.is_some() && args.grids.len() > 1 {
        return Err(BadInput(anyhow::anyhow!(
            "--results names one sweep's directory, and {} grids were given: leave it out (each grid has its own `results`) or run them one at a time",
            args.grids.len()
        )));
    }
    // Every grid of the queue is read, checked and locked before any job starts: a mistake in the
    // last one is found now, not after the first has run for hours.
    let mut grids = Vec::new();
    for path in &args.grids {
        let grid = load_selected(path, args.queue.results.clone(), args.queue.seeds.as_ref(), &args.queue.set)?;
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
        // A resume without the --set of the run before (or with another) makes other jobs.
        if let Ok(Some(record)) = store::load_sweep(&grid.results) {
            let now = grid.layout().overrides;
            if record.overrides != now {
                let said = |o: &[String]| if o.is_empty() { "no --set".to_string() } else { o.iter().map(|o| format!("--set {o}")).collect::<Vec<_>>().join(" ") };
                lierl::errln!(
                    "lierl: note: {} was last run with {}, this run has {}: jobs whose settings changed are refused below \
                     (repeat the same --set to resume it)",
                    grid.results.display(),
                    said(&record.overrides),
                    said(&now)
                );
            }
        }
        let name = kind_of(args, &grid);
        let (can, follows) = {
            let backend = backend::create(name, &Default::default());
            (backend.capabilities(), backend.follows_by_default())
        };
        if args.time_budget.is_some() && !can.time_budget {
            return Err(BadInput(anyhow::anyhow!(
                "--time-budget is for {}; on {name} each job's limit is {}",
                backend::with_time_budget(),
                can.time_limit
            )));
        }
        if args.wait && follows {
            // Refused before anything is written (no results directory, no lock file).
            return Err(BadInput(anyhow::anyhow!("--wait is for --backend slurm (the {name} backend always waits)")));
        }
        for line in grid.untrained() {
            lierl::errln!("lierl: warning: {}: {line}", grid.path.display());
        }
        if can.workers_here {
            backend::check_program(&backend::worker_command(&grid, args.python.clone())).map_err(|e| BadInput(anyhow::anyhow!(e)))?;
        }
        grids.push(grid);
    }
    Ok(grids)
}

/// The backend a grid of the queue runs on: `--backend`, else the grid's `[backend] name`, else the default.
fn kind_of(args: &RunArgs, grid: &Grid) -> backend::Kind {
    args.backend.or(grid.backend.name).unwrap_or(backend::DEFAULT)
}

/// What the backend of this kind can do ([`backend::Capabilities`]).
fn capabilities(kind: backend::Kind) -> backend::Capabilities {
    backend::create(kind, &Default::default()).capabilities()
}

pub async fn run(args: RunArgs) -> Result<ExitCode, BadInput> {
    let grids = checked_queue(&args)?;
    let available = local::available_cores().len();
    if args.queue.cores_per_worker > available {
        lierl::errln!(
            "lierl: warning: --cores-per-worker {} is more than the {available} core(s) this process may use; each worker gets all {available}",
            args.queue.cores_per_worker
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
            lierl::text::human(budget.as_secs_f64())
        );
    }
    let options = backend::Options {
        cores_per_worker: args.queue.cores_per_worker,
        workers: args.queue.workers,
        retries: args.retries,
        fail_fast: args.fail_fast,
        timeout: args.timeout.map(Duration::from_secs),
        deadline: stop.deadline(),
    };
    let slots = local::core_slots(&local::available_cores(), args.queue.cores_per_worker, args.queue.workers).len();
    // When each local worker is free of the jobs queued so far, estimated (for the budget line).
    let mut busy = vec![0.0; slots];
    let count = queue.len();
    let (mut failed, mut left_for_lack_of_time) = (false, 0);
    // Consecutive grids of a backend that joins grids (the local one) are gathered and run as one
    // queue (a free worker goes on to the next grid's jobs once the previous grid's have all
    // started); any other grid runs on its own. What is gathered runs when the next grid cannot
    // join it (or there is none).
    let (mut gathered, mut gathered_kind): (Vec<backend::Part>, backend::Kind) = (Vec::new(), backend::DEFAULT);
    let mut queue = queue.into_iter().enumerate().peekable();
    loop {
        let next_joins = queue.peek().is_some_and(|(_, (grid, _))| kind_of(&args, grid) == gathered_kind && capabilities(gathered_kind).joins_grids);
        if !gathered.is_empty() && !next_joins {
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
        let selected = args.queue.seeds.as_ref().map_or(String::new(), |s| format!(" of seeds {s}"));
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
        let name = kind_of(&args, &grid);
        let can = capabilities(name);
        let bfloat16 = todo.iter().filter(|j| j.algorithm.update_precision == lierl::job::Precision::Bfloat16).count();
        if can.workers_here && bfloat16 > 0 && local::native_bfloat16() == Some(false) {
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
        if can.estimates {
            let jobs = finished.iter().chain(&finished_of_other_seeds(&grid)?).chain(&todo).cloned().collect();
            let estimates = lierl::estimate::JobEstimates::new(jobs, &grid.results, args.queue.cores_per_worker as u64);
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
        store::write_sweep(&grid.results, &grid.name, &grid.path, &grid.source, &provenance, &grid.layout()).map_err(|e| BadInput(e.into()))?;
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
pub fn tally(ended: &[Ended], later: usize, failed: &mut bool, left_for_lack_of_time: &mut usize, fail_fast: bool) -> Option<u8> {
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

