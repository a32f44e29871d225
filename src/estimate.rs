//! Cost estimates, for `lierl plan` and for `lierl run` (its opening line, and which jobs fit a
//! `--time-budget`): the measured wall seconds per env step of finished jobs (per task, and per kind of
//! job where that is known; a job's cost is close to linear in its env steps at fixed settings), from the
//! jobs that ran on this machine since it booted where there are any, else on its CPU model, applied
//! to the jobs that are left;
//! and, before a sweep has finished any job, a prior estimate from the finished jobs of other sweeps on
//! this machine (`Prior`): their seconds per unit of gradient-update work and per env step outside the
//! updates, scaled to the new settings (a task only other CPUs ran: its time outside the updates scaled
//! to this CPU through a task both ran, `borrowed_tasks`).

use std::collections::BTreeMap;
use std::path::Path;

use crate::job::{ActionRepresentation, Job, Representation, Task};

/// A task's measured seconds per env step: the median over its finished jobs, from those that ran on
/// this machine since it booted where there are any, else on its CPU model (a job's cost depends on
/// the CPU as much as on its settings: a task-A run took ~3.5× as long on an AVX2-only AMD EPYC as on
/// an AMX Xeon, and ~1.7× as long on one AMD EPYC VM as on another).
#[derive(Debug, Clone, PartialEq)]
pub struct Rate {
    pub seconds_per_step: f64,
    pub jobs: usize,
    /// How many of those jobs count at their CPU seconds, not their wall seconds: one-thread runs
    /// that other work shared a core with ([`crate::store::alone_seconds`]).
    pub shared: usize,
    /// Where none of the task's finished jobs ran on this machine's CPU model: the models they ran on
    /// ("not recorded" for jobs from before the record); empty where the rate is this CPU's own.
    pub other_cpus: Vec<String>,
    /// Whether the jobs ran on this machine since it booted ([`crate::store::ran_here_since`]).
    pub here: bool,
}

/// Where a finished job ran: the CPU model it recorded (None: not recorded) and whether on this
/// machine since it booted.
#[derive(Debug, Clone, PartialEq)]
pub struct Origin {
    pub cpu: Option<String>,
    pub here: bool,
}

impl Origin {
    /// The origin of the finished job in `dir` with result `result` (`boot`: [`crate::store::boot_time`]);
    /// a job whose result names another CPU model than this machine's did not run here, whatever
    /// its provenance says.
    pub fn of(dir: &Path, result: &serde_json::Value, boot: Option<&str>) -> Origin {
        let cpu = crate::store::recorded_cpu(dir, result);
        let this_model = match (&cpu, crate::backend::local::cpu_model()) {
            (Some(theirs), Some(ours)) => *theirs == ours,
            _ => true,
        };
        let here = this_model && boot.is_some_and(|b| crate::store::ran_here_since(dir, b));
        Origin { cpu, here }
    }
}

/// What [`on_this_machine`] keeps of a set of measurements.
pub struct Picked<T> {
    pub values: Vec<T>,
    /// As [`Rate::other_cpus`].
    pub other_cpus: Vec<String>,
    /// As [`Rate::here`].
    pub here: bool,
}

/// Of `entries` (where each was measured, and what), those measured on this machine since it booted
/// where there are any, else those on its CPU model ([`on_this_cpu`]).
pub fn on_this_machine<T>(entries: Vec<(Origin, T)>, this_cpu: Option<&str>) -> Picked<T> {
    if entries.iter().any(|(origin, _)| origin.here) {
        let values = entries.into_iter().filter(|(origin, _)| origin.here).map(|(_, t)| t).collect();
        return Picked { values, other_cpus: Vec::new(), here: true };
    }
    let (values, other_cpus) = on_this_cpu(entries.into_iter().map(|(origin, t)| (origin.cpu, t)).collect(), this_cpu);
    Picked { values, other_cpus, here: false }
}

/// Of `entries` (the CPU model each was measured on, and what was measured), those measured on
/// `this_cpu` where there are any, else all of them with the models they come from (see
/// [`Rate::other_cpus`]). Where this machine's model is unknown, all of them count as its own.
pub fn on_this_cpu<T>(entries: Vec<(Option<String>, T)>, this_cpu: Option<&str>) -> (Vec<T>, Vec<String>) {
    let Some(this) = this_cpu else { return (entries.into_iter().map(|(_, t)| t).collect(), Vec::new()) };
    if entries.iter().any(|(cpu, _)| cpu.as_deref() == Some(this)) {
        return (entries.into_iter().filter(|(cpu, _)| cpu.as_deref() == Some(this)).map(|(_, t)| t).collect(), Vec::new());
    }
    let mut models: Vec<String> = entries.iter().map(|(cpu, _)| cpu.clone().unwrap_or_else(|| "not recorded".into())).collect();
    models.sort();
    models.dedup();
    (entries.into_iter().map(|(_, t)| t).collect(), models)
}

/// Where one finished job ran, and its seconds per env step with its cores to itself (see
/// [`crate::store::alone_seconds`]), and whether other work shared them.
type Sample<'a> = (&'a Job, Origin, Measured);

/// Seconds per env step, and whether they are a shared run's CPU seconds.
type Measured = (f64, bool);

/// Each finished job's sample (jobs without a readable result.json are left out).
fn samples<'a>(done: impl Iterator<Item = &'a Job>, results: &Path) -> Vec<Sample<'a>> {
    let mut samples = Vec::new();
    let boot = crate::store::boot_time();
    for job in done {
        let Ok(text) = std::fs::read_to_string(job.dir(results).join("result.json")) else { continue };
        let Ok(value) = serde_json::from_str::<serde_json::Value>(&text) else { continue };
        let (Some(alone), Some(wall), Some(steps)) = (crate::store::alone_seconds(&value), value["wall_seconds"].as_f64(), value["total_steps"].as_f64()) else { continue };
        if steps > 0.0 {
            samples.push((job, Origin::of(&job.dir(results), &value, boot.as_deref()), (alone / steps, alone != wall)));
        }
    }
    samples
}

/// The median rate per key of `samples` (key, where it ran, seconds per env step), this machine's
/// where it has any, else this CPU's ([`on_this_machine`]).
fn median_rates<K: Ord>(samples: impl Iterator<Item = (K, Origin, Measured)>, this_cpu: Option<&str>) -> BTreeMap<K, Rate> {
    let mut by_key: BTreeMap<K, Vec<(Origin, Measured)>> = BTreeMap::new();
    for (key, origin, measured) in samples {
        by_key.entry(key).or_default().push((origin, measured));
    }
    by_key
        .into_iter()
        .map(|(key, entries)| {
            let Picked { values: mut rates, other_cpus, here } = on_this_machine(entries, this_cpu);
            rates.sort_by(|a, b| a.0.total_cmp(&b.0));
            let median = rates[rates.len() / 2].0;
            let shared = rates.iter().filter(|r| r.1).count();
            (key, Rate { seconds_per_step: median, jobs: rates.len(), shared, other_cpus, here })
        })
        .collect()
}

