//! `lierl report --compare A B`: two sweeps that ran the same cells (task, state, action, seeds) with
//! some settings changed — the update precision, the algorithm, a protocol option — compared cell by
//! cell and pooled over the cells, for each of the heatmaps' metrics.
//!
//! Runs are matched by seed: a cell compares the seeds both sweeps finished (a study with seeds 0–4
//! against a control of seeds 0–2 compares 0–2; the rest are listed as not compared).
//! Per cell and metric: both means over seeds, the difference B − A with its 95 % Welch t interval
//! (a difference of means is linear in the seeds: a percentile bootstrap of 3 seeds a side would be too
//! narrow by (n−1)/n in variance and cover far less than 95 %), a two-sided permutation p-value for "no difference"
//! (exact where small: it does not flatter a handful of seeds as a bootstrap p-value does),
//! Holm-corrected over every cell × metric, and the probability that a run of B beats a run of A.
//! Pooled: the mean over cells of the per-cell differences (its Welch t interval over every cell's two
//! sides, Welch–Satterthwaite degrees of freedom; while a cell has one run on a side, that of the cells
//! with two or more) and the
//! probability of improvement averaged over the cells. A verdict says "differs" only where a corrected
//! p-value is below 0.05; otherwise "no difference detected", with the interval that bounds how large
//! a difference the seeds could have missed. The settings that differ are read from the matched jobs'
//! job files and the CPUs from their records, so the report says what was compared (the same jobs run
//! again on another CPU compare what that CPU's rounding alone does). Also drawn: every seed's learning
//! curve, A beside B, one panel per cell.
//!
//! Where B ran some of A's actions only (a variant of those actions: the box-bound tangent scale), or
//! some of A's states only (a variant of those states: the authors' quaternion sign for the quat
//! state), the paper's findings are also tested on A with B's runs in their place
//! (`claims_<task>_with_<B>.md`): what the findings would read had A used B's variant. Every finished
//! run of both counts there, matched or not; A's cells of those actions (states) that B did not run
//! are left out, not kept.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use plotters::prelude::*;

use super::aggregate::Cells;
use super::claims::{self, Claim};
use super::font::font_ready;
use super::panel::{steps_panel, PanelStyle};
use super::vocabulary::{METRICS, METRIC_COUNT};
use super::stats::{holm, mean, welch_interval, Bootstrap, Improvement};
use super::{column_f64, column_strings, evaluations, find_sweeps, job_rows, jobs_table, scan_jobs, JobRow};
use super::vocabulary::symbol;
use crate::store;

/// One finished run of a sweep, as the comparison needs it.
#[derive(Debug, Clone)]
struct Run {
    seed: i64,
    metrics: [Option<f64>; METRIC_COUNT],
    dir: PathBuf,
    curve: Vec<(f64, f64)>,
    /// The CPU model the run recorded ("" where none is).
    cpu_model: String,
}

type Cell = (String, String, String); // task, state, action

/// One sweep's finished runs by cell, then seed.
struct Side {
    name: String,
    cells: BTreeMap<Cell, BTreeMap<i64, Run>>,
    /// Every finished run as the sweep's own report reads it (for the findings with B in A's place).
    rows: Vec<JobRow>,
}

fn load_side(name: &str, dir: &Path) -> Result<Side> {
    let scan = scan_jobs(dir)?;
    let mut cells: BTreeMap<Cell, BTreeMap<i64, Run>> = BTreeMap::new();
    let Some(jobs) = jobs_table(&scan.finished)? else {
        return Ok(Side { name: name.into(), cells, rows: Vec::new() });
    };
    let rows = job_rows(&jobs, &scan.finished)?;
    let ids = column_strings(&jobs, "job_id")?;
    let (task, state, action) = (column_strings(&jobs, "task")?, column_strings(&jobs, "state_repr")?, column_strings(&jobs, "action_repr")?);
    let seeds = column_f64(&jobs, "seed")?;
    let cpus = column_strings(&jobs, "cpu_model")?;
    let metrics = METRICS.iter().map(|m| column_f64(&jobs, m.column)).collect::<Result<Vec<_>>>()?;
    let by_id: BTreeMap<String, PathBuf> = scan
        .finished
        .iter()
        .filter_map(|d| Some((fs::read_to_string(d.join(store::DONE_FILE)).ok()?.trim().to_string(), d.clone())))
        .collect();
    let evals = evaluations(&scan.finished, &["job_id", "env_steps", "success_rate"])?;
    let mut curves: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    let (eval_ids, steps, rates) = (column_strings(&evals, "job_id")?, column_f64(&evals, "env_steps")?, column_f64(&evals, "success_rate")?);
    for i in 0..evals.height() {
        if let (Some(s), Some(r)) = (steps[i], rates[i]) {
            curves.entry(eval_ids[i].clone()).or_default().push((s, r));
        }
    }
    for i in 0..jobs.height() {
        let (Some(seed), Some(dir)) = (seeds[i], by_id.get(&ids[i])) else { continue };
        let run = Run {
            seed: seed as i64,
            metrics: std::array::from_fn(|m| metrics[m][i]),
            dir: dir.clone(),
            curve: curves.remove(&ids[i]).unwrap_or_default(),
            cpu_model: cpus[i].clone(),
        };
        cells.entry((task[i].clone(), state[i].clone(), action[i].clone())).or_default().insert(run.seed, run);
    }
    Ok(Side { name: name.into(), cells, rows })
}

/// The paper's findings on A's runs with B's in place of A's for the actions (or states) B ran:
/// written for a task where B ran some of A's actions only, or some of its states only.
pub struct Substituted {
    pub task: String,
    /// Which of a cell's representations B varied: "action" or "state".
    pub side: &'static str,
    /// B's actions (states), which replace A's.
    pub replaced: Vec<String>,
    /// Cells (state → action) of those actions (states) that A ran and B did not: left out.
    pub left_out: Vec<String>,
    pub claims: Vec<Claim>,
    pub markdown: String,
}

