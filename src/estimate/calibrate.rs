//! `lierl plan --calibrate`: one short run per kind of job in the grid (task, action representation,
//! algorithm, precision, batch — what sets the cost of an update beyond its multiply-adds, e.g. the
//! matrix head's SVD), measured on this machine with the real worker, then scaled to every job left:
//! its update work at the calibrated seconds per unit, its env steps at the calibrated rollout rate,
//! its evaluations at the calibrated seconds per evaluation. Worker start-up (a few seconds per job)
//! is left out.

use std::collections::BTreeMap;
use std::path::Path;

use super::prior::{update_work_per_sample, updates, CostShape};
use crate::job::Job;

/// `plan --calibrate`: the short runs of [`jobs`] on one local worker of `cores` cores, in a
/// temporary results directory (removed after), and the lines of the estimate they give for
/// `todo` on `workers` workers.
pub async fn measure(grid: &crate::grid::Grid, todo: &[&Job], cores: usize, workers: usize) -> anyhow::Result<Vec<String>> {
    use crate::backend::{self, local::Local, Launch};
    use crate::text::human;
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