/// "measured on Intel Xeon …, not on this machine's AMD EPYC: …": why a rate from `models` (see
/// [`Rate::other_cpus`]) may be far off here.
fn another_cpu(models: &[String]) -> String {
    let theirs = if models == ["not recorded"] { "CPUs not recorded (jobs from before the record)".to_string() } else { models.join(", ") };
    let here = crate::backend::local::cpu_model().unwrap_or_else(|| "unknown".into());
    format!("measured on {theirs}, not on this machine's {here}: a CPU of another kind can be several times faster or slower")
}

/// Estimates for `lierl run` (its opening line, and `--time-budget`): a job's seconds are the env steps it has left at its
/// task's measured rate (the sweep's finished jobs, this CPU's where there are any), else at the prior
/// from other sweeps (on `threads` torch threads); a job with neither has none. Asked again each time
/// a job is about to start, so that the jobs finished meanwhile — the first ones on a new machine —
/// count.
pub struct JobEstimates {
    jobs: Vec<Job>,
    results: std::path::PathBuf,
    threads: u64,
    cpu: Option<String>,
    prior: std::sync::OnceLock<Prior>,
}

/// What sets a job's cost per env step beyond its task: the calibration's kinds (task, action
/// representation, algorithm, update precision, batch) and the network.
type Kind = ((String, String, String, String, u64), Vec<u64>);

fn kind(job: &Job) -> Kind {
    (calibrate::kind(job), job.algorithm.net_arch.clone())
}

/// The measured rates by task, and by kind where jobs of the kind finished on this CPU.
struct Rates {
    by_task: BTreeMap<String, Rate>,
    by_kind: BTreeMap<Kind, Rate>,
    /// The sweep's finished jobs' median start-up ([`crate::store::startup_seconds`]), where any says.
    startup: Option<f64>,
}

/// A job and its estimate (seconds, and where they come from; None: no estimate).
type JobEstimate<'a> = (&'a Job, Option<(f64, Source)>);

/// Where an estimate comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Source {
    /// `by_kind`: at the rate of the job's own kind, not its task's.
    Measured { other_cpu: bool, by_kind: bool },
    /// `over_measured`: the seconds at this sweep's own rate, where the prior took its place — the
    /// rate ran before this machine booted (on another machine of its CPU model, perhaps), the
    /// prior's references here.
    Prior { other_cpu: bool, over_measured: Option<f64> },
}

impl JobEstimates {
    /// For the jobs of a grid (all of them: the finished ones give the rates) in `results`.
    pub fn new(jobs: Vec<Job>, results: &Path, threads: u64) -> JobEstimates {
        let cpu = crate::backend::local::cpu_model();
        JobEstimates { jobs, results: results.to_path_buf(), threads, cpu, prior: Default::default() }
    }

    /// A job's estimate: its env steps left at the rate below, plus a worker's start-up (the interpreter,
    /// torch, the environments: ~3–5 s a job measured, all of a small job's time), from the same jobs
    /// as the rate: the sweep's own finished ones, or the prior's references.
    fn estimate(&self, job: &Job, rates: &Rates) -> Option<(f64, Source)> {
        let (seconds, source) = self.steps_estimate(job, rates)?;
        let startup = match source {
            Source::Measured { .. } => rates.startup.unwrap_or(0.0),
            Source::Prior { .. } => self.prior.get_or_init(|| Prior::for_results(&self.results)).startup(),
        };
        Some((seconds + startup, source))
    }

    fn steps_estimate(&self, job: &Job, rates: &Rates) -> Option<(f64, Source)> {
        let done = crate::store::steps_done(job, &self.results);
        let left = job.total_steps.saturating_sub(done) as f64;
        // The finished jobs of its own kind first (a matrix action's update costs ~1.3× a tangent's),
        // on this CPU; else its task's. Measured on this machine since it booted, they stand; measured
        // before, they give way to a prior from jobs that ran here (a machine of the same CPU model
        // can be ~1.7× faster or slower).
        let own_kind = rates.by_kind.get(&kind(job)).filter(|r| r.other_cpus.is_empty());
        let by_task = rates.by_task.get(job.task.name());
        let measured = |rate: &Rate| {
            let by_kind = own_kind.is_some_and(|own| std::ptr::eq(own, rate));
            (rate.seconds_per_step * left, Source::Measured { other_cpu: !rate.other_cpus.is_empty(), by_kind })
        };
        if let Some(rate) = own_kind.filter(|r| r.here).or(by_task.filter(|r| r.here)) {
            return Some(measured(rate));
        }
        let prior = self.prior.get_or_init(|| Prior::for_results(&self.results));
        let scaled = || {
            let (seconds, _, _) = prior.seconds(job, self.threads)?;
            Some(seconds * left / job.total_steps.max(1) as f64)
        };
        let own = own_kind.or(by_task);
        if prior.here {
            if let Some(seconds) = scaled() {
                return Some((seconds, Source::Prior { other_cpu: false, over_measured: own.map(|rate| measured(rate).0) }));
            }
        }
        if let Some(rate) = own {
            return Some(measured(rate));
        }
        let other_cpu = !prior.other_cpus.is_empty() || prior.borrowed.iter().any(|b| b.task == job.task.name());
        Some((scaled()?, Source::Prior { other_cpu, over_measured: None }))
    }

    /// The rates of the jobs finished by now.
    fn rates(&self) -> Rates {
        let samples = samples(self.jobs.iter(), &self.results);
        let cpu = self.cpu.as_deref();
        let mut startups: Vec<f64> = samples.iter().filter_map(|(job, _, _)| crate::store::startup_seconds(&job.dir(&self.results))).collect();
        startups.sort_by(f64::total_cmp);
        Rates {
            by_task: median_rates(samples.iter().map(|(job, o, m)| (job.task.to_string(), o.clone(), *m)), cpu),
            by_kind: median_rates(samples.iter().map(|(job, o, m)| (kind(job), o.clone(), *m)), cpu),
            startup: startups.get(startups.len() / 2).copied(),
        }
    }

    /// The estimated seconds of each of `jobs` from what has finished by now (None: no estimate);
    /// the finished jobs are read once for all of them.
    pub fn seconds(&self, jobs: &[&Job]) -> Vec<Option<f64>> {
        let rates = self.rates();
        jobs.iter().map(|job| self.estimate(job, &rates).map(|(seconds, _)| seconds)).collect()
    }

