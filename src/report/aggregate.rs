//! Aggregates over seeds: per cell (task, state, action) the mean with its 95 % intervals (the
//! percentile bootstrap and the Student-t interval), the interquartile mean and the seed count; the
//! marginals per action representation (over the states) and per state representation (over the
//! actions), with the bootstrap stratified by cell and Welch's t interval over the cells; and the
//! probability of improvement of each action representation over each other one.
//!
//! The marginals are how the paper's claim "the action representation matters more than the state
//! one" is read: the action marginals spread further apart than the state marginals.

use std::collections::BTreeMap;

use polars::prelude::*;

use super::vocabulary::{Metric, ACTION_ORDER, METRICS, METRIC_COUNT, STATE_ORDER};
use super::stats::{clopper_pearson, holm, parallel_map, probability_of_improvement, welch_interval, Bootstrap, Improvement, Statistic};
use super::JobRow;

/// What a summary's interval (`Summary::t`) is an interval of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spread {
    /// The seeds: Student's t (a cell) or Welch's over the cells (a marginal).
    Seeds,
    /// The seeds have none (every cell's runs scored alike, at the ceiling say): in its place the
    /// Clopper–Pearson interval of the pooled evaluation episodes, the runs' successes out of their
    /// episodes — what the episodes still leave open. Wider than the binomial spread of a mix of runs.
    Episodes,
    /// The seeds have none and the metric is no share of episodes: no interval.
    None,
}

/// One aggregate of a metric over seeds (a cell) or over cells (a marginal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    pub mean: f64,
    /// The percentile bootstrap interval; None where a cell that went in holds one run (see
    /// `stats::resamplable`).
    pub ci: Option<(f64, f64)>,
    /// The Student-t interval (Welch–Satterthwaite over the cells, each weighing the same), inside the
    /// metric's range: the one that keeps its level at 2–5 seeds a cell; None where a cell holds one run.
    /// Where the seeds have no spread, never [x, x]: see `spread`.
    pub t: Option<(f64, f64)>,
    /// What `t` is an interval of.
    pub spread: Spread,
    pub iqm: f64,
    /// Seeds (runs) that went in.
    pub seeds: usize,
    /// Cells (strata) that went in: 1 for a cell.
    pub cells: usize,
    /// Of those, the cells of one run.
    pub single_run_cells: usize,
}

/// The aggregate of one metric (values within `range`) over the strata (cells) of seeds, with each
/// run's evaluation episodes where the metric is a success rate (`episodes`, stratum by stratum).
pub fn summarize(strata: &[&[f64]], episodes: Option<&[&[u64]]>, range: (f64, f64), bootstrap: &Bootstrap, label: &str) -> Option<Summary> {
    let mean = Statistic::MeanOfMeans.of(strata)?;
    let filled: Vec<&[f64]> = strata.iter().copied().filter(|s| !s.is_empty()).collect();
    let weight = 1.0 / filled.len() as f64;
    let parts: Vec<(f64, &[f64])> = filled.iter().map(|s| (weight, *s)).collect();
    let mut t = welch_interval(mean, &parts, bootstrap.confidence).map(|(lo, hi)| (lo.max(range.0), hi.min(range.1)));
    let mut ci = bootstrap.seed_interval(strata, Statistic::MeanOfMeans, label);
    let mut spread = Spread::Seeds;
    // Every stratum's runs alike: an interval over the seeds would be [x, x], which no reader takes
    // for 95 %. The episodes still bound a success rate; nothing bounds another metric.
    if filled.iter().all(|s| s.len() >= 2 && s.iter().all(|v| *v == s[0])) {
        ci = None;
        let pooled = episodes.filter(|e| e.len() == strata.len() && e.iter().zip(strata).all(|(e, s)| e.len() == s.len())).map(|e| {
            let trials: u64 = e.iter().flat_map(|e| e.iter()).sum();
            let successes: u64 = e.iter().zip(strata).flat_map(|(e, s)| e.iter().zip(s.iter()).map(|(n, v)| (v * *n as f64).round() as u64)).sum();
            (successes, trials)
        });
        (t, spread) = match pooled {
            Some((k, n)) if n > 0 => (Some(clopper_pearson(k, n, bootstrap.confidence)), Spread::Episodes),
            _ => (None, Spread::None),
        };
    }
    Some(Summary {
        mean,
        ci,
        t,
        spread,
        iqm: Statistic::PooledIqm.of(strata)?,
        seeds: strata.iter().map(|s| s.len()).sum(),
        cells: strata.iter().filter(|s| !s.is_empty()).count(),
        single_run_cells: strata.iter().filter(|s| s.len() == 1).count(),
    })
}