impl Substituted {
    pub fn file_name(&self, b: &str) -> String {
        format!("claims_{}_with_{b}.md", self.task)
    }

    /// "tangent actions", "quat states": what B ran in A's place.
    pub fn what(&self) -> String {
        format!("{} {}s", self.replaced.join(", "), self.side)
    }

    /// "3 confirmed, 1 contradicted, …" of its findings.
    pub fn counts(&self) -> String {
        claims::tally(&self.claims)
    }
}

fn substituted(a: &Side, b: &Side, settings: &[String], bootstrap: &Bootstrap) -> Vec<Substituted> {
    use std::collections::BTreeSet;
    let side_of = |rows: &[JobRow], task: &str, side: &str| -> BTreeSet<String> {
        rows.iter().filter(|r| r.task == task).map(|r| if side == "action" { r.action.clone() } else { r.state.clone() }).collect()
    };
    let tasks: BTreeSet<&str> = b.rows.iter().map(|r| r.task.as_str()).collect();
    let mut out = Vec::new();
    for task in tasks {
        // B is a variant of some of A's actions (or states) where it ran a strict subset of them; where
        // both are, the side it covers the smaller share of (one state row of six against six of seven
        // actions is a variant of that state). TD3 or a precision ran all of both: no variant.
        let share = |side: &str| -> Option<f64> {
            let (ours, theirs) = (side_of(&a.rows, task, side), side_of(&b.rows, task, side));
            (theirs.is_subset(&ours) && theirs.len() < ours.len()).then(|| theirs.len() as f64 / ours.len() as f64)
        };
        let side = match (share("action"), share("state")) {
            (Some(actions), Some(states)) if states < actions => "state",
            (Some(_), _) => "action",
            (None, Some(_)) => "state",
            (None, None) => continue,
        };
        let of = |r: &JobRow| if side == "action" { r.action.clone() } else { r.state.clone() };
        let theirs = side_of(&b.rows, task, side);
        let b_cells: BTreeSet<(&str, &str)> = b.rows.iter().filter(|r| r.task == task).map(|r| (r.state.as_str(), r.action.as_str())).collect();
        let left_out: Vec<String> = a
            .rows
            .iter()
            .filter(|r| r.task == task && theirs.contains(&of(r)) && !b_cells.contains(&(r.state.as_str(), r.action.as_str())))
            .map(|r| format!("{}→{}", r.state, r.action))
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        let rows: Vec<JobRow> = a
            .rows
            .iter()
            .filter(|r| r.task == task && !theirs.contains(&of(r)))
            .chain(b.rows.iter().filter(|r| r.task == task))
            .cloned()
            .collect();
        let cells = Cells::new(&rows);
        if !claims::has_heatmap(&cells, task) {
            continue;
        }
        let found = claims::claims(&cells, task, bootstrap);
        let replaced: Vec<String> = theirs.into_iter().collect();
        let what = format!("{}'s {} {side} runs", b.name, replaced.join(", "));
        let mut markdown = claims::markdown(&format!("{} with {what} in place of its own", a.name), task, &cells, &found);
        let mut note = format!(
            "Written by `lierl report --compare {} {}`: {}'s finished runs of task {task}, with every run of its {} {side}s replaced by {what} (all of its finished seeds, matched or not): what the findings would read had {} run {}'s variant of those {side}s{}.",
            a.name,
            b.name,
            a.name,
            replaced.join(", "),
            a.name,
            b.name,
            if settings.is_empty() { String::new() } else { format!(" (`{}`)", settings.join("`, `")) }
        );
        if !left_out.is_empty() {
            let _ = write!(note, " Left out, {} has not run them yet: {}.", b.name, left_out.join(", "));
        }
        let at = markdown.find("\n\n").map_or(markdown.len(), |i| i + 2);
        markdown.insert_str(at, &format!("{note}\n\n"));
        out.push(Substituted { task: task.to_string(), side, replaced, left_out, claims: found, markdown });
    }
    out
}

/// The sweep directory a `--compare` argument names: a sweep's results directory, or the name of a
/// sweep under `input`.
pub fn locate(input: &Path, which: &str) -> Result<(String, PathBuf)> {
    let path = Path::new(which);
    if path.is_dir() {
        if let Some(record) = store::load_sweep(path)? {
            return Ok((record.name, path.to_owned()));
        }
    }
    // A path (a sweep's name has no `/`): said of that path, not of the folder of sweeps.
    if which.contains(std::path::MAIN_SEPARATOR) || which.starts_with('.') || path.exists() {
        bail!(
            "--compare: {which} is not a sweep's results directory ({}); give a sweep's results directory or a sweep name under {}",
            if path.is_dir() { format!("it holds no {}", store::SWEEP_FILE) } else if path.exists() { "it is a file".into() } else { "it does not exist".into() },
            input.display()
        );
    }
    let sweeps = find_sweeps(input)?;
    sweeps.iter().find(|(name, _)| name == which).cloned().ok_or_else(|| {
        anyhow!(
            "--compare: no sweep {which:?} under {} (sweeps there: {}); give a sweep name or a sweep's results directory",
            input.display(),
            sweeps.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(", ")
        )
    })
}