    /// "estimate for the 12 job(s) left: 2.9 h of worker time, 1.5 h on 2 worker(s) (10 from this
    /// sweep's measured rates, 2 from other sweeps'); 4 of them fit the 1.5 h of the time budget left
    /// on 2 worker(s)" — the budget part where `left` (seconds of it) is given: how many of the jobs,
    /// started in queue order on the worker free first and each only while its estimate fits what is
    /// left then (`backend::fits`, as the scheduler starts them), finish within the budget. Also
    /// returned: how many fit on their own (all, without a budget), so that 0 means none can start.
    /// `busy`: when each of the queue's workers is free of the jobs queued before these (seconds from
    /// now; all zero for the first grid), advanced by these jobs, so that a queue's later grid is told
    /// how many of its jobs finish after the earlier ones.
    pub fn describe(&self, todo: &[Job], workers: usize, left: Option<f64>, busy: &mut [f64]) -> (String, usize) {
        let rates = self.rates();
        let estimates: Vec<Option<(f64, Source)>> = todo.iter().map(|job| self.estimate(job, &rates)).collect();
        let count = |keep: &dyn Fn(&Source) -> bool| estimates.iter().flatten().filter(|(_, s)| keep(s)).count();
        let measured = count(&|s| matches!(s, Source::Measured { .. }));
        let scaled = count(&|s| matches!(s, Source::Prior { .. }));
        let other_cpu = count(&|s| matches!(s, Source::Measured { other_cpu: true, .. } | Source::Prior { other_cpu: true, .. })) > 0;
        let over_measured = count(&|s| matches!(s, Source::Prior { over_measured: Some(_), .. }));
        let none = todo.len() - measured - scaled;
        let mut parts = Vec::new();
        if measured > 0 {
            let shared: usize = rates.by_task.values().map(|r| r.shared).sum();
            let at_cpu = if shared > 0 { format!(", {shared} of whose finished runs count at their CPU seconds: other work shared their core") } else { String::new() };
            parts.push(format!("{measured} from this sweep's measured rates{at_cpu}"));
        }
        if scaled > 0 {
            let over = match over_measured {
                0 => String::new(),
                n => format!(
                    "; {n} of them over this sweep's own rates, measured before this machine booted (on another machine of its CPU model, perhaps), as the prior's jobs ran here"
                ),
            };
            parts.push(format!("{scaled} from other sweeps' (the prior){over}"));
        }
        if none > 0 {
            parts.push(format!("{none} without one"));
        }
        let total: f64 = estimates.iter().flatten().map(|(seconds, _)| seconds).sum();
        if measured + scaled == 0 {
            // Nothing to scale from: no finished job of this kind anywhere the prior looks.
            let mut line = format!("no estimate yet for the {} job(s) left: no finished job of their kind to measure a rate from", todo.len());
            if left.is_some() {
                line.push_str("; under the time budget they start while it lasts, with no estimate to hold them to");
            }
            return (line, todo.len());
        }
        let mut line = format!(
            "estimate for the {} job(s) left: {} of worker time, {} on {workers} worker(s) ({})",
            todo.len(),
            human(total),
            human(total / workers.max(1) as f64),
            parts.join(", ")
        );
        if other_cpu {
            line.push_str(", some measured on another CPU model than this machine's: they may be far off until jobs finish here");
        }
        let mut fit = todo.len();
        if let Some(left) = left {
            let seconds: Vec<Option<f64>> = estimates.iter().map(|e| e.map(|(seconds, _)| seconds)).collect();
            fit = seconds.iter().filter(|s| crate::backend::fits(**s, left)).count();
            line.push_str(&format!(
                "; {} of them fit the {} of the time budget left on {workers} worker(s)",
                packed(&seconds, busy, left),
                human(left)
            ));
        }
        (line, fit)
    }

    /// The measured rates by task, as [`JobEstimates::describe_tasks`] reads them.
    pub fn task_rates(&self) -> BTreeMap<String, Rate> {
        self.rates().by_task
    }

    /// `lierl plan`'s lines: per task, the jobs left and their worker time — the sum of the very
    /// estimates `lierl run` starts them by (each job's env steps left, at its kind's or its task's
    /// measured rate, or at the prior: [`JobEstimates::describe`]) — and where the estimates come
    /// from; then the total on `workers` workers.
    pub fn describe_tasks(&self, todo: &[&Job], workers: usize) -> Vec<String> {
        let rates = self.rates();
        let mut by_task: BTreeMap<&str, Vec<JobEstimate>> = BTreeMap::new();
        for job in todo {
            by_task.entry(job.task.name()).or_default().push((job, self.estimate(job, &rates)));
        }
        let mut lines = Vec::new();
        let (mut total, mut unknown) = (0.0, false);
        for (task, jobs) in &by_task {
            let n = jobs.len();
            let estimated: Vec<(f64, Source)> = jobs.iter().filter_map(|(_, e)| *e).collect();
            if estimated.is_empty() {
                unknown = true;
                lines.push(format!("  {task}: {n} job(s) left, no finished job to measure a rate from yet"));
                continue;
            }
            let seconds: f64 = estimated.iter().map(|(s, _)| s).sum();
            total += seconds;
            let mut line = format!("  {task}: {n} job(s) left, {} of worker time", human(seconds));
            let measured = estimated.iter().filter(|(_, s)| matches!(s, Source::Measured { .. })).count();
            let by_kind = estimated.iter().filter(|(_, s)| matches!(s, Source::Measured { by_kind: true, .. })).count();
            let prior = estimated.len() - measured;
            let rate = rates.by_task.get(*task);
            if let Some(rate) = rate.filter(|_| measured > 0) {
                line.push_str(&format!(" at the median measured rate of {} finished job(s)", rate.jobs));
                if rate.shared > 0 {
                    line.push_str(&format!(" ({} of them at their CPU seconds: other work shared their core)", rate.shared));
                }
                if !rate.other_cpus.is_empty() {
                    line.push_str(&format!(" ({})", another_cpu(&rate.other_cpus)));
                } else if !rate.here && crate::store::boot_time().is_some() {
                    line.push_str(" (measured before this machine booted: on another machine of its CPU model, perhaps, which can be ~2× faster or slower)");
                }
                match by_kind {
                    0 => {}
                    k if k == n => line.push_str("; each job at its own kind's rate (action, algorithm, precision and batch)"),
                    k => line.push_str(&format!("; {k} of the {n} at their own kind's rate (action, algorithm, precision and batch)")),
                }
            }
            if prior > 0 {
                let of = if measured > 0 { format!("; {prior} of them") } else { String::new() };
                // What the sweep's own rates, measured before the boot, say of the jobs the prior took over.
                let over: Vec<f64> = estimated.iter().filter_map(|(_, s)| match s { Source::Prior { over_measured, .. } => *over_measured, _ => None }).collect();
                match rate.filter(|_| !over.is_empty()) {
                    Some(rate) => {
                        let at_rate: f64 = over.iter().sum();
                        line.push_str(&format!(
                            "{of} at the prior from other sweeps' jobs that ran on this machine since it booted (below), in place \
                             of this sweep's median rate of {} finished job(s), measured before this machine booted (on another \
                             machine of its CPU model, perhaps): {} at that rate",
                            rate.jobs,
                            human(at_rate)
                        ));
                    }
                    None => line.push_str(&format!("{of} at the prior from other sweeps' finished jobs (below)")),
                }
            }
            if estimated.len() < n {
                line.push_str(&format!("; {} without an estimate", n - estimated.len()));
            }
            let partial = jobs.iter().filter(|(job, _)| crate::store::steps_done(job, &self.results) > 0).count();
            if partial > 0 {
                line.push_str(&format!("; for the env steps they have left ({partial} partly run)"));
            }
            lines.push(line);
        }
        if total > 0.0 {
            lines.push(format!(
                "  estimate: {} on {workers} worker(s){}",
                human(total / workers.max(1) as f64),
                if unknown { " for the tasks with an estimate" } else { "" }
            ));
        }
        lines
    }
}