/// The values of every metric per cell, in a fixed order: by task, then the paper's figure order.
pub struct Cells {
    /// (task, state, action) → per metric the values over seeds (NaN-free), and the job count.
    pub values: BTreeMap<(String, usize, usize), ([Vec<f64>; METRIC_COUNT], usize)>,
    /// Beside each value, its run's evaluation episodes where the metric is a success rate; a
    /// metric's list is shorter than its values where a run's files did not say (then not used).
    pub episodes: BTreeMap<(String, usize, usize), [Vec<u64>; METRIC_COUNT]>,
    /// Beside each value, its run's seed (where recorded; else the list is shorter and not used).
    pub seeds: BTreeMap<(String, usize, usize), [Vec<i64>; METRIC_COUNT]>,
}

fn order(list: &[&str], name: &str) -> usize {
    list.iter().position(|n| *n == name).unwrap_or(list.len())
}

pub fn state_name(i: usize) -> &'static str {
    STATE_ORDER.get(i).copied().unwrap_or("?")
}

pub fn action_name(i: usize) -> &'static str {
    ACTION_ORDER.get(i).copied().unwrap_or("?")
}

impl Cells {
    pub fn new(jobs: &[JobRow]) -> Cells {
        let mut values: BTreeMap<_, ([Vec<f64>; METRIC_COUNT], usize)> = BTreeMap::new();
        let mut episodes: BTreeMap<_, [Vec<u64>; METRIC_COUNT]> = BTreeMap::new();
        let mut seeds: BTreeMap<_, [Vec<i64>; METRIC_COUNT]> = BTreeMap::new();
        for job in jobs {
            let key = (job.task.clone(), order(&STATE_ORDER, &job.state), order(&ACTION_ORDER, &job.action));
            let seeded = seeds.entry(key.clone()).or_default();
            let counted = episodes.entry(key.clone()).or_default();
            let entry = values.entry(key).or_default();
            entry.1 += 1;
            for (m, v) in job.metrics.iter().enumerate() {
                if let Some(v) = v.filter(|v| v.is_finite()) {
                    entry.0[m].push(v);
                    counted[m].extend(job.episodes[m]);
                    seeded[m].extend(job.seed);
                }
            }
        }
        Cells { values, episodes, seeds }
    }

    pub fn tasks(&self) -> Vec<String> {
        let mut tasks: Vec<String> = self.values.keys().map(|k| k.0.clone()).collect();
        tasks.dedup();
        tasks
    }

