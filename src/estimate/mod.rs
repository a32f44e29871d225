//! Cost estimates, for `lierl plan` and for `lierl run` (its opening line, and which jobs fit a
//! `--time-budget`): the measured wall seconds per env step of finished jobs (per task, and per kind of
//! job where that is known; a job's cost is close to linear in its env steps at fixed settings), from the
//! jobs that ran on this machine since it booted where there are any, else on its CPU model, applied
//! to the jobs that are left;
//! and, before a sweep has finished any job, a prior estimate from the finished jobs of other sweeps on
//! this machine (`Prior`): their seconds per unit of gradient-update work and per env step outside the
//! updates, scaled to the new settings (a task only other CPUs ran: its time outside the updates scaled
//! to this CPU through a task both ran, `borrowed_tasks`).
//!
//! This file holds the measured rates and the per-job estimates with their wording; `prior` the prior
//! and the cost shape of a job; `calibrate` `lierl plan --calibrate`'s short runs.

use std::collections::BTreeMap;
use std::path::Path;

use crate::job::Job;
use crate::text::human;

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

pub mod calibrate;
mod prior;

pub use prior::*;

#[cfg(test)]
mod tests {
    use super::packed;

    /// A task only another CPU ran borrows its time outside the updates from that CPU's jobs, scaled
    /// by this CPU's rate over theirs on the task both ran most; a model with no task in common is
    /// taken unscaled, and tasks this CPU ran are never borrowed.
    #[test]
    fn a_task_only_another_cpu_ran_is_scaled_through_a_task_both_ran() {
        use super::prior::{borrowed_tasks, Reference};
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
        use super::{update_work_per_sample, CostAlgorithm, CostShape};
        use crate::job::{ActionRepresentation, Task};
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