/// How many of these jobs (estimated seconds, in queue order) finish within `left` seconds on the
/// workers, each free at `free` seconds from now (advanced by the jobs that start): each job goes to
/// the worker free first and starts only if it fits what is left then; one that does not is passed
/// over and the next tried (a job without an estimate always starts and is counted as taking no
/// time, as the scheduler cannot know better).
fn packed(seconds: &[Option<f64>], free: &mut [f64], left: f64) -> usize {
    if free.is_empty() {
        return 0;
    }
    let mut count = 0;
    for &estimate in seconds {
        let (worker, start) = free.iter().copied().enumerate().min_by(|a, b| a.1.total_cmp(&b.1)).expect("at least one worker");
        if crate::backend::fits(estimate, left - start) {
            free[worker] = start + estimate.unwrap_or(0.0);
            count += 1;
        }
    }
    count
}

use crate::text::human;

/// What a prior estimate is made from: finished jobs of other sweeps (their job.json and
/// result.json), reduced to two rates per torch thread count.
#[derive(Debug, Clone, Default)]
pub struct Prior {
    /// (torch threads, batch size, update precision, train seconds per unit of update work) of each
    /// reference job.
    train: Vec<(u64, u64, String, f64)>,
    /// (task, seconds per env step outside the gradient updates) of each reference job.
    other: Vec<(String, f64)>,
    /// How many reference jobs, and from how many results directories.
    pub jobs: usize,
    pub sources: Vec<String>,
    /// Where no reference job ran on this machine's CPU model: the models they ran on (as
    /// [`Rate::other_cpus`]); empty where the references are this CPU's own.
    pub other_cpus: Vec<String>,
    /// Whether the reference jobs ran on this machine since it booted (then they are the only ones
    /// counted: [`on_this_machine`]).
    pub here: bool,
    /// The tasks no reference job of this CPU ran, whose time outside the updates comes from other
    /// CPUs' jobs, scaled to this CPU (see [`borrowed_tasks`]).
    pub borrowed: Vec<Borrowed>,
    /// The reference jobs' start-ups ([`crate::store::startup_seconds`]).
    pub startups: Vec<f64>,
}

/// A task's time outside the gradient updates taken from jobs that ran on other CPU models, where
/// none of this CPU's reference jobs ran the task (tasks B and C of the reduced reproduction, run on
/// the Xeon, seen from the EPYC): each job's seconds per env step times its model's factor.
#[derive(Debug, Clone, PartialEq)]
pub struct Borrowed {
    pub task: String,
    /// The scaled seconds per env step, one per job.
    pub rates: Vec<f64>,
    /// (CPU model, or "not recorded"; how many of the jobs; the factor applied: this CPU's median
    /// seconds per env step outside the updates over that model's, on `through`, the task both ran
    /// most; None where they ran no task in common, so the rates are that CPU's unscaled).
    pub from: Vec<(String, usize, Option<(f64, String)>)>,
}

/// The CPU model [`Prior::from_dirs`] gives this machine's own reference jobs (since it booted), so
/// that [`borrowed_tasks`] scales other machines' through them.
const HERE: &str = "this machine (since it booted)";

/// (the CPU model of a reference job, (its update rate, (task, seconds per env step outside the updates))).
type Reference = (Option<String>, (Option<(u64, u64, String, f64)>, Option<(String, f64)>));

/// The tasks that only other CPUs' reference jobs ran, with their rates outside the updates scaled
/// to this CPU: a job of model M gets the factor median(this CPU's rate) / median(M's rate) on the
/// task this CPU and M both ran with the most of M's jobs (the time outside the updates is the
/// simulator, the evaluations and Python, all scalar code, so one CPU's factor carries over from
/// task to task far better than the updates' does). Empty where this CPU ran no reference job
/// (then every reference is another CPU's, [`on_this_cpu`]) or its model is unknown.
pub fn borrowed_tasks(references: &[Reference], this_cpu: Option<&str>) -> Vec<Borrowed> {
    let Some(this) = this_cpu else { return Vec::new() };
    // Seconds per env step outside the updates, by (CPU model, task).
    let mut rates: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    for (cpu, (_, other)) in references {
        if let Some((task, rate)) = other {
            let model = cpu.clone().unwrap_or_else(|| "not recorded".into());
            rates.entry((model, task.clone())).or_default().push(*rate);
        }
    }
    if !rates.keys().any(|(m, _)| m == this) {
        return Vec::new(); // no reference of this CPU: every one is another CPU's (`on_this_cpu`)
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let ours = |task: &str| rates.get(&(this.to_string(), task.to_string()));
    let mut borrowed: Vec<Borrowed> = Vec::new();
    for ((model, task), theirs) in rates.iter().filter(|((m, t), _)| m != this && ours(t).is_none()) {
        // Through the task both ran with the most of this model's jobs (ties: the first by name).
        let through = rates
            .iter()
            .filter(|((m, t), _)| m == model && ours(t).is_some())
            .max_by(|((_, a), x), ((_, b), y)| x.len().cmp(&y.len()).then(b.cmp(a)));
        let factor = through.map(|((_, t), v)| (median(ours(t).expect("a task this CPU ran")) / median(v), t.clone())).filter(|(f, _)| f.is_finite() && *f > 0.0);
        let scale = factor.as_ref().map_or(1.0, |(f, _)| *f);
        let entry = match borrowed.iter().position(|b| &b.task == task) {
            Some(i) => &mut borrowed[i],
            None => {
                borrowed.push(Borrowed { task: task.clone(), rates: Vec::new(), from: Vec::new() });
                borrowed.last_mut().expect("just pushed")
            }
        };
        entry.rates.extend(theirs.iter().map(|r| r * scale));
        entry.from.push((model.clone(), theirs.len(), factor));
    }
    borrowed.sort_by(|a, b| a.task.cmp(&b.task));
    borrowed
}

/// The settings a job's cost depends on, read from a job file of any schema.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct CostShape {
    pub task: Task,
    #[serde(with = "crate::job::by_name")]
    pub state_repr: Representation,
    #[serde(with = "crate::job::by_name")]
    pub action_repr: ActionRepresentation,
    pub total_steps: u64,
    pub algorithm: CostAlgorithm,
}

#[derive(Debug, Clone, serde::Deserialize)]
pub struct CostAlgorithm {
    pub name: String,
    pub train_freq: u64,
    pub gradient_steps: u64,
    pub learning_starts: u64,
    pub batch_size: u64,
    pub net_arch: Vec<u64>,
    /// float32 or bfloat16: bfloat16 updates run ~3× faster on an AMX CPU, so they are their own
    /// reference class (absent in old job files: float32).
    #[serde(default = "float32")]
    pub update_precision: String,
}

fn float32() -> String {
    "float32".into()
}