/// The difference of means B − A of one cell or pooled over cells, with its interval and p-value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Difference {
    pub a: f64,
    pub b: f64,
    pub difference: f64,
    /// None where a stratum has one run on a side (see `stats::resamplable`).
    pub ci: Option<(f64, f64)>,
    pub p_value: f64,
    /// None for an exact p ([`super::exact::difference_p`]: the values are counts); Some(B) where B
    /// random permutations were drawn instead (values that are not counts, or past the exact bound).
    pub sampled: Option<usize>,
    /// Where `ci` is None but some strata have two runs a side or more: how many, their difference
    /// and its interval — what the runs so far can bound while a cell has one run (a sweep under way).
    pub of_resamplable: Option<(usize, f64, (f64, f64))>,
    /// Where `ci` is None and two cells or more are pooled: the t interval of the cells'
    /// differences taken as the sample (k − 1 degrees of freedom), with k. It needs no spread within
    /// a cell, and it is wider than the Welch interval of the same runs would be: the cells' true
    /// differences vary, and that spread is in it (so it bounds the average difference conservatively).
    pub across_cells: Option<(usize, (f64, f64))>,
    /// Every stratum's runs alike on both sides (at the ceiling, say): Welch's interval would be
    /// [d, d], so `ci` is None and the table says why.
    pub no_spread: bool,
}

/// The mean over strata of mean(B) − mean(A), resampling each side of each stratum on its own.
pub fn difference(strata: &[(&[f64], &[f64])], bootstrap: &Bootstrap, label: &str) -> Option<Difference> {
    let strata: Vec<(&[f64], &[f64])> = strata.iter().copied().filter(|(a, b)| !a.is_empty() && !b.is_empty()).collect();
    if strata.is_empty() {
        return None;
    }
    let of = |pairs: &mut dyn Iterator<Item = (f64, f64)>| -> (f64, f64) {
        let (mut sa, mut sb, mut n) = (0.0, 0.0, 0.0);
        for (a, b) in pairs {
            sa += a;
            sb += b;
            n += 1.0;
        }
        (sa / n, sb / n)
    };
    // mean over strata of (mean B − mean A) = Σ (+1/k)·mean(Bᵢ) + (−1/k)·mean(Aᵢ): Welch's t interval.
    let welch = |strata: &[(&[f64], &[f64])]| {
        let (a, b) = of(&mut strata.iter().map(|(a, b)| (mean(a).unwrap(), mean(b).unwrap())));
        let k = strata.len() as f64;
        let parts: Vec<(f64, &[f64])> = strata.iter().flat_map(|&(xa, xb)| [(-1.0 / k, xa), (1.0 / k, xb)]).collect();
        (a, b, welch_interval(b - a, &parts, bootstrap.confidence))
    };
    let (a, b, ci) = welch(&strata);
    // No spread within any stratum on either side: no interval over the seeds (not [d, d]).
    let no_spread = ci.is_some_and(|(lo, hi)| hi - lo <= 0.0);
    let ci = ci.filter(|_| !no_spread);
    let resamplable: Vec<(&[f64], &[f64])> = strata.iter().copied().filter(|(a, b)| a.len() >= 2 && b.len() >= 2).collect();
    let of_resamplable = match (ci, resamplable.is_empty() || no_spread) {
        (None, false) => match welch(&resamplable) {
            (ra, rb, Some(rci)) => Some((resamplable.len(), rb - ra, rci)),
            _ => None,
        },
        _ => None,
    };
    let across_cells = match (ci, strata.len()) {
        (None, k) if k >= 2 => {
            let differences: Vec<f64> = strata.iter().map(|(a, b)| mean(b).unwrap() - mean(a).unwrap()).collect();
            welch_interval(b - a, &[(1.0, &differences)], bootstrap.confidence).filter(|(lo, hi)| hi > lo).map(|ci| (k, ci))
        }
        _ => None,
    };
    let (p_value, sampled) = permutation_p(&strata, bootstrap, label);
    Some(Difference { a, b, difference: b - a, ci, p_value, sampled, of_resamplable, across_cells, no_spread })
}

/// The permutation p-value of "no difference" for |mean over strata of (mean B − mean A)|, with
/// how it was found: exact where the values are counts ([`super::exact::difference_p`]; None), else
/// from `bootstrap.resamples` random permutations (Some(B); see
/// [`stats::permutation_p`](super::stats::permutation_p)). Three seeds against three in one cell
/// cannot go below 0.1, and the report says so.
pub fn permutation_p(strata: &[(&[f64], &[f64])], bootstrap: &Bootstrap, label: &str) -> (f64, Option<usize>) {
    if let Some(p) = super::exact::difference_p(strata) {
        return (p, None);
    }
    let statistic = |split: &[(Vec<f64>, Vec<f64>)]| -> f64 {
        let total: f64 = split.iter().map(|(a, b)| b.iter().sum::<f64>() / b.len() as f64 - a.iter().sum::<f64>() / a.len() as f64).sum();
        (total / split.len() as f64).abs()
    };
    (super::stats::permutation_p(strata, &statistic, bootstrap, label), Some(bootstrap.resamples.max(1)))
}

/// "[+lo, +hi]" to three decimals, or why there is none (and, pooled, the interval across the cells'
/// differences and what the cells of two runs a side or more bound meanwhile).
pub fn signed_interval(d: &Difference) -> String {
    if let Some((lo, hi)) = d.ci {
        return format!("[{lo:+.3}, {hi:+.3}]");
    }
    let mut text = if d.no_spread { "[no interval: no spread across either side's seeds" } else { "[no interval: a cell of one run" }.to_string();
    if let Some((k, (lo, hi))) = d.across_cells {
        let _ = write!(text, "; across the {k} cells' differences (t, {} df): [{lo:+.3}, {hi:+.3}]", k - 1);
    }
    if let Some((k, diff, (lo, hi))) = d.of_resamplable {
        let _ = write!(text, "; over the {k} cell(s) of 2+ runs a side: {diff:+.3} [{lo:+.3}, {hi:+.3}]");
    }
    text + "]"
}

/// An interval as two CSV fields, both empty where there is none.
fn csv_interval(ci: Option<(f64, f64)>) -> String {
    ci.map_or(",".to_string(), |(lo, hi)| format!("{lo},{hi}"))
}

