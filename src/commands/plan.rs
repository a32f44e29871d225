//! `lierl plan`: the jobs of one grid or a queue, what is done, and what the rest costs on this CPU
//! (`lierl::estimate`), as text or `--json`.

use std::process::ExitCode;

use anyhow::Result;

use lierl::backend::local;
use lierl::grid::Grid;
use lierl::job::Job;
use lierl::store::JobState;

use super::*;
use crate::cli::*;

pub fn plan(args: PlanArgs) -> Result<ExitCode, BadInput> {
    if args.grids.len() > 1 {
        if args.queue.results.is_some() || args.json {
            return Err(BadInput(anyhow::anyhow!(
                "{} takes one grid, and {} were given: plan them one at a time",
                if args.json { "--json" } else { "--results" },
                args.grids.len()
            )));
        }
        // A queue, as `lierl run A B …` runs it: each grid's plan in order (every grid read and
        // checked first, so that a mistake in the last is found before anything is printed).
        let grids = args.grids.iter().map(|path| load_selected(path, None, args.queue.seeds.as_ref(), &args.queue.set)).collect::<Result<Vec<_>, _>>()?;
        let mut left = 0;
        for (k, (path, grid)) in args.grids.iter().zip(&grids).enumerate() {
            lierl::outln!("{}== grid {} of {}: {} ==", if k > 0 { "\n" } else { "" }, k + 1, grids.len(), path.display());
            left += plan_grid(grid, &args)?;
        }
        lierl::outln!("\nqueue: {left} job(s) left in {} grids, run one grid after the other by `lierl run` with the same grids", grids.len());
        return Ok(ExitCode::SUCCESS);
    }
    let grid = load_selected(&args.grids[0], args.queue.results.clone(), args.queue.seeds.as_ref(), &args.queue.set)?;
    plan_grid(&grid, &args).map(|_| ExitCode::SUCCESS)
}

/// One grid's plan (its job table, counts and estimates, or with `--json` the table as JSON); returns
/// how many of its jobs are left.
pub fn plan_grid(grid: &Grid, args: &PlanArgs) -> Result<usize, BadInput> {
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
    if !grid.overrides.is_empty() {
        let set: Vec<String> = grid.layout().overrides.iter().map(|o| format!("--set {o}")).collect();
        lierl::outln!("with {} over every job's settings", set.join(" "));
    }
    for line in variant_lines(grid, &states) {
        lierl::outln!("{line}");
    }
    let todo: Vec<&Job> = states.iter().filter(|(_, s)| !matches!(s, JobState::Done)).map(|(j, _)| j).collect();
    let prior = || lierl::estimate::Prior::for_results(&grid.results);
    if !todo.is_empty() {
        // The estimates `lierl run` would start these jobs by (the finished jobs of the seeds
        // `--seeds` leaves out measure rates too).
        let finished = states.iter().filter(|(_, s)| matches!(s, JobState::Done)).map(|(j, _)| j.clone());
        let jobs = finished.chain(finished_of_other_seeds(grid)?).collect();
        let estimates = lierl::estimate::JobEstimates::new(jobs, &grid.results, args.queue.cores_per_worker as u64);
        let rates = estimates.task_rates();
        let workers = local::core_slots(&local::available_cores(), args.queue.cores_per_worker, args.queue.workers).len();
        for line in estimates.describe_tasks(&todo, workers.min(todo.len())) {
            lierl::outln!("{line}");
        }
        // Before a task has a measured rate on this machine (and beside it, to compare): the prior from other sweeps.
        if todo.iter().any(|j| !rates.contains_key(j.task.name())) || rates.values().all(|r| r.jobs < 3 || !r.other_cpus.is_empty() || !r.here) {
            let prior = prior();
            let threads = args.queue.cores_per_worker as u64;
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
        let workers = local::core_slots(&local::available_cores(), args.queue.cores_per_worker, args.queue.workers).len();
        let lines = runtime()?
            .block_on(lierl::estimate::calibrate::measure(grid, &todo, args.queue.cores_per_worker, workers.min(todo.len())))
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
    let variant = |job: &Job| if grid.variants.is_empty() { String::new() } else { format!("  {}", job.variant) };
    let header = if grid.variants.is_empty() { "" } else { "  variant" };
    let header = format!("{:<18} {:<10} {:<10} {:<10} {:>5} {:>10}  state    {header}", "job", "task", "state", "action", "seed", "steps");
    lierl::outln!("\n{}", header.trim_end());
    for (job, state) in &listed {
        let state = state_name(state);
        let line = format!(
            "{:<18} {:<10} {:<10} {:<10} {:>5} {:>10}  {state:<8} {}",
            job.job_id, job.task, job.state_repr, job.action_repr, job.seed, job.total_steps, variant(job)
        );
        lierl::outln!("{}", line.trim_end());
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


/// A grid with axes: per variant (the baseline first named) its jobs, done and left, and the jobs
/// it shares with an earlier variant.
pub fn variant_lines(grid: &Grid, states: &[(Job, JobState)]) -> Vec<String> {
    if grid.variants.is_empty() {
        return Vec::new();
    }
    let paths = |v: &lierl::grid::Variant| v.settings.iter().map(|(p, _)| p.clone()).collect::<Vec<_>>();
    let first = paths(&grid.variants[0]);
    let of = if !first.is_empty() && grid.variants.iter().all(|v| paths(v) == first) {
        format!("of {}", first.join(" × "))
    } else {
        "listed in [[variants]]".to_string()
    };
    let width = grid.variants.iter().map(|v| v.name.chars().count()).max().unwrap_or(0);
    let mut lines = vec![format!(
        "{} variant(s) {of}, each in its folder under {} (the report compares each with the baseline, {}):",
        grid.variants.len(),
        grid.results.display(),
        grid.baseline.as_deref().unwrap_or("the first"),
    )];
    for v in &grid.variants {
        let of: Vec<&JobState> = states.iter().filter(|(j, _)| j.variant == v.name).map(|(_, s)| s).collect();
        let done = of.iter().filter(|s| matches!(s, JobState::Done)).count();
        let shared = grid.shared.iter().filter(|job| job.variant == v.name).count();
        let shared = if shared > 0 { format!(", {shared} shared with an earlier variant (the same settings, run there)") } else { String::new() };
        lines.push(format!("  {:<width$}  {} job(s), {done} done, {} left{shared}", v.name, of.len(), of.len() - done));
    }
    lines
}
