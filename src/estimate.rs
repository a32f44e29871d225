//! Cost estimates for `lierl plan`: the measured wall seconds per env step of finished jobs (per
//! task; a job's cost is close to linear in its env steps at fixed settings) applied to the jobs
//! that are left.

use std::collections::BTreeMap;
use std::path::Path;

use crate::job::Job;

/// Measured seconds per env step, by task, from the `result.json` of finished jobs.
pub fn measured_rates<'a>(done: impl Iterator<Item = &'a Job>, results: &Path) -> BTreeMap<String, (f64, usize)> {
    let mut samples: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for job in done {
        let Ok(text) = std::fs::read_to_string(job.dir(results).join("result.json")) else { continue };
        let Ok(value) = serde_json::from_str::<serde_json::Value>(&text) else { continue };
        let (Some(wall), Some(steps)) = (value["wall_seconds"].as_f64(), value["total_steps"].as_f64()) else { continue };
        if steps > 0.0 {
            samples.entry(job.task.clone()).or_default().push(wall / steps);
        }
    }
    samples
        .into_iter()
        .map(|(task, mut rates)| {
            rates.sort_by(|a, b| a.total_cmp(b));
            let median = rates[rates.len() / 2];
            (task, (median, rates.len()))
        })
        .collect()
}

/// Human-readable duration: "42 s", "3.5 min", "2.1 h", "4.0 days".
pub fn human(seconds: f64) -> String {
    match seconds {
        s if s < 120.0 => format!("{s:.0} s"),
        s if s < 7200.0 => format!("{:.1} min", s / 60.0),
        s if s < 172_800.0 => format!("{:.1} h", s / 3600.0),
        s => format!("{:.1} days", s / 86_400.0),
    }
}

/// Lines describing the remaining cost of `todo` on `workers` parallel workers.
pub fn describe(todo: &[&Job], rates: &BTreeMap<String, (f64, usize)>, workers: usize) -> Vec<String> {
    let mut by_task: BTreeMap<&str, (u64, usize)> = BTreeMap::new();
    for job in todo {
        let entry = by_task.entry(job.task.as_str()).or_default();
        entry.0 += job.total_steps;
        entry.1 += 1;
    }
    let mut lines = Vec::new();
    let mut total = 0.0;
    let mut unknown = false;
    for (task, (steps, jobs)) in &by_task {
        match rates.get(*task) {
            Some((rate, n)) => {
                let seconds = *steps as f64 * rate;
                total += seconds;
                lines.push(format!(
                    "  {task}: {jobs} job(s) left, {} of worker time at the median measured rate of {n} finished job(s)",
                    human(seconds)
                ));
            }
            None => {
                unknown = true;
                lines.push(format!("  {task}: {jobs} job(s) left, no finished job to measure a rate from yet"));
            }
        }
    }
    if total > 0.0 {
        lines.push(format!(
            "  estimate: {} on {workers} worker(s){}",
            human(total / workers.max(1) as f64),
            if unknown { " for the tasks with a measured rate" } else { "" }
        ));
    }
    lines
}