/// One cell's comparison: per metric the difference, its Holm-corrected p-value and P(B > A).
#[derive(Debug, Clone)]
pub struct CellComparison {
    pub cell: (String, String, String),
    pub seeds_a: usize,
    pub seeds_b: usize,
    pub metrics: [Option<(Difference, f64, Improvement)>; METRIC_COUNT],
}

/// The whole comparison: what differs between the sweeps, the cells, the pooled rows.
pub struct Comparison {
    pub a: String,
    pub b: String,
    pub settings: Vec<String>,
    /// The CPU models the compared runs of A and of B recorded, with how many runs each.
    pub machines: [BTreeMap<String, usize>; 2],
    pub cells: Vec<CellComparison>,
    /// Per task and metric, pooled over that task's cells: (difference, Holm p over the metrics, P(B > A)).
    pub pooled: Vec<(String, [Option<(Difference, f64, Improvement)>; METRIC_COUNT])>,
    /// Cells only one sweep has finished runs of.
    pub unmatched: Vec<String>,
    /// The findings on A with B's runs in place of A's, per task where B ran some of A's actions only.
    pub substituted: Vec<Substituted>,
    curves: Vec<(Cell, Vec<Vec<(f64, f64)>>, Vec<Vec<(f64, f64)>>)>,
}

fn values(runs: &BTreeMap<i64, Run>, metric: usize) -> Vec<f64> {
    runs.values().filter_map(|r| r.metrics[metric]).filter(|v| v.is_finite()).collect()
}

/// Flattened `key = value` lines of a job file, without what names the job rather than what it ran.
fn settings(dir: &Path) -> BTreeMap<String, String> {
    fn walk(prefix: &str, value: &serde_json::Value, out: &mut BTreeMap<String, String>) {
        match value {
            serde_json::Value::Object(map) => {
                for (k, v) in map {
                    let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&key, v, out);
                }
            }
            other => {
                out.insert(prefix.to_string(), other.to_string());
            }
        }
    }
    let mut out = BTreeMap::new();
    if let Some(value) = fs::read_to_string(dir.join("job.json")).ok().and_then(|t| serde_json::from_str(&t).ok()) {
        walk("", &value, &mut out);
    }
    for key in ["job_id", "sweep", "variant", "seed"] {
        out.remove(key);
    }
    out
}

pub fn compare(a_dir: (&str, &Path), b_dir: (&str, &Path), bootstrap: &Bootstrap) -> Result<Comparison> {
    let (mut a, mut b) = (load_side(a_dir.0, a_dir.1)?, load_side(b_dir.0, b_dir.1)?);
    let mut unmatched = Vec::new();
    // Matched by seed: a cell compares the seeds both sides finished.
    for (cell, runs_a) in a.cells.iter_mut() {
        let Some(runs_b) = b.cells.get_mut(cell) else { continue };
        let only = |x: &BTreeMap<i64, Run>, y: &BTreeMap<i64, Run>| x.keys().filter(|s| !y.contains_key(s)).copied().collect::<Vec<i64>>();
        let (only_a, only_b) = (only(runs_a, runs_b), only(runs_b, runs_a));
        for (seeds, side) in [(&only_a, &a.name), (&only_b, &b.name)] {
            if !seeds.is_empty() {
                let list: Vec<String> = seeds.iter().map(|s| s.to_string()).collect();
                unmatched.push(format!("{} {}→{} seed(s) {} (only in {side})", cell.0, cell.1, cell.2, list.join(", ")));
            }
        }
        runs_a.retain(|s, _| !only_a.contains(s));
        runs_b.retain(|s, _| !only_b.contains(s));
    }
    a.cells.retain(|_, runs| !runs.is_empty());
    b.cells.retain(|_, runs| !runs.is_empty());
    let mut differing: BTreeMap<String, std::collections::BTreeSet<String>> = BTreeMap::new();
    let mut cells = Vec::new();
    let mut curves = Vec::new();
    let mut machines: [BTreeMap<String, usize>; 2] = Default::default();
    for (cell, runs_a) in &a.cells {
        let Some(runs_b) = b.cells.get(cell) else {
            unmatched.push(format!("{} {}→{} (only in {})", cell.0, cell.1, cell.2, a.name));
            continue;
        };
        for (side, runs) in machines.iter_mut().zip([runs_a, runs_b]) {
            for run in runs.values() {
                *side.entry(run.cpu_model.clone()).or_default() += 1;
            }
        }
        for (seed, run) in runs_a {
            if let Some(other) = runs_b.get(seed) {
                let (sa, sb) = (settings(&run.dir), settings(&other.dir));
                for key in sa.keys().chain(sb.keys()) {
                    let (va, vb) = (sa.get(key).map_or("(none)", |v| v), sb.get(key).map_or("(none)", |v| v));
                    if va != vb {
                        differing.entry(key.clone()).or_default().insert(format!("{va} → {vb}"));
                    }
                }
            }
        }
        let mut metrics: [Option<(Difference, f64, Improvement)>; METRIC_COUNT] = [None; METRIC_COUNT];
        for (m, metric) in METRICS.iter().enumerate() {
            let (va, vb) = (values(runs_a, m), values(runs_b, m));
            let label = format!("compare/{}/{}/{}/{}", cell.0, cell.1, cell.2, metric.column);
            if let (Some(d), Some(imp)) = (difference(&[(&va, &vb)], bootstrap, &label), bootstrap.improvement(&[(&vb, &va)], &label)) {
                metrics[m] = Some((d, d.p_value, imp));
            }
        }
        curves.push((
            cell.clone(),
            runs_a.values().map(|r| r.curve.clone()).collect(),
            runs_b.values().map(|r| r.curve.clone()).collect(),
        ));
        cells.push(CellComparison { cell: cell.clone(), seeds_a: runs_a.len(), seeds_b: runs_b.len(), metrics });
    }
    for cell in b.cells.keys().filter(|c| !a.cells.contains_key(*c)) {
        unmatched.push(format!("{} {}→{} (only in {})", cell.0, cell.1, cell.2, b.name));
    }
    if cells.is_empty() {
        bail!(
            "--compare: sweeps {} and {} have no cell (task, state, action) with finished runs in both; nothing to compare",
            a.name,
            b.name
        );
    }
    // Holm over every cell × metric test.
    let family: Vec<f64> = cells.iter().flat_map(|c| c.metrics.iter().flatten().map(|m| m.1)).collect();
    let mut adjusted = holm(&family).into_iter();
    for c in &mut cells {
        for m in c.metrics.iter_mut().flatten() {
            m.1 = adjusted.next().expect("one adjusted p per test");
        }
    }
    let mut pooled = Vec::new();
    let tasks: std::collections::BTreeSet<String> = cells.iter().map(|c| c.cell.0.clone()).collect();
    for task in tasks {
        let in_task: Vec<&Cell> = cells.iter().filter(|c| c.cell.0 == task).map(|c| &c.cell).collect();
        let mut row: [Option<(Difference, f64, Improvement)>; METRIC_COUNT] = [None; METRIC_COUNT];
        for (m, metric) in METRICS.iter().enumerate() {
            let data: Vec<(Vec<f64>, Vec<f64>)> = in_task.iter().map(|c| (values(&a.cells[*c], m), values(&b.cells[*c], m))).collect();
            let strata: Vec<(&[f64], &[f64])> = data.iter().map(|(x, y)| (x.as_slice(), y.as_slice())).collect();
            let flipped: Vec<(&[f64], &[f64])> = data.iter().map(|(x, y)| (y.as_slice(), x.as_slice())).collect();
            let label = format!("compare/{task}/pooled/{}", metric.column);
            if let (Some(d), Some(imp)) = (difference(&strata, bootstrap, &label), bootstrap.improvement(&flipped, &label)) {
                row[m] = Some((d, d.p_value, imp));
            }
        }
        let p: Vec<f64> = row.iter().flatten().map(|r| r.1).collect();
        let mut adjusted = holm(&p).into_iter();
        for r in row.iter_mut().flatten() {
            r.1 = adjusted.next().expect("one adjusted p per test");
        }
        pooled.push((task, row));
    }
    let settings: Vec<String> = differing.into_iter().map(|(k, v)| format!("{k}: {}", v.into_iter().collect::<Vec<_>>().join(", "))).collect();
    let substituted = substituted(&a, &b, &settings, bootstrap);
    Ok(Comparison { a: a.name, b: b.name, settings, machines, cells, pooled, unmatched, substituted, curves })
}