    fn of_task<'a>(&'a self, task: &'a str) -> impl Iterator<Item = (usize, usize, &'a [Vec<f64>; METRIC_COUNT])> + 'a {
        self.values.iter().filter(move |(k, _)| k.0 == task).map(|(k, (v, _))| (k.1, k.2, v))
    }

    pub fn cell(&self, task: &str, metric: usize, state: usize, action: usize, bootstrap: &Bootstrap) -> Option<Summary> {
        let key = (task.to_string(), state, action);
        let (values, _) = self.values.get(&key)?;
        let label = format!("cell/{task}/{}/{}/{}", state_name(state), action_name(action), METRICS[metric].column);
        let episodes: Option<Vec<&[u64]>> = self.episodes.get(&key).map(|e| vec![e[metric].as_slice()]);
        summarize(&[&values[metric]], episodes.as_deref(), METRICS[metric].range, bootstrap, &label)
    }

    /// Every cell's and every marginal's summary computed once, on every core of the CPU mask: their
    /// bootstrap intervals are remembered (`stats`), so the tables, heatmaps and summary that ask for
    /// them one after another then find them (each seeded by its label: the same numbers).
    pub fn summarize_all(&self, bootstrap: &Bootstrap) {
        let mut asked: Vec<(String, usize, Option<Axis>, usize, usize)> = Vec::new();
        for task in self.tasks() {
            for metric in 0..METRICS.len() {
                for (s, a, _) in self.of_task(&task) {
                    asked.push((task.clone(), metric, None, s, a));
                }
                for axis in [Axis::Action, Axis::State] {
                    for index in self.present(&task, axis) {
                        asked.push((task.clone(), metric, Some(axis), index, 0));
                    }
                }
            }
        }
        parallel_map(&asked, |(task, metric, axis, i, j)| match axis {
            None => self.cell(task, *metric, *i, *j, bootstrap),
            Some(axis) => self.marginal(task, *metric, *axis, *i, bootstrap),
        });
    }

    /// The marginal of one action representation over the states (`by_action`), or of one state
    /// representation over the actions, stratified by cell.
    pub fn marginal(&self, task: &str, metric: usize, axis: Axis, index: usize, bootstrap: &Bootstrap) -> Option<Summary> {
        let strata = self.marginal_strata(task, metric, axis, index);
        let name = match axis {
            Axis::Action => action_name(index),
            Axis::State => state_name(index),
        };
        let episodes: Vec<&[u64]> = self
            .episodes
            .iter()
            .filter(|(k, _)| k.0 == task && (if axis == Axis::Action { k.2 } else { k.1 }) == index)
            .map(|(_, e)| e[metric].as_slice())
            .collect();
        let label = format!("marginal/{task}/{}/{name}/{}", axis.column(), METRICS[metric].column);
        summarize(&strata, Some(&episodes), METRICS[metric].range, bootstrap, &label)
    }

    /// The cells a marginal averages: one stratum of seeds per cell along the other axis.
    fn marginal_strata<'a>(&'a self, task: &'a str, metric: usize, axis: Axis, index: usize) -> Vec<&'a [f64]> {
        self.of_task(task)
            .filter(|(s, a, _)| match axis {
                Axis::Action => *a == index,
                Axis::State => *s == index,
            })
            .map(|(_, _, v)| v[metric].as_slice())
            .collect()
    }

    /// The fewest and the most seeds (finished jobs) a cell of `task` has.
    pub fn seed_range(&self, task: &str) -> (usize, usize) {
        let seeds = self.values.iter().filter(|(k, _)| k.0 == task).map(|(_, (_, n))| *n);
        seeds.fold(None, |r: Option<(usize, usize)>, n| Some(r.map_or((n, n), |(lo, hi)| (lo.min(n), hi.max(n))))).unwrap_or((0, 0))
    }

    /// The representations present in a task along an axis, in the paper's order.
    pub fn present(&self, task: &str, axis: Axis) -> Vec<usize> {
        let mut seen: Vec<usize> = self
            .of_task(task)
            .map(|(s, a, _)| match axis {
                Axis::Action => a,
                Axis::State => s,
            })
            .collect();
        seen.sort();
        seen.dedup();
        seen
    }

    /// Whether `task`'s cells are a diagonal (`pairs = "same"`): two cells or more, each state run with
    /// one action only and each action with one state only. A state and its action then cannot be told
    /// apart: the report compares the pairs as they are, not marginals (which would repeat the cells).
    pub fn is_diagonal(&self, task: &str) -> bool {
        let (mut per_state, mut per_action): (BTreeMap<usize, usize>, BTreeMap<usize, usize>) = Default::default();
        for (s, a, _) in self.of_task(task) {
            *per_state.entry(s).or_default() += 1;
            *per_action.entry(a).or_default() += 1;
        }
        per_state.len() >= 2 && per_state.values().chain(per_action.values()).all(|&n| n == 1)
    }

    /// The cells of `task` as (state, action) in the paper's order.
    pub fn cell_keys(&self, task: &str) -> Vec<(usize, usize)> {
        self.of_task(task).map(|(s, a, _)| (s, a)).collect()
    }

    /// P(action x beats action y) on a metric, averaged over the states both were run with.
    pub fn probability_of_improvement(&self, task: &str, metric: usize, x: usize, y: usize) -> Option<(f64, usize)> {
        let cells: BTreeMap<(usize, usize), &[f64]> =
            self.of_task(task).map(|(s, a, v)| ((s, a), v[metric].as_slice())).collect();
        let pairs: Vec<(&[f64], &[f64])> = self
            .present(task, Axis::State)
            .into_iter()
            .filter_map(|s| Some((*cells.get(&(s, x))?, *cells.get(&(s, y))?)))
            .collect();
        probability_of_improvement(&pairs)
    }
}

