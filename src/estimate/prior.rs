//! The prior estimate, before a sweep has finished a job: the finished jobs of other sweeps on this
//! machine (`Prior`), their seconds per unit of gradient-update work (`update_work_per_sample`, from the
//! job's `CostShape`) and per env step outside the updates, scaled to the new settings; a task only
//! other CPUs ran through a task both ran (`borrowed_tasks`); and its wording for `lierl plan`.

use std::collections::BTreeMap;
use std::path::Path;

use super::*;
use crate::job::{ActionRepresentation, Job, Representation, Task};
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
pub(super) type Reference = (Option<String>, (Option<(u64, u64, String, f64)>, Option<(String, f64)>));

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

pub(super) fn updates(job: &CostShape) -> f64 {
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
