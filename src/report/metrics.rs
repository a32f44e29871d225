//! The paper's three metrics per job, defined from its evaluations (`jobs_table`).

use std::path::PathBuf;

use anyhow::Result;
use polars::prelude::*;

use super::*;

/// One row per finished job: the grid columns, SPEC §5's metrics and the time split.
///
/// The paper's three metrics are defined here, from the job's evaluations (eval.csv, a row per
/// evaluation in the order they ran): the average success rate over all evaluations, and the
/// success rate and reward per step of the last one (the final policy). Each is the count it is
/// (successful episodes, steps short of the goal) divided once ([`exact::mean_of_counts`]), so runs
/// with the same counts tie to the bit, as the tests compare them. The worker's summary.csv
/// supplies the rest (the time split, the run's facts); its own `final_*` copies are not read.
pub fn jobs_table(dirs: &[PathBuf]) -> Result<Option<DataFrame>> {
    if dirs.is_empty() {
        return Ok(None);
    }
    let summary_paths: Vec<PathBuf> = dirs.iter().map(|d| d.join("summary.csv")).collect();
    let summaries = read_csvs(&summary_paths)?;
    // Summed in the order of each eval.csv: a parallel group-by would sum in an order that depends
    // on the thread split and differ in the last digit from one run to the next (the committed
    // figures must regenerate byte for byte).
    let evals = evaluations(dirs, &["job_id", "success_rate", "mean_reward"])?;
    let (ids, rates, rewards) = (column_strings(&evals, "job_id")?, column_f64(&evals, "success_rate")?, column_f64(&evals, "mean_reward")?);
    struct Metrics {
        id: String,
        rates: Vec<f64>,
        last_rate: Option<f64>,
        last_reward: Option<f64>,
    }
    let mut per_job: Vec<Metrics> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    for ((id, rate), reward) in ids.into_iter().zip(rates).zip(rewards) {
        let k = *index.entry(id.clone()).or_insert_with(|| {
            per_job.push(Metrics { id, rates: Vec::new(), last_rate: None, last_reward: None });
            per_job.len() - 1
        });
        let m = &mut per_job[k];
        if let Some(rate) = rate {
            m.rates.push(rate);
        }
        (m.last_rate, m.last_reward) = (rate, reward);
    }
    // Where each job ran: the runs of one sweep can come from machines of different CPU kinds, whose
    // seconds do not compare and whose numbers differ in the last bits.
    // And the share of its cores it had (below 1: other work on them, so its seconds are longer).
    let cpu_of: HashMap<String, (Option<String>, Option<f64>)> = dirs
        .iter()
        .filter_map(|d| {
            let value: serde_json::Value = serde_json::from_str(&fs::read_to_string(d.join("result.json")).ok()?).ok()?;
            Some((value.get("job_id")?.as_str()?.to_string(), (crate::store::recorded_cpu(d, &value), crate::store::cpu_share(&value))))
        })
        .collect();
    let metrics = DataFrame::new_infer_height(vec![
        Column::new("job_id".into(), per_job.iter().map(|m| m.id.clone()).collect::<Vec<_>>()),
        Column::new("avg_success_rate".into(), per_job.iter().map(|m| exact::mean_of_counts(&m.rates)).collect::<Vec<_>>()),
        Column::new("eval_final_success_rate".into(), per_job.iter().map(|m| m.last_rate.map(exact::as_fraction)).collect::<Vec<_>>()),
        Column::new("eval_final_mean_reward".into(), per_job.iter().map(|m| m.last_reward.map(exact::as_fraction)).collect::<Vec<_>>()),
        Column::new("cpu_model".into(), per_job.iter().map(|m| cpu_of.get(&m.id).and_then(|c| c.0.clone())).collect::<Vec<_>>()),
        Column::new("cpu_share".into(), per_job.iter().map(|m| cpu_of.get(&m.id).and_then(|c| c.1).map(|s| (s * 1000.0).round() / 1000.0)).collect::<Vec<_>>()),
    ])?;
    let mut jobs = summaries.join(&metrics, ["job_id"], ["job_id"], JoinArgs::new(JoinType::Left), None)?;
    // In place of the summary's copies (same position, so the table's columns keep their order).
    for (column, from) in [("final_success_rate", "eval_final_success_rate"), ("final_mean_reward", "eval_final_mean_reward")] {
        let values = jobs.column(from)?.clone().with_name(column.into());
        jobs.with_column(values)?;
    }
    let jobs = jobs
        .drop_many(["eval_final_success_rate", "eval_final_mean_reward"])
        .sort(["task", "state_repr", "action_repr", "seed"], SortMultipleOptions::default())?;
    Ok(Some(jobs))
}