/// The seed-paired comparison of two action representations: the runs of one seed in one state are a
/// pair (the same torch seed, training and evaluation goals), and the test flips each pair's labels
/// (`exact::paired_p`), which removes the seed's own effect from the noise the unpaired test sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paired {
    /// Mean over the states of the mean paired difference X − Y.
    pub difference: f64,
    /// The pairs (state × seed blocks both cells ran) and the states they are in.
    pub blocks: usize,
    pub states: usize,
    /// The exact p-value, and after Holm over the task's pairs of this metric.
    pub p_value: f64,
    pub p_holm: f64,
}

/// Every ordered pair of action representations' seed-paired comparison on one metric, Holm over the
/// unordered pairs (the same family as `improvements`). Pairs without blocks, or whose values are no
/// counts (then no exact test; none is sampled), are left out.
pub fn paired(cells: &Cells, task: &str, metric: usize) -> BTreeMap<(usize, usize), Paired> {
    let actions = cells.present(task, Axis::Action);
    let states = cells.present(task, Axis::State);
    let runs = |s: usize, a: usize| -> Option<BTreeMap<i64, f64>> {
        let key = (task.to_string(), s, a);
        let (values, seeds) = (&cells.values.get(&key)?.0[metric], &cells.seeds.get(&key)?[metric]);
        (values.len() == seeds.len()).then(|| seeds.iter().copied().zip(values.iter().copied()).collect())
    };
    let ordered: Vec<(usize, usize)> = actions.iter().enumerate().flat_map(|(i, &x)| actions[i + 1..].iter().map(move |&y| (x, y))).collect();
    let found: Vec<((usize, usize), (f64, usize, usize, f64))> = parallel_map(&ordered, |&(x, y)| {
        let strata: Vec<Vec<(f64, f64)>> = states
            .iter()
            .filter_map(|&s| {
                let (rx, ry) = (runs(s, x)?, runs(s, y)?);
                let blocks: Vec<(f64, f64)> = rx.iter().filter_map(|(seed, vx)| Some((*vx, *ry.get(seed)?))).collect();
                (!blocks.is_empty()).then_some(blocks)
            })
            .collect();
        let p = super::exact::paired_p(&strata)?;
        let difference = strata.iter().map(|b| b.iter().map(|(x, y)| x - y).sum::<f64>() / b.len() as f64).sum::<f64>() / strata.len() as f64;
        Some(((x, y), (difference, strata.iter().map(Vec::len).sum(), strata.len(), p)))
    })
    .into_iter()
    .flatten()
    .collect();
    let adjusted = holm(&found.iter().map(|(_, f)| f.3).collect::<Vec<_>>());
    let mut out = BTreeMap::new();
    for (((x, y), (difference, blocks, states, p_value)), p_holm) in found.into_iter().zip(adjusted) {
        out.insert((x, y), Paired { difference, blocks, states, p_value, p_holm });
        out.insert((y, x), Paired { difference: -difference, blocks, states, p_value, p_holm });
    }
    out
}