impl From<&Job> for CostShape {
    fn from(job: &Job) -> CostShape {
        let a = &job.algorithm;
        CostShape {
            task: job.task,
            state_repr: job.state_repr,
            action_repr: job.action_repr,
            total_steps: job.total_steps,
            algorithm: CostAlgorithm {
                name: a.name.to_string(),
                train_freq: a.train_freq,
                gradient_steps: a.gradient_steps,
                learning_starts: a.learning_starts,
                batch_size: a.batch_size,
                net_arch: a.net_arch.clone(),
                update_precision: a.update_precision.to_string(),
            },
        }
    }
}

/// Multiply-adds per sample of one gradient update (the unit in which update work is counted), in
/// forward passes of the actor (A) and a critic (C), a backward pass costing two forward passes
/// (weights and inputs) and one where only the inputs' gradients are needed: the target actor and
/// critics (A + kC, k critics), each critic's update (3C), and every `d`-th update the actor's (its
/// forward and backward, 3A, through the frozen first critic, 2C): A(1 + 3/d) + C(4k + 2/d). DDPG
/// (k = d = 1) is 4A + 6C, TD3 (k = d = 2, SB3's policy delay) 2.5A + 9C, ~1.15× DDPG's where
/// A ≈ C as in task A (measured on the AMD EPYC: ~1.15×).
pub fn update_work_per_sample(job: &CostShape) -> f64 {
    // The networks' sizes as the task defines them: observation ‖ desired goal in, the action out.
    let input = job.task.network_inputs(job.state_repr.size()) as f64;
    let action = (job.action_repr.size() + job.task.extra_actions()) as f64;
    let mlp = |inputs: f64, outputs: f64| {
        let mut sizes = vec![inputs];
        sizes.extend(job.algorithm.net_arch.iter().map(|&w| w as f64));
        sizes.push(outputs);
        sizes.windows(2).map(|w| w[0] * w[1]).sum::<f64>()
    };
    let (critics, delay) = if job.algorithm.name == "td3" { (2.0, 2.0) } else { (1.0, 1.0) };
    let (actor, critic) = (mlp(input, action), mlp(input + action, 1.0));
    actor * (1.0 + 3.0 / delay) + critic * (4.0 * critics + 2.0 / delay)
}

fn updates(job: &CostShape) -> f64 {
    let a = &job.algorithm;
    let calls = (job.total_steps.saturating_sub(a.learning_starts) / a.train_freq.max(1)) as f64;
    calls * a.gradient_steps as f64
}

impl Prior {
    /// The prior for a sweep in `results`: from the finished jobs of the sweeps beside it, else
    /// the committed ones (experiments/results), else results/ (see [`Prior::from_dirs`]).
    pub fn for_results(results: &Path) -> Prior {
        let mut roots: Vec<std::path::PathBuf> = Vec::new();
        let candidates = [results.parent().map(Path::to_path_buf), Some("experiments/results".into()), Some("results".into())];
        for root in candidates.into_iter().flatten() {
            let canonical = std::fs::canonicalize(&root).unwrap_or(root.clone());
            if root.is_dir() && !roots.iter().any(|r| std::fs::canonicalize(r).unwrap_or(r.clone()) == canonical) {
                roots.push(root);
            }
        }
        Prior::from_dirs(&roots, results, crate::backend::local::cpu_model().as_deref())
    }

    /// Read the finished jobs under the first of `roots` that has any (skipping `exclude`, the
    /// sweep being planned): the nearest sweeps first (those beside it), then the committed ones; of
    /// those, the ones that ran on `this_cpu` where there are any ([`on_this_cpu`]).
    pub fn from_dirs(roots: &[std::path::PathBuf], exclude: &Path, this_cpu: Option<&str>) -> Prior {
        let mut prior = Prior::default();
        let exclude = std::fs::canonicalize(exclude).ok();
        let boot = crate::store::boot_time();
        for root in roots {
            // The finished jobs of the sweeps at or directly in `root` (never a walk of whatever else a
            // results directory's parent holds: `--results /scratch/run` must not read all of /scratch).
            let Ok(sweeps) = crate::store::sweeps_in(root) else { continue };
            let dirs = sweeps.iter().flat_map(|(_, dir)| crate::store::finished_job_dirs(dir).unwrap_or_default());
            let mut references: Vec<(bool, Reference)> = Vec::new();
            for dir in dirs {
                if exclude.as_ref().is_some_and(|e| std::fs::canonicalize(&dir).is_ok_and(|d| d.starts_with(e))) {
                    continue;
                }
                let job: Option<CostShape> = std::fs::read_to_string(dir.join(crate::store::JOB_FILE)).ok().and_then(|t| serde_json::from_str(&t).ok());
                let result: Option<serde_json::Value> = std::fs::read_to_string(dir.join("result.json")).ok().and_then(|t| serde_json::from_str(&t).ok());
                let (Some(job), Some(result)) = (job, result) else { continue };
                prior.startups.extend(crate::store::startup_seconds(&dir));
                let num = |k: &str| result[k].as_f64();
                let (Some(train), Some(wall), Some(alone), Some(steps)) = (num("train_seconds"), num("wall_seconds"), crate::store::alone_seconds(&result), num("total_steps")) else { continue };
                // A run that other work shared a core with: its parts at the share of its wall time
                // it had the core ([`crate::store::alone_seconds`]).
                let (train, wall) = if wall > 0.0 { (train * alone / wall, alone) } else { (train, wall) };
                let threads = result["torch_threads"].as_u64().unwrap_or(1);
                let work = updates(&job) * job.algorithm.batch_size as f64 * update_work_per_sample(&job);
                let update_rate = (work > 0.0 && train > 0.0)
                    .then(|| (threads, job.algorithm.batch_size, job.algorithm.update_precision.clone(), train / work));
                let other_rate = (steps > 0.0).then(|| (job.task.to_string(), (wall - train).max(0.0) / steps));
                let origin = Origin::of(&dir, &result, boot.as_deref());
                references.push((origin.here, (origin.cpu, (update_rate, other_rate))));
            }
            if !references.is_empty() {
                // This machine's references (since it booted) stand as a model of their own where there
                // are any: the rest, other machines of its CPU model too, are then other CPUs', and a task
                // only they ran borrows their rates through a task both ran.
                let here = references.iter().any(|(h, _)| *h);
                let (this, labelled): (Option<&str>, Vec<Reference>) = if here {
                    (Some(HERE), references.into_iter().map(|(h, (cpu, rates))| (if h { Some(HERE.to_string()) } else { cpu }, rates)).collect())
                } else {
                    (this_cpu, references.into_iter().map(|(_, reference)| reference).collect())
                };
                let borrowed = borrowed_tasks(&labelled, this);
                let (references, other_cpus) = on_this_cpu(labelled, this);
                let used = references.len(); // this CPU's (the borrowed ones are named where they are used)
                for (train, other) in references {
                    prior.train.extend(train);
                    prior.other.extend(other);
                }
                for b in &borrowed {
                    prior.other.extend(b.rates.iter().map(|&r| (b.task.clone(), r)));
                }
                prior.jobs += used;
                prior.sources.push(format!("{} ({used})", root.display()));
                prior.other_cpus = other_cpus;
                prior.here = here;
                prior.borrowed = borrowed;
                break;
            }
        }
        prior
    }