/// Where the compared runs ran: each side's recorded CPU models with their run counts, and, where the
/// two sides ran on different models, what that does to runs of the same job (their float32 kernels
/// round differently, and a run's rounding moves all it does after).
fn machines_text(machines: &[BTreeMap<String, usize>; 2]) -> String {
    let list = |m: &BTreeMap<String, usize>| -> String {
        m.iter()
            .map(|(model, n)| format!("{} ({n} run{})", if model.is_empty() { "not recorded" } else { model }, if *n == 1 { "" } else { "s" }))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut text = format!("The compared runs' CPUs (each run's recorded model): A, {}; B, {}.", list(&machines[0]), list(&machines[1]));
    let models = |m: &BTreeMap<String, usize>| m.keys().cloned().collect::<std::collections::BTreeSet<String>>();
    if models(&machines[0]) != models(&machines[1]) {
        text.push_str(
            " The two ran on different CPUs: their float32 kernels round differently in the last bits, and a run's \
             rounding moves everything it learns after, so the same job's numbers differ between them even at the same \
             settings and seed. Where the settings are the same, this comparison measures that alone.",
        );
    }
    text + "\n\n"
}

/// "no difference detected" or "differs: B higher on final success rate, …" at a family-wise 5 %.
pub fn verdict(metrics: &[Option<(Difference, f64, Improvement)>; METRIC_COUNT], b: &str) -> String {
    let differing: Vec<String> = METRICS
        .iter()
        .zip(metrics)
        .filter_map(|(metric, m)| {
            let (d, p, _) = m.as_ref()?;
            (*p < 0.05).then(|| format!("{b} {} on {}", if d.difference > 0.0 { "higher" } else { "lower" }, metric.title))
        })
        .collect();
    if differing.is_empty() {
        "no difference detected".into()
    } else {
        format!("differs: {}", differing.join("; "))
    }
}

impl Comparison {
    pub fn stem(&self) -> String {
        format!("compare_{}_vs_{}", self.a, self.b)
    }

    pub fn csv(&self) -> String {
        let mut out = String::from(
            "task,state_repr,action_repr,metric,seeds_a,seeds_b,mean_a,mean_b,difference,difference_ci_low,difference_ci_high,p_value_holm,prob_b_beats_a,prob_ci_low,prob_ci_high,prob_score_low,prob_score_high,verdict,across_cells_ci_low,across_cells_ci_high\n",
        );
        let mut line = |task: &str, state: &str, action: &str, sa: usize, sb: usize, ms: &[Option<(Difference, f64, Improvement)>; METRIC_COUNT]| {
            let verdict = verdict(ms, &self.b);
            for (metric, m) in METRICS.iter().zip(ms) {
                if let Some((d, p, imp)) = m {
                    let _ = writeln!(
                        out,
                        "{task},{state},{action},{},{sa},{sb},{},{},{},{},{},{},{},{},\"{verdict}\",{}",
                        metric.column,
                        d.a,
                        d.b,
                        d.difference,
                        csv_interval(d.ci),
                        p,
                        imp.probability,
                        csv_interval(imp.ci),
                        csv_interval(imp.score),
                        csv_interval(d.across_cells.map(|(_, ci)| ci))
                    );
                }
            }
        };
        for c in &self.cells {
            line(&c.cell.0, &c.cell.1, &c.cell.2, c.seeds_a, c.seeds_b, &c.metrics);
        }
        for (task, row) in &self.pooled {
            let (sa, sb) = self.cells.iter().filter(|c| &c.cell.0 == task).fold((0, 0), |(x, y), c| (x + c.seeds_a, y + c.seeds_b));
            line(task, "all", "all", sa, sb, row);
        }
        out
    }

    pub fn markdown(&self) -> String {
        let mut md = format!("# {} against {}\n\n", self.b, self.a);
        let _ = writeln!(
            md,
            "Written by `lierl report --compare {} {}`. Matched by task, state and action representation and seed; \
             every value is B − A with B = {} and A = {}.\n",
            self.a, self.b, self.b, self.a
        );
        if self.settings.is_empty() {
            md.push_str("The matched jobs' settings are the same: they are the same jobs (the same job ids), run again.\n\n");
        } else {
            md.push_str("What the matched jobs' settings differ in (from their job files):\n\n");
            for s in &self.settings {
                let _ = writeln!(md, "- `{s}`");
            }
            md.push('\n');
        }
        md.push_str(&machines_text(&self.machines));
        md.push_str(
            "Per cell and metric: the means over the seeds both sweeps ran, the difference with its 95 % Welch t \
             interval (pooled: over every cell's two sides, Welch–Satterthwaite degrees of freedom; while a cell has one run on a side, none, and \
             in its place the t interval across the cells' differences, the cells taken as the sample — k − 1 degrees of freedom, \
             their true differences' spread in it, so wider than Welch's would be — and the interval of the cells with two runs a side or more), the permutation p-value for \"no difference\" (exact: every relabelling of the runs within each cell counted, \
             the metrics compared as the counts of episodes they are) after Holm's correction over \
             every cell × metric (with 3 seeds against 3 the smallest p one cell can reach is 0.1, so only the pooled \
             row can show a difference), and P(B beats A): the chance that a run of B scores higher than a run of A (ties \
             half; its 95 % interval Newcombe's score interval, which does not collapse where every run of B beats every run of A). \"No difference detected\" is not \"equal\": the interval bounds the difference the seeds could \
             have missed.\n\n",
        );
        for (task, row) in &self.pooled {
            let cells = self.cells.iter().filter(|c| &c.cell.0 == task).count();
            let _ = writeln!(md, "## Task {task}, pooled over its {cells} cell(s): {}\n", verdict(row, &self.b));
            md.push_str("| metric | A | B | B − A [95 % CI] | p (Holm, 3 metrics) | P(B beats A) [95 % CI] |\n|---|---:|---:|---:|---:|---:|\n");
            for (metric, m) in METRICS.iter().zip(row) {
                if let Some((d, p, imp)) = m {
                    let _ = writeln!(
                        md,
                        "| {} | {:.3} | {:.3} | {:+.3} {} | {} | {:.2} {} |",
                        metric.title, d.a, d.b, d.difference, signed_interval(d), super::stats::p_text(*p, d.sampled, d.p_value), imp.probability, super::stats::interval_text(imp.score, 2)
                    );
                }
            }
            md.push('\n');
        }
        md.push_str("## Per cell\n\n| task | state | action | seeds A/B | metric | A | B | B − A [95 % CI] | p (Holm) | P(B beats A) | verdict |\n|---|---|---|---:|---|---:|---:|---:|---:|---:|---|\n");
        for c in &self.cells {
            let verdict = verdict(&c.metrics, &self.b);
            for (metric, m) in METRICS.iter().zip(&c.metrics) {
                if let Some((d, p, imp)) = m {
                    let _ = writeln!(
                        md,
                        "| {} | {} | {} | {}/{} | {} | {:.3} | {:.3} | {:+.3} {} | {} | {:.2} | {verdict} |",
                        c.cell.0, c.cell.1, c.cell.2, c.seeds_a, c.seeds_b, metric.column, d.a, d.b, d.difference, signed_interval(d), super::stats::p_text(*p, d.sampled, d.p_value), imp.probability
                    );
                }
            }
        }
        if !self.unmatched.is_empty() {
            let _ = writeln!(md, "\nNot compared (finished runs in one sweep only): {}.", self.unmatched.join("; "));
        }
        for s in &self.substituted {
            let _ = writeln!(
                md,
                "\n## The paper's findings with {}'s {} in place of {}'s\n\nTask {}: {} — [`{}`]({}).",
                self.b,
                s.what(),
                self.a,
                s.task,
                s.counts(),
                s.file_name(&self.b),
                s.file_name(&self.b)
            );
        }
        md
    }

    /// Writes `<stem>.md`, `<stem>.csv` and the per-seed curves (`<stem>_curves.png/.svg`) into `dir`;
    /// returns them, and the names of an earlier comparison's files there it removed.
    pub fn write(&self, dir: &Path) -> Result<(Vec<PathBuf>, Vec<String>)> {
        fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let stem = self.stem();
        let (md, csv) = (dir.join(format!("{stem}.md")), dir.join(format!("{stem}.csv")));
        fs::write(&md, self.markdown()).with_context(|| format!("writing {}", md.display()))?;
        fs::write(&csv, self.csv()).with_context(|| format!("writing {}", csv.display()))?;
        let mut written = vec![md, csv];
        for s in &self.substituted {
            let path = dir.join(s.file_name(&self.b));
            fs::write(&path, &s.markdown).with_context(|| format!("writing {}", path.display()))?;
            written.push(path);
        }
        let columns = self.curves.len().clamp(1, 4);
        let rows = self.curves.len().div_ceil(columns);
        let size = (320 * columns as u32, 260 * rows as u32 + 40);
        for ext in ["png", "svg"] {
            let path = dir.join(format!("{stem}_curves.{ext}"));
            font_ready();
            match ext {
                "svg" => self.render(SVGBackend::new(&path, size).into_drawing_area(), rows, columns),
                _ => self.render(BitMapBackend::new(&path, size).into_drawing_area(), rows, columns),
            }
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
            written.push(path);
        }
        // A findings file with B in A's place that this comparison no longer writes (B has since run
        // every action of A's) would be read as current: an earlier comparison's files it no longer
        // writes go (`super::prune_stale`).
        let removed = super::prune_stale(dir, &written)?;
        Ok((written, removed))
    }

    fn render<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>, rows: usize, columns: usize) -> Result<(), Box<dyn std::error::Error + '_>>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let (title, body) = root.split_vertically(40);
        title.titled(
            &format!("success rate per seed: {} (blue) against {} (red)", self.a, self.b),
            ("sans-serif", 18),
        )?;
        let x_max = self.curves.iter().flat_map(|(_, a, b)| a.iter().chain(b).flatten().map(|p| p.0)).fold(1.0, f64::max);
        for ((cell, runs_a, runs_b), panel) in self.curves.iter().zip(body.split_evenly((rows, columns))) {
            let caption = format!("{} {} → {}", cell.0, symbol(&cell.1), symbol(&cell.2));
            let style = PanelStyle { caption_size: 14, label_size: 11, ticks: (3, 3), label_areas: (36, 44) };
            let mut chart = steps_panel(&panel, &caption, x_max, 0.0..1.0, "success rate", None, &style)?;
            for (runs, colour) in [(runs_a, BLUE), (runs_b, RED)] {
                for run in runs {
                    chart.draw_series(LineSeries::new(run.iter().copied(), colour.mix(0.7).stroke_width(1)))?;
                }
            }
        }
        root.present()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cpus_are_named_and_a_change_of_cpu_is_said() {
        let side = |pairs: &[(&str, usize)]| pairs.iter().map(|(m, n)| (m.to_string(), *n)).collect::<BTreeMap<String, usize>>();
        let same = machines_text(&[side(&[("AMD EPYC", 3)]), side(&[("AMD EPYC", 1)])]);
        assert_eq!(same, "The compared runs' CPUs (each run's recorded model): A, AMD EPYC (3 runs); B, AMD EPYC (1 run).\n\n");
        let moved = machines_text(&[side(&[("Intel(R) Xeon(R) Processor", 7), ("", 2)]), side(&[("AMD EPYC", 9)])]);
        assert!(moved.starts_with("The compared runs' CPUs (each run's recorded model): A, not recorded (2 runs), Intel(R) Xeon(R) Processor (7 runs); B, AMD EPYC (9 runs). The two ran on different CPUs"), "{moved}");
        assert!(moved.contains("measures that alone"), "{moved}");
    }

    #[test]
    fn difference_of_identical_sides_is_zero_with_p_one() {
        let x = [0.2, 0.4, 0.6];
        let d = difference(&[(&x, &x)], &Bootstrap::default(), "t").unwrap();
        assert_eq!(d.difference, 0.0);
        assert!(d.ci.unwrap().0 <= 0.0 && d.ci.unwrap().1 >= 0.0);
        assert!(d.p_value > 0.5);
    }

    #[test]
    fn a_clear_shift_is_detected_and_its_interval_holds_it() {
        let a = [0.10, 0.12, 0.11, 0.13, 0.09];
        let b = [0.60, 0.62, 0.61, 0.63, 0.59];
        let d = difference(&[(&a, &b)], &Bootstrap::default(), "t").unwrap();
        assert!((d.difference - 0.5).abs() < 1e-12);
        assert!(d.ci.unwrap().0 > 0.45 && d.ci.unwrap().1 < 0.55, "{:?}", d.ci);
        // 5 against 5, fully separated: 2 of the 252 splits are as extreme (exact enumeration)
        assert!((d.p_value - 2.0 / 252.0).abs() < 1e-12, "{}", d.p_value);
    }

    #[test]
    fn runs_alike_on_both_sides_get_no_interval_of_width_zero() {
        let d = difference(&[(&[1.0, 1.0, 1.0][..], &[1.0, 1.0, 1.0][..])], &Bootstrap::default(), "alike").unwrap();
        assert_eq!((d.ci, d.no_spread, d.p_value), (None, true, 1.0));
        assert_eq!(signed_interval(&d), "[no interval: no spread across either side's seeds]");
        // Pooled, the cells' differences may still vary: their t interval stands in.
        let d = difference(&[(&[1.0, 1.0][..], &[1.0, 1.0][..]), (&[0.5, 0.5][..], &[0.75, 0.75][..])], &Bootstrap::default(), "alike").unwrap();
        assert!(d.no_spread && d.ci.is_none() && d.across_cells.is_some(), "{d:?}");
    }

    #[test]
    fn three_seeds_against_three_cannot_reach_below_a_tenth() {
        let d = difference(&[(&[0.0, 0.01, 0.02], &[0.9, 0.95, 1.0])], &Bootstrap::default(), "t").unwrap();
        assert!((d.p_value - 0.1).abs() < 1e-12, "{}", d.p_value);
    }

    #[test]
    fn pooled_permutations_find_a_shift_shared_by_many_small_cells() {
        let cells: Vec<([f64; 3], [f64; 3])> = (0..7).map(|i| {
            let base = i as f64 * 0.1;
            ([base, base + 0.01, base + 0.02], [base + 0.2, base + 0.21, base + 0.22])
        }).collect();
        let strata: Vec<(&[f64], &[f64])> = cells.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
        let (p, sampled) = permutation_p(&strata, &Bootstrap::default(), "t");
        // Counts over 100: exact, every B run above every A run in all 7 cells: 2 of the 20^7 splits.
        assert_eq!(sampled, None);
        assert!((p / (2.0 / 20f64.powi(7)) - 1.0).abs() < 1e-9, "{p}");
        // Values that are not counts: sampled permutations, at their floor here.
        let real: Vec<([f64; 3], [f64; 3])> = cells.iter().map(|(a, b)| (a.map(|v| v + std::f64::consts::PI * 1e-3), b.map(|v| v + std::f64::consts::E * 1e-3))).collect();
        let strata: Vec<(&[f64], &[f64])> = real.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
        assert_eq!(permutation_p(&strata, &Bootstrap::default(), "t"), (1.0 / 2001.0, Some(2000)));
        let same: Vec<(&[f64], &[f64])> = cells.iter().map(|(a, _)| (a.as_slice(), a.as_slice())).collect();
        assert!(permutation_p(&same, &Bootstrap::default(), "t").0 > 0.5);
    }

    #[test]
    fn one_run_a_side_has_no_interval_but_a_permutation_p() {
        let d = difference(&[(&[0.1][..], &[0.9][..]), (&[0.2, 0.3][..], &[0.8, 0.7][..])], &Bootstrap::default(), "one").unwrap();
        assert_eq!(d.ci, None, "a stratum of one run per side has no spread to resample");
        assert!(d.p_value > 0.05, "two strata cannot show it: {}", d.p_value);
        // Meanwhile the cell of two runs a side bounds its own difference: +0.5 ± t(ν)·√V, with
        // V = 0.005/2 + 0.005/2 and Welch's ν = 2, t = 4.303.
        let (k, diff, (lo, hi)) = d.of_resamplable.expect("one cell of two runs a side");
        let half = 4.302652729911275 * 0.005f64.sqrt();
        assert!(k == 1 && (diff - 0.5).abs() < 1e-12 && (lo - (0.5 - half)).abs() < 1e-9 && (hi - (0.5 + half)).abs() < 1e-9, "{:?}", d.of_resamplable);
        // Across the two cells' differences, +0.8 and +0.5: +0.65 ± t(1) · s/√2, s/√2 = 0.15.
        let (k, (lo, hi)) = d.across_cells.expect("two cells");
        assert!(k == 2 && (lo - (0.65 - 12.706204736174707 * 0.15)).abs() < 1e-6 && (hi - (0.65 + 12.706204736174707 * 0.15)).abs() < 1e-6, "{:?}", d.across_cells);
        assert_eq!(
            signed_interval(&d),
            "[no interval: a cell of one run; across the 2 cells' differences (t, 1 df): [-1.256, +2.556]; over the 1 cell(s) of 2+ runs a side: +0.500 [+0.196, +0.804]]"
        );
        let alone = difference(&[(&[0.1][..], &[0.9][..])], &Bootstrap::default(), "one").unwrap();
        assert_eq!((alone.of_resamplable, alone.across_cells, signed_interval(&alone).as_str()), (None, None, "[no interval: a cell of one run]"));
    }

    /// Seven cells of one run a side, each cell's true difference its own (fixed effects around +0.1,
    /// as between representations), normal seeds of σ = 0.17: the interval across the cells'
    /// differences covers the average true difference at least as often as it says.
    #[test]
    fn across_the_cells_differences_the_interval_covers_the_average_difference() {
        let mut rng = crate::report::stats::SplitMix64::new(3);
        let mut normal = || {
            let (u, v) = (((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64, (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64);
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        };
        let truths = [0.0, 0.05, 0.1, 0.1, 0.15, 0.2, 0.1];
        let average = truths.iter().sum::<f64>() / truths.len() as f64;
        let boot = Bootstrap { resamples: 50, confidence: 0.95, seed: 1 };
        let (trials, mut covered) = (400, 0);
        for _ in 0..trials {
            let runs: Vec<([f64; 1], [f64; 1])> = truths.iter().map(|t| ([0.4 + 0.17 * normal()], [0.4 + t + 0.17 * normal()])).collect();
            let strata: Vec<(&[f64], &[f64])> = runs.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
            let d = difference(&strata, &boot, "coverage").unwrap();
            let (k, (lo, hi)) = d.across_cells.expect("seven cells");
            assert_eq!((k, d.ci), (7, None));
            covered += usize::from(lo <= average && average <= hi);
        }
        let coverage = covered as f64 / trials as f64;
        assert!(coverage >= 0.92, "covered the average difference in {coverage:.3} of the trials");
    }

    #[test]
    fn pooling_averages_the_per_cell_differences() {
        let (a1, b1) = ([0.0, 0.0], [1.0, 1.0]);
        let (a2, b2) = ([0.5, 0.5], [0.5, 0.5]);
        let d = difference(&[(&a1, &b1), (&a2, &b2)], &Bootstrap::default(), "t").unwrap();
        // Runs alike within every cell: no interval of width 0, the cells' differences' t interval instead.
        assert!((d.difference - 0.5).abs() < 1e-12 && d.ci.is_none() && d.no_spread, "{d:?}");
        let (k, (lo, hi)) = d.across_cells.expect("two cells");
        assert!(k == 2 && lo < 0.5 && hi > 0.5, "{:?}", d.across_cells);
    }

    #[test]
    fn the_verdict_names_only_corrected_differences() {
        let d = |diff: f64, p: f64| Some((Difference { a: 0.0, b: diff, difference: diff, ci: Some((diff, diff)), p_value: p, sampled: None, of_resamplable: None, across_cells: None, no_spread: false }, p, Improvement { probability: 1.0, strata: 1, ci: Some((1.0, 1.0)), score: Some((0.5, 1.0)), p_value: p, sampled: None }));
        assert_eq!(verdict(&[d(0.1, 0.2), d(-0.3, 0.06), None], "B"), "no difference detected");
        assert_eq!(verdict(&[d(0.1, 0.01), d(-0.3, 0.06), d(-0.2, 0.001)], "B"), format!("differs: B higher on {}; B lower on {}", METRICS[0].title, METRICS[2].title));
    }
}