/// The probability of improvement of every ordered pair of action representations on one metric,
/// with its stratified-bootstrap interval and its p-value for "no difference" adjusted by Holm over
/// the family of the task's unordered pairs (what a table reading "A beats B" must control).
pub fn improvements(cells: &Cells, task: &str, metric: usize, bootstrap: &Bootstrap) -> BTreeMap<(usize, usize), (Improvement, f64)> {
    let actions = cells.present(task, Axis::Action);
    let table: BTreeMap<(usize, usize), &[f64]> = cells.of_task(task).map(|(s, a, v)| ((s, a), v[metric].as_slice())).collect();
    let states = cells.present(task, Axis::State);
    let ordered: Vec<(usize, usize)> = actions.iter().enumerate().flat_map(|(i, &x)| actions[i + 1..].iter().map(move |&y| (x, y))).collect();
    let found: Vec<((usize, usize), Improvement)> = parallel_map(&ordered, |&(x, y)| {
        let pairs: Vec<(&[f64], &[f64])> =
            states.iter().filter_map(|&s| Some((*table.get(&(s, x))?, *table.get(&(s, y))?))).collect();
        let label = format!("improvement/{task}/{metric}/{}/{}", action_name(x), action_name(y));
        bootstrap.improvement(&pairs, &label).map(|imp| ((x, y), imp))
    })
    .into_iter()
    .flatten()
    .collect();
    let adjusted = holm(&found.iter().map(|(_, imp)| imp.p_value).collect::<Vec<_>>());
    let mut out = BTreeMap::new();
    for (((x, y), imp), p_holm) in found.into_iter().zip(adjusted) {
        let flip = |ci: Option<(f64, f64)>| ci.map(|(lo, hi)| (1.0 - hi, 1.0 - lo));
        let reverse = Improvement { probability: 1.0 - imp.probability, ci: flip(imp.ci), score: flip(imp.score), ..imp };
        out.insert((x, y), (imp, p_holm));
        out.insert((y, x), (reverse, p_holm));
    }
    out
}

/// The verdict a corrected comparison supports (family-wise error 5 %).
pub fn verdict(x: &str, y: &str, imp: &Improvement, p_holm: f64) -> String {
    if p_holm >= 0.05 {
        "no detectable difference".into()
    } else if imp.probability > 0.5 {
        format!("{x} beats {y}")
    } else {
        format!("{y} beats {x}")
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    Action,
    State,
}

impl Axis {
    pub fn column(self) -> &'static str {
        match self {
            Axis::Action => "action_repr",
            Axis::State => "state_repr",
        }
    }

    pub fn name(self, index: usize) -> &'static str {
        match self {
            Axis::Action => action_name(index),
            Axis::State => state_name(index),
        }
    }
}

fn metric_columns(metric: &Metric) -> [String; 6] {
    let c = metric.column;
    [c.to_string(), format!("{c}_ci_low"), format!("{c}_ci_high"), format!("{c}_iqm"), format!("{c}_t_low"), format!("{c}_t_high")]
}

impl Spread {
    /// Its name in the tables' `_t_source` column.
    pub fn name(self) -> &'static str {
        match self {
            Spread::Seeds => "seeds",
            Spread::Episodes => "episodes",
            Spread::None => "none",
        }
    }
}