    /// The reference jobs' median start-up, 0 without any.
    pub fn startup(&self) -> f64 {
        Self::median(self.startups.clone()).unwrap_or(0.0)
    }

    fn median(mut values: Vec<f64>) -> Option<f64> {
        values.sort_by(|a, b| a.total_cmp(b));
        values.get(values.len() / 2).copied()
    }

    /// Predicted wall seconds of `job` on `threads` torch threads, whether the update rate had to
    /// come from another thread count, and whether from another update precision.
    pub fn seconds(&self, job: &Job, threads: u64) -> Option<(f64, bool, bool)> {
        let job = &CostShape::from(job);
        // The closest references: the same precision, threads and batch (a larger batch uses the
        // cores better per sample), else the same precision and threads, else the same precision,
        // else any (a bfloat16 sweep with only float32 references is then estimated as float32).
        let pick = |keep: &dyn Fn(&(u64, u64, String, f64)) -> bool| Self::median(self.train.iter().filter(|r| keep(r)).map(|r| r.3).collect());
        let (batch, precision) = (job.algorithm.batch_size, &job.algorithm.update_precision);
        let same = |r: &(u64, u64, String, f64)| &r.2 == precision;
        let other_precision = !self.train.iter().any(same);
        let (train_rate, other_threads) = match pick(&|r| same(r) && r.0 == threads && r.1 == batch).or_else(|| pick(&|r| same(r) && r.0 == threads)) {
            Some(r) => (r, false),
            None => (pick(&|r| same(r) && r.1 == batch).or_else(|| pick(&same)).or_else(|| pick(&|_| true))?, !other_precision),
        };
        let other = Self::median(self.other.iter().filter(|(t, _)| t == job.task.name()).map(|(_, r)| *r).collect())?;
        let work = updates(job) * job.algorithm.batch_size as f64 * update_work_per_sample(job);
        Some((work * train_rate + other * job.total_steps as f64, other_threads, other_precision))
    }
}

/// "prior check: … the prior estimate said X, they took Y (×r)": the prior against the finished jobs'
/// own wall seconds (a shared one-thread run's CPU seconds, [`crate::store::alone_seconds`]), each at
/// the thread count it ran with; a prior from this machine's jobs against this machine's only. None
/// without references or results.
pub fn check_prior(finished: &[&Job], prior: &Prior, results: &Path) -> Option<String> {
    if prior.jobs == 0 {
        return None;
    }
    let (mut predicted, mut actual, mut n, mut shared, mut elsewhere) = (0.0, 0.0, 0usize, 0usize, 0usize);
    let mut ratios = Vec::new();
    let boot = crate::store::boot_time();
    for job in finished {
        let Ok(text) = std::fs::read_to_string(job.dir(results).join("result.json")) else { continue };
        let Ok(value) = serde_json::from_str::<serde_json::Value>(&text) else { continue };
        // A prior from this machine's jobs is checked against this machine's: another machine of
        // its CPU model can be ~1.7× faster or slower, which is not the prior's error.
        if prior.here && !Origin::of(&job.dir(results), &value, boot.as_deref()).here {
            elsewhere += 1;
            continue;
        }
        let (Some(wall), Some(alone), Some(threads)) = (value["wall_seconds"].as_f64(), crate::store::alone_seconds(&value), value["torch_threads"].as_u64()) else { continue };
        let Some((seconds, _, _)) = prior.seconds(job, threads) else { continue };
        predicted += seconds;
        actual += alone;
        ratios.push(seconds / alone);
        n += 1;
        shared += usize::from(alone != wall);
    }
    if n == 0 || actual <= 0.0 {
        return (elsewhere > 0).then(|| {
            format!(
                "  prior check: none — the prior is from jobs that ran on this machine since it booted, and none of this \
                 sweep's {elsewhere} finished job(s) did (another machine's seconds would check the machines, not the prior)"
            )
        });
    }
    ratios.sort_by(f64::total_cmp);
    let at_cpu = if shared > 0 { format!(" ({shared} of them at their CPU seconds: other work shared their core)") } else { String::new() };
    let here = match elsewhere {
        0 if prior.here => " (on this machine since it booted, as the prior's)".to_string(),
        0 => String::new(),
        k => format!(" that ran on this machine since it booted, as the prior's (not the {k} that ran before)"),
    };
    Some(format!(
        "  prior check: for the {n} finished job(s){here} the prior estimate (from other sweeps) said {}, they took {}{at_cpu} \
         ({:.2}×; per job {:.2}× to {:.2}×)",
        human(predicted),
        human(actual),
        predicted / actual,
        ratios[0],
        ratios[ratios.len() - 1]
    ))
}

/// The prior's total for `todo` (None where a task has no reference).
pub fn prior_total(todo: &[&Job], prior: &Prior, threads: u64) -> Option<f64> {
    todo.iter().map(|job| prior.seconds(job, threads).map(|(s, _, _)| s + prior.startup())).sum()
}

/// The measured-rate total for `todo` (None where a task has no finished job yet).
pub fn measured_total(todo: &[&Job], rates: &BTreeMap<String, Rate>) -> Option<f64> {
    todo.iter().map(|job| rates.get(job.task.name()).map(|r| r.seconds_per_step * job.total_steps as f64)).sum()
}

/// Lines of a prior estimate of `todo` (no finished job of the sweep to measure from), on `workers`
/// workers of `threads` torch threads each.
pub fn describe_prior(todo: &[&Job], prior: &Prior, workers: usize, threads: u64, results: &Path) -> Vec<String> {
    if prior.jobs == 0 {
        return vec!["  prior estimate: none (no finished job of any sweep under the results' parent, experiments/results \
                     or results/ to scale from; `lierl plan` measures the rate once the first job has finished)"
            .into()];
    }
    let (mut total, mut covered) = (0.0, 0usize);
    let mut missing: Vec<&str> = Vec::new();
    let mut other_threads = false;
    let mut other_precision: Vec<&str> = Vec::new();
    for job in todo {
        match prior.seconds(job, threads) {
            Some((s, o, p)) => {
                // The env steps it has left, as `lierl run` counts them (a partial job resumes).
                total += s * job.total_steps.saturating_sub(crate::store::steps_done(job, results)) as f64 / job.total_steps.max(1) as f64 + prior.startup();
                covered += 1;
                other_threads |= o;
                if p && !other_precision.contains(&job.algorithm.update_precision.name()) {
                    other_precision.push(job.algorithm.update_precision.name());
                }
            }
            None => {
                if !missing.contains(&job.task.name()) {
                    missing.push(job.task.name());
                }
            }
        }
    }
    if covered == 0 {
        return vec![format!(
            "  prior estimate: none — the {} finished job(s) of other sweeps ({}) are of other tasks than this grid's {}; \
             `lierl plan --calibrate` measures a short run of each kind of job, and `lierl plan` the rate once the first \
             job has finished",
            prior.jobs,
            prior.sources.join(", "),
            missing.join(", ")
        )];
    }
    let part = if covered < todo.len() { format!(" for {covered} of the {} jobs left", todo.len()) } else { String::new() };
    let mut lines = vec![format!(
        "  prior estimate{part}: {} of worker time, {} on {workers} worker(s) — scaled from {} finished job(s) of other sweeps \
         ({}): their seconds per unit of gradient-update work (batch × network size) and per env step outside the \
         updates, applied to these settings, and their start-up ({} a job; expect it within a factor of 2: docs/performance.md, \"Cost estimates\")",
        human(total),
        human(total / workers.max(1) as f64),
        prior.jobs,
        prior.sources.join(", "),
        human(prior.startup())
    )];
    if !prior.other_cpus.is_empty() {
        lines.push(format!("  ({})", another_cpu(&prior.other_cpus)));
    }
    if prior.here {
        lines.push("  (the reference jobs are those that ran on this machine since it booted)".to_string());
    }
    for b in prior.borrowed.iter().filter(|b| todo.iter().any(|j| j.task.name() == b.task)) {
        let from: Vec<String> = b
            .from
            .iter()
            .map(|(model, n, factor)| match factor {
                Some((f, through)) => format!("{n} job(s) on {model}, scaled by {f:.2}× (this CPU's time per env step outside the updates on {through} against theirs)"),
                None => format!("{n} job(s) on {model}, unscaled (no task both CPUs ran): a CPU of another kind can be several times faster or slower"),
            })
            .collect();
        lines.push(format!("  ({}: no reference job of this CPU ran it; its time outside the updates is from {})", b.task, from.join("; ")));
    }
    if other_threads {
        lines.push(format!("  (no reference job ran with {threads} torch thread(s): the update rate is from other thread counts)"));
    }
    if !other_precision.is_empty() {
        lines.push(format!(
            "  (no reference job ran with {} updates: their rate is another precision's, and bfloat16 runs ~3× faster than \
             float32 on an AMX CPU)",
            other_precision.join(", ")
        ));
    }
    if !missing.is_empty() {
        lines.push(format!("  (no reference job of task {}: those jobs are not in the estimate)", missing.join(", ")));
    }
    lines
}

/// `lierl plan --calibrate`: one short run per kind of job in the grid (task, action representation,
/// algorithm, precision, batch — what sets the cost of an update beyond its multiply-adds, e.g. the
/// matrix head's SVD), measured on this machine with the real worker, then scaled to every job left:
/// its update work at the calibrated seconds per unit, its env steps at the calibrated rollout rate,
/// its evaluations at the calibrated seconds per evaluation. Worker start-up (a few seconds per job)
/// is left out.
pub mod calibrate {
    use std::collections::BTreeMap;
    use std::path::Path;

    use super::{update_work_per_sample, updates, CostShape};
    use crate::job::Job;