/// One row per cell: the grid columns, the job count (`seeds`), and per metric its mean over seeds
/// (named like the per-job column), the 95 % percentile bootstrap interval (`_ci_low`, `_ci_high`: at
/// 2–5 seeds the seeds' spread rather than 95 %), the interquartile mean, and the 95 % Student-t
/// interval inside the metric's range (`_t_low`, `_t_high`: the one to read at few seeds), with what
/// it is an interval of (`_t_source`: `seeds`; where they have no spread `episodes`, Clopper–Pearson
/// over the pooled evaluation episodes, or `none`).
pub fn cells_table(cells: &Cells, bootstrap: &Bootstrap) -> PolarsResult<DataFrame> {
    let mut task = Vec::new();
    let mut state = Vec::new();
    let mut action = Vec::new();
    let mut seeds = Vec::new();
    let mut stats: Vec<[Vec<Option<f64>>; 6]> = vec![Default::default(); METRICS.len()];
    let mut sources: Vec<Vec<Option<&str>>> = vec![Vec::new(); METRICS.len()];
    for ((t, s, a), (_, jobs)) in &cells.values {
        task.push(t.clone());
        state.push(state_name(*s));
        action.push(action_name(*a));
        seeds.push(*jobs as u32);
        for (m, columns) in stats.iter_mut().enumerate() {
            let summary = cells.cell(t, m, *s, *a, bootstrap);
            columns[0].push(summary.map(|x| x.mean));
            columns[1].push(summary.and_then(|x| x.ci).map(|c| c.0));
            columns[2].push(summary.and_then(|x| x.ci).map(|c| c.1));
            columns[3].push(summary.map(|x| x.iqm));
            columns[4].push(summary.and_then(|x| x.t).map(|c| c.0));
            columns[5].push(summary.and_then(|x| x.t).map(|c| c.1));
            sources[m].push(summary.map(|x| x.spread.name()));
        }
    }
    let mut columns = vec![
        Column::new("task".into(), task),
        Column::new("state_repr".into(), state),
        Column::new("action_repr".into(), action),
        Column::new("seeds".into(), seeds),
    ];
    for ((metric, values), source) in METRICS.iter().zip(stats).zip(sources) {
        for (name, v) in metric_columns(metric).into_iter().zip(values) {
            columns.push(Column::new(name.into(), v));
        }
        columns.push(Column::new(format!("{}_t_source", metric.column).into(), source));
    }
    DataFrame::new_infer_height(columns)
}

/// One row per (task, metric, axis, representation): the marginal over the other axis, with its
/// bootstrap interval (`ci_low`, `ci_high`) and the Welch t interval the summary prints beside it
/// (`t_low`, `t_high`; the one to read at few seeds a cell).
pub fn marginals_table(cells: &Cells, bootstrap: &Bootstrap) -> PolarsResult<DataFrame> {
    let (mut task, mut metric, mut axis, mut repr) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut n_cells, mut seeds, mut mean, mut lo, mut hi, mut iqm) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut t_lo, mut t_hi, mut t_source) = (Vec::new(), Vec::new(), Vec::new());
    for t in cells.tasks() {
        for (m, met) in METRICS.iter().enumerate() {
            for ax in [Axis::Action, Axis::State] {
                for i in cells.present(&t, ax) {
                    let Some(s) = cells.marginal(&t, m, ax, i, bootstrap) else { continue };
                    task.push(t.clone());
                    metric.push(met.column);
                    axis.push(ax.column());
                    repr.push(ax.name(i));
                    n_cells.push(s.cells as u32);
                    seeds.push(s.seeds as u32);
                    mean.push(s.mean);
                    lo.push(s.ci.map(|c| c.0));
                    hi.push(s.ci.map(|c| c.1));
                    iqm.push(s.iqm);
                    t_lo.push(s.t.map(|c| c.0));
                    t_hi.push(s.t.map(|c| c.1));
                    t_source.push(s.spread.name());
                }
            }
        }
    }
    DataFrame::new_infer_height(vec![
        Column::new("task".into(), task),
        Column::new("metric".into(), metric),
        Column::new("axis".into(), axis),
        Column::new("repr".into(), repr),
        Column::new("cells".into(), n_cells),
        Column::new("seeds".into(), seeds),
        Column::new("mean".into(), mean),
        Column::new("ci_low".into(), lo),
        Column::new("ci_high".into(), hi),
        Column::new("iqm".into(), iqm),
        Column::new("t_low".into(), t_lo),
        Column::new("t_high".into(), t_hi),
        Column::new("t_source".into(), t_source),
    ])
}