    /// `plan --calibrate`: the short runs of [`jobs`] on one local worker of `cores` cores, in a
    /// temporary results directory (removed after), and the lines of the estimate they give for
    /// `todo` on `workers` workers.
    pub async fn measure(grid: &crate::grid::Grid, todo: &[&Job], cores: usize, workers: usize) -> anyhow::Result<Vec<String>> {
        use crate::backend::{self, local::Local, Launch};
        use super::human;
        let jobs = jobs(todo);
        let dir = std::env::temp_dir().join(format!("lierl-calibrate-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| anyhow::anyhow!("creating {}: {e}", dir.display()))?;
        let mut short = grid.clone();
        short.results = dir.clone();
        let options = backend::Options { cores_per_worker: cores, workers: Some(1), ..Default::default() };
        crate::errln!("calibrating: {} short run(s), one per kind of job (task, action, algorithm, precision, batch)…", jobs.len());
        let launch = Launch { command: backend::worker_command(grid, None), provenance: crate::store::Provenance::here() };
        let start = std::time::Instant::now();
        let stop = backend::StopRequests::listen()?;
        let part = backend::Part { grid: short, jobs: jobs.clone(), held: Vec::new(), launch, estimate: None };
        let outcomes = backend::follow_to_end(&mut Local::new(&options), &[part], &stop).await;
        let seconds = start.elapsed().as_secs_f64();
        let outcomes = match outcomes {
            Ok(Ok(outcomes)) => outcomes,
            Ok(Err(stopped)) => {
                let _ = std::fs::remove_dir_all(&dir);
                anyhow::bail!("calibration stopped: {}", stopped.message)
            }
            Err(e) => {
                let _ = std::fs::remove_dir_all(&dir);
                return Err(e);
            }
        };
        for outcome in outcomes.iter().filter(|o| o.failure.is_some()) {
            let f = outcome.failure.as_ref().expect("failed");
            crate::errln!("calibration run {} failed: {}\n{}", outcome.job.key(), f.exit, f.stderr_tail);
        }
        let rates = rates(&jobs, &dir);
        let _ = std::fs::remove_dir_all(&dir);
        let predicted: Vec<Option<f64>> = todo.iter().map(|j| self::seconds(j, &rates)).collect();
        let total: f64 = predicted.iter().flatten().sum();
        let missing = predicted.iter().filter(|p| p.is_none()).count();
        let mut lines = vec![format!(
            "  calibrated estimate: {} of worker time, {} on {workers} worker(s) of {cores} core(s) — from {} short run(s) \
             on this machine ({:.0} s in all); worker start-up (a few seconds per job) not included",
            human(total),
            human(total / workers.max(1) as f64),
            rates.len(),
            seconds
        )];
        if missing > 0 {
            lines.push(format!("  ({missing} job(s) of a kind whose calibration run failed are not in it)"));
        }
        Ok(lines)
    }

    /// The kind of a job, as far as its cost per unit of work goes.
    pub fn kind(job: &Job) -> (String, String, String, String, u64) {
        let a = &job.algorithm;
        (job.task.to_string(), job.action_repr.to_string(), a.name.to_string(), a.update_precision.to_string(), a.batch_size)
    }

    /// Env steps of a calibration run: three training calls after `learning_starts`, in whole steps
    /// of every env, at most the job's own length.
    pub fn steps(job: &Job) -> u64 {
        let a = &job.algorithm;
        let n = a.n_envs.max(1);
        let want = a.learning_starts + 3 * a.train_freq.max(1);
        (want.div_ceil(n) * n).min(job.total_steps)
    }

    /// One shortened copy of the first job of each kind (its own id; evaluated once, at the end;
    /// never checkpointed).
    pub fn jobs(todo: &[&Job]) -> Vec<Job> {
        let mut seen = BTreeMap::new();
        for job in todo {
            seen.entry(kind(job)).or_insert_with(|| {
                let mut short = (*job).clone();
                short.sweep = "calibration".into();
                short.total_steps = steps(job);
                short.eval.at_start = false;
                short.eval.every = short.total_steps;
                short.checkpoint.every = 0;
                short.job_id = short.identity();
                short
            });
        }
        seen.into_values().collect()
    }

    /// Seconds per unit of update work, per env step outside the updates, and per evaluation.
    #[derive(Debug, Clone, Copy)]
    pub struct Rates {
        pub train: f64,
        pub rollout: f64,
        pub evaluation: f64,
    }

    /// The rates of each kind from the finished calibration runs under `results`.
    pub fn rates(jobs: &[Job], results: &Path) -> BTreeMap<(String, String, String, String, u64), Rates> {
        let mut out = BTreeMap::new();
        for job in jobs {
            let Ok(text) = std::fs::read_to_string(job.dir(results).join("result.json")) else { continue };
            let Ok(value) = serde_json::from_str::<serde_json::Value>(&text) else { continue };
            let num = |k: &str| value[k].as_f64();
            let (Some(train), Some(rollout)) = (num("train_seconds"), num("rollout_seconds")) else { continue };
            let shape = CostShape::from(job);
            let work = updates(&shape) * job.algorithm.batch_size as f64 * update_work_per_sample(&shape);
            let evals = num("evaluations").unwrap_or(1.0).max(1.0);
            out.insert(
                kind(job),
                Rates {
                    train: if work > 0.0 { train / work } else { 0.0 },
                    rollout: rollout / job.total_steps.max(1) as f64,
                    evaluation: num("eval_seconds").unwrap_or(0.0) / evals * 160.0 / job.eval.episodes.max(1) as f64,
                },
            );
        }
        out
    }

    /// Predicted seconds of `job` from its kind's rates (None if its kind did not calibrate).
    pub fn seconds(job: &Job, rates: &BTreeMap<(String, String, String, String, u64), Rates>) -> Option<f64> {
        let r = rates.get(&kind(job))?;
        let shape = CostShape::from(job);
        let work = updates(&shape) * job.algorithm.batch_size as f64 * update_work_per_sample(&shape);
        let evaluations = job.total_steps / job.eval.every.max(1) + u64::from(job.eval.at_start);
        // The calibration's evaluation cost is per 160 episodes; this job's evaluations have its own count.
        let per_eval = r.evaluation * job.eval.episodes as f64 / 160.0;
        Some(work * r.train + job.total_steps as f64 * r.rollout + evaluations as f64 * per_eval)
    }
}

#[cfg(test)]
mod tests {
    use super::packed;

    /// A task only another CPU ran borrows its time outside the updates from that CPU's jobs, scaled
    /// by this CPU's rate over theirs on the task both ran most; a model with no task in common is
    /// taken unscaled, and tasks this CPU ran are never borrowed.
    #[test]
    fn a_task_only_another_cpu_ran_is_scaled_through_a_task_both_ran() {
        use super::{borrowed_tasks, Reference};
        let r = |cpu: Option<&str>, task: &str, rate: f64| -> Reference { (cpu.map(str::to_string), (None, Some((task.to_string(), rate)))) };
        let refs = vec![
            r(Some("here"), "direct", 3.0),
            r(Some("here"), "direct", 2.0),
            r(Some("here"), "direct", 4.0),
            r(Some("xeon"), "direct", 1.0),
            r(Some("xeon"), "direct", 1.5),
            r(Some("xeon"), "arm", 10.0),
            r(Some("xeon"), "arm", 20.0),
            r(Some("xeon"), "pickplace", 7.0),
            r(None, "pickplace", 5.0),
        ];
        let b = borrowed_tasks(&refs, Some("here"));
        assert_eq!(b.len(), 2, "{b:?}");
        // Medians (upper for even counts): here 3.0 on direct, the Xeon 1.5: a factor 2.
        assert_eq!((b[0].task.as_str(), b[0].rates.clone()), ("arm", vec![20.0, 40.0]));
        assert_eq!(b[0].from, vec![("xeon".to_string(), 2, Some((2.0, "direct".to_string())))]);
        assert_eq!(b[1].task, "pickplace");
        assert_eq!(b[1].from, vec![("not recorded".to_string(), 1, None), ("xeon".to_string(), 1, Some((2.0, "direct".to_string())))]);
        assert_eq!(b[1].rates, vec![5.0, 14.0]);
        assert!(borrowed_tasks(&refs, Some("elsewhere")).is_empty(), "no reference of this CPU: nothing to scale through");
        assert!(borrowed_tasks(&refs, None).is_empty());
    }

    /// TD3's update (two critics, the actor every second update) costs ~1.15× DDPG's on task A, as
    /// measured on the AMD EPYC (~23 against ~20 min a paper-scale job); the unit counts the actor's
    /// and the critics' passes, so a wider network or a larger state costs more.
    #[test]
    fn the_update_work_of_td3_is_a_little_more_than_ddpgs() {
        use super::{update_work_per_sample, ActionRepresentation, CostAlgorithm, CostShape, Task};
        let shape = |name: &str, state: &str, net: Vec<u64>| CostShape {
            task: Task::Direct,
            state_repr: state.parse().unwrap(),
            action_repr: ActionRepresentation::Tangent,
            total_steps: 200_000,
            algorithm: CostAlgorithm {
                name: name.into(),
                train_freq: 1600,
                gradient_steps: 40,
                learning_starts: 0,
                batch_size: 4096,
                net_arch: net,
                update_precision: "float32".into(),
            },
        };
        let paper = vec![256, 256, 256];
        let (ddpg, td3) = (update_work_per_sample(&shape("ddpg", "tangent", paper.clone())), update_work_per_sample(&shape("td3", "tangent", paper.clone())));
        assert!((1.10..1.20).contains(&(td3 / ddpg)), "TD3 / DDPG = {}", td3 / ddpg);
        assert!(update_work_per_sample(&shape("ddpg", "matrix", paper.clone())) > ddpg);
        assert!(update_work_per_sample(&shape("ddpg", "tangent", vec![512, 512, 512])) > 3.5 * ddpg);
    }

    #[test]
    fn packing_counts_the_jobs_that_finish_within_the_budget() {
        let idle = |workers: usize| vec![0.0; workers];
        // 18 jobs of 34 min, 2 workers, 40 min left: one round of 2, not 18 (each fits on its own).
        assert_eq!(packed(&[Some(34.0 * 60.0); 18], &mut idle(2), 40.0 * 60.0), 2);
        // Four rounds of 10 min fit 45 min on 2 workers; a fifth would start at 40 min with 5 left.
        assert_eq!(packed(&[Some(600.0); 10], &mut idle(2), 45.0 * 60.0), 8);
        // A long job that does not fit is passed over, shorter ones after it still start (backfill).
        assert_eq!(packed(&[Some(10.0), Some(1000.0), Some(10.0)], &mut idle(1), 60.0), 2);
        // Without an estimate a job always starts.
        assert_eq!(packed(&[None, None, None], &mut idle(1), 1.0), 3);
        assert_eq!(packed(&[Some(100.0)], &mut idle(2), 0.0), 0);
        // A queue's second grid starts where the first leaves the workers: three 30-min jobs on 2
        // workers leave one free at 30 min and one at 60; in 70 min a 30-min job of the next grid fits
        // on the first, a second does not.
        let mut busy = idle(2);
        assert_eq!(packed(&[Some(1800.0); 3], &mut busy, 70.0 * 60.0), 3);
        assert_eq!(busy, vec![3600.0, 1800.0]);
        assert_eq!(packed(&[Some(1800.0); 2], &mut busy, 70.0 * 60.0), 1);
    }
}