/// One row per (task, metric, action x, action y ≠ x): P(x beats y), its 95 % stratified-bootstrap
/// interval (rliable's) and score interval (`stats::improvement_score_interval`), the states it averages, the permutation p-value for "no difference", Holm-adjusted over
/// the task's pairs, and the verdict that follows from the adjusted value.
pub fn improvement_table(cells: &Cells, bootstrap: &Bootstrap) -> PolarsResult<DataFrame> {
    let (mut task, mut metric, mut xs, mut ys, mut p, mut states) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut lo, mut hi, mut pv, mut ph, mut verdicts) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut score_lo, mut score_hi) = (Vec::new(), Vec::new());
    let (mut paired_difference, mut paired_blocks, mut paired_p, mut paired_holm) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for t in cells.tasks() {
        let actions = cells.present(&t, Axis::Action);
        for (m, met) in METRICS.iter().enumerate() {
            let found = improvements(cells, &t, m, bootstrap);
            let pairs = paired(cells, &t, m);
            for &x in &actions {
                for &y in actions.iter().filter(|&&y| y != x) {
                    let Some((imp, p_holm)) = found.get(&(x, y)) else { continue };
                    task.push(t.clone());
                    metric.push(met.column);
                    xs.push(action_name(x));
                    ys.push(action_name(y));
                    p.push(imp.probability);
                    states.push(imp.strata as u32);
                    lo.push(imp.ci.map(|c| c.0));
                    hi.push(imp.ci.map(|c| c.1));
                    score_lo.push(imp.score.map(|c| c.0));
                    score_hi.push(imp.score.map(|c| c.1));
                    pv.push(imp.p_value);
                    ph.push(*p_holm);
                    verdicts.push(verdict(action_name(x), action_name(y), imp, *p_holm));
                    let pair = pairs.get(&(x, y));
                    paired_difference.push(pair.map(|p| p.difference));
                    paired_blocks.push(pair.map(|p| p.blocks as u32));
                    paired_p.push(pair.map(|p| p.p_value));
                    paired_holm.push(pair.map(|p| p.p_holm));
                }
            }
        }
    }
    DataFrame::new_infer_height(vec![
        Column::new("task".into(), task),
        Column::new("metric".into(), metric),
        Column::new("action_repr".into(), xs),
        Column::new("over_action_repr".into(), ys),
        Column::new("probability".into(), p),
        Column::new("ci_low".into(), lo),
        Column::new("ci_high".into(), hi),
        Column::new("score_low".into(), score_lo),
        Column::new("score_high".into(), score_hi),
        Column::new("states".into(), states),
        Column::new("p_value".into(), pv),
        Column::new("p_holm".into(), ph),
        Column::new("verdict".into(), verdicts),
        Column::new("paired_difference".into(), paired_difference),
        Column::new("paired_blocks".into(), paired_blocks),
        Column::new("paired_p_value".into(), paired_p),
        Column::new("paired_p_holm".into(), paired_holm),
    ])
}

/// The spread (largest minus smallest marginal mean) along an axis, over the 6 × 6 square of the
/// representations both axes share: the RM action's cells are left out of both axes' marginals, so
/// both spreads compare like with like. Returns the spread and the representations it spans.
pub fn spread(cells: &Cells, task: &str, metric: usize, axis: Axis) -> Option<(f64, usize)> {
    let means: BTreeMap<(usize, usize), f64> = cells
        .of_task(task)
        .filter_map(|(s, a, v)| Some(((s, a), super::stats::mean(&v[metric])?)))
        .collect();
    spread_of_means(&means, axis)
}

/// [`spread`] from per-cell means keyed by (state, action): the one definition the summary and the
/// claims' bootstrap both use.
pub fn spread_of_means(means: &BTreeMap<(usize, usize), f64>, axis: Axis) -> Option<(f64, usize)> {
    let mut by: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for (&(s, a), &m) in means {
        if super::vocabulary::action_only(action_name(a)) {
            continue;
        }
        by.entry(if axis == Axis::Action { a } else { s }).or_default().push(m);
    }
    let marginals: Vec<f64> = by.values().filter_map(|v| super::stats::mean(v)).collect();
    if marginals.len() < 2 {
        return None;
    }
    let max = marginals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = marginals.iter().copied().fold(f64::INFINITY, f64::min);
    Some((max - min, marginals.len()))
}
