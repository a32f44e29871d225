//! The two-way decomposition of a task's square of cell means, the reading of "the action
//! representation matters more than the state one" that the spreads of marginal means hide.
//!
//! Over the full square of states × actions (RM's cells left out, as for the spreads), each cell's
//! mean over its seeds is split as y(s, a) = μ + α(a) + β(s) + γ(s, a): α the action effects (row
//! mean − grand mean), β the state effects, γ what neither explains (the interaction, and with it the
//! cells' seed noise). Each part is summarised by its standard deviation on its degrees of freedom —
//! √(Σα²/(A − 1)), √(Σβ²/(S − 1)), √(Σγ²/((A − 1)(S − 1))) — the ANOVA mean squares' scale, so
//! that "the action effects vary twice as much as the state effects" reads off directly, beside how
//! much the interaction varies. Their intervals resample the seeds within each cell
//! (`stats::resampled_mean`) and are basic bootstrap intervals (2θ̂ − upper and lower quantiles):
//! a standard deviation of noisy means is biased upward, and the percentile interval sits on the bias.
//!
//! Reference tests: beside this module's unit tests, python_workers/tests/test_report_statistics.py
//! recomputes the report's numbers independently (numpy least squares: the two-way decomposition) from the real `lierl report`'s output and
//! from the committed figures.

use std::collections::BTreeMap;

use super::aggregate::{Axis, Cells};
use super::stats::{quantile_sorted, resampled_mean, stream_seed, Bootstrap, SplitMix64};
use super::vocabulary::METRICS;

/// The three parts' standard deviations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Effects {
    pub action: f64,
    pub state: f64,
    pub interaction: f64,
}

impl Effects {
    fn parts(self) -> [f64; 3] {
        [self.action, self.state, self.interaction]
    }
}

/// A task's decomposition on one metric.
#[derive(Debug, Clone, PartialEq)]
pub struct Decomposition {
    pub estimate: Effects,
    /// The basic bootstrap 95 % interval of each part (action, state, interaction), at least 0.
    pub intervals: [(f64, f64); 3],
    pub states: usize,
    pub actions: usize,
}

/// The parts' names, in `Effects::parts` order, as decomposition.csv writes them.
pub const PARTS: [&str; 3] = ["action", "state", "interaction"];

/// The decomposition of a full square of cell means (state, action) → mean.
pub fn effects(means: &BTreeMap<(usize, usize), f64>) -> Option<Effects> {
    let states: Vec<usize> = means.keys().map(|k| k.0).collect::<std::collections::BTreeSet<_>>().into_iter().collect();
    let actions: Vec<usize> = means.keys().map(|k| k.1).collect::<std::collections::BTreeSet<_>>().into_iter().collect();
    let (ns, na) = (states.len(), actions.len());
    if ns < 2 || na < 2 || means.len() != ns * na {
        return None;
    }
    let grand = means.values().sum::<f64>() / means.len() as f64;
    let row = |a: usize| states.iter().map(|&s| means[&(s, a)]).sum::<f64>() / ns as f64;
    let column = |s: usize| actions.iter().map(|&a| means[&(s, a)]).sum::<f64>() / na as f64;
    let alpha: BTreeMap<usize, f64> = actions.iter().map(|&a| (a, row(a) - grand)).collect();
    let beta: BTreeMap<usize, f64> = states.iter().map(|&s| (s, column(s) - grand)).collect();
    let gamma = means.iter().map(|(&(s, a), &y)| y - grand - alpha[&a] - beta[&s]);
    let sd = |squares: f64, dof: usize| (squares / dof as f64).sqrt();
    Some(Effects {
        action: sd(alpha.values().map(|v| v * v).sum(), na - 1),
        state: sd(beta.values().map(|v| v * v).sum(), ns - 1),
        interaction: sd(gamma.map(|v| v * v).sum(), (na - 1) * (ns - 1)),
    })
}

/// Why the cells allow no square (and so no spread difference and no decomposition): a cell without
/// runs, one axis of one representation, a cell of one seed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Unavailable(pub String);

/// The full square of `task`'s cells on one metric (RM's left out), every cell with two seeds or
/// more, or why there is none — what the spreads and the decomposition are read from.
pub fn square<'a>(cells: &'a Cells, task: &str, metric: usize) -> Result<BTreeMap<(usize, usize), &'a [f64]>, Unavailable> {
    let data: BTreeMap<(usize, usize), &[f64]> = cells
        .values
        .iter()
        .filter(|(k, (v, _))| k.0 == task && !v[metric].is_empty())
        .map(|(k, (v, _))| ((k.1, k.2), v[metric].as_slice()))
        .collect();
    // A diagonal's action and state marginals are the same numbers, and a missing cell leaves its row's
    // and column's means over other cells than the rest: only a full square is read.
    let states: std::collections::BTreeSet<usize> = data.keys().map(|k| k.0).collect();
    let actions: std::collections::BTreeSet<usize> = data.keys().map(|k| k.1).filter(|&a| !super::vocabulary::action_only(super::aggregate::action_name(a))).collect();
    let size = states.len() * actions.len();
    let filled = data.keys().filter(|k| actions.contains(&k.1)).count();
    if filled < size {
        return Err(Unavailable(format!("{} of the {size} cells of its {} × {} square of states and actions have no run", size - filled, states.len(), actions.len())));
    }
    if states.len() < 2 || actions.len() < 2 {
        return Err(Unavailable("fewer than two representations along an axis".into()));
    }
    let single = data.values().filter(|v| v.len() < 2).count();
    if single > 0 {
        return Err(Unavailable(format!("{single} of {} cells have one seed", data.len())));
    }
    Ok(data.into_iter().filter(|(k, _)| actions.contains(&k.1)).collect())
}

/// The basic bootstrap interval of `estimate` from its sorted resampled values: (2θ̂ − q(1 − α/2),
/// 2θ̂ − q(α/2)).
pub fn basic_interval(estimate: f64, sorted_draws: &[f64], confidence: f64) -> Option<(f64, f64)> {
    let tail = (1.0 - confidence) / 2.0;
    Some((2.0 * estimate - quantile_sorted(sorted_draws, 1.0 - tail)?, 2.0 * estimate - quantile_sorted(sorted_draws, tail)?))
}

/// `task`'s decomposition on `metric`, or why the cells do not allow one.
pub fn decompose(cells: &Cells, task: &str, metric: usize, bootstrap: &Bootstrap) -> Result<Decomposition, Unavailable> {
    let data = square(cells, task, metric)?;
    let observed: BTreeMap<(usize, usize), f64> = data.iter().map(|(k, v)| (*k, v.iter().sum::<f64>() / v.len() as f64)).collect();
    let estimate = effects(&observed).ok_or_else(|| Unavailable("not a full square".into()))?;
    let mut rng = SplitMix64::new(stream_seed(bootstrap.seed, &format!("decomposition/{task}/{}", METRICS[metric].column)));
    let mut draws: [Vec<f64>; 3] = Default::default();
    for _ in 0..bootstrap.resamples.max(1) {
        let resampled: BTreeMap<(usize, usize), f64> = data.iter().map(|(k, v)| (*k, resampled_mean(v, &mut rng))).collect();
        let e = effects(&resampled).expect("the same square");
        for (d, v) in draws.iter_mut().zip(e.parts()) {
            d.push(v);
        }
    }
    let mut intervals = [(0.0, 0.0); 3];
    for ((d, interval), value) in draws.iter_mut().zip(intervals.iter_mut()).zip(estimate.parts()) {
        d.sort_by(f64::total_cmp);
        let (lo, hi) = basic_interval(value, d, bootstrap.confidence).ok_or_else(|| Unavailable("no draws".into()))?;
        *interval = (lo.max(0.0), hi.max(0.0));
    }
    Ok(Decomposition { estimate, intervals, states: cells.present(task, Axis::State).len(), actions: data.keys().map(|k| k.1).collect::<std::collections::BTreeSet<_>>().len() })
}

/// One row per (task, metric, part): the part's standard deviation with its basic bootstrap
/// interval, over how many states and actions — decomposition.csv.
pub fn table(cells: &Cells, bootstrap: &Bootstrap) -> polars::prelude::PolarsResult<polars::prelude::DataFrame> {
    use polars::prelude::*;
    let (mut task, mut metric, mut part, mut sd, mut lo, mut hi, mut states, mut actions) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for t in cells.tasks() {
        for (m, met) in METRICS.iter().enumerate() {
            let Ok(d) = decompose(cells, &t, m, bootstrap) else { continue };
            for ((name, value), (l, h)) in PARTS.iter().zip(d.estimate.parts()).zip(d.intervals) {
                task.push(t.clone());
                metric.push(met.column);
                part.push(*name);
                sd.push(value);
                lo.push(l);
                hi.push(h);
                states.push(d.states as u32);
                actions.push(d.actions as u32);
            }
        }
    }
    DataFrame::new_infer_height(vec![
        Column::new("task".into(), task),
        Column::new("metric".into(), metric),
        Column::new("part".into(), part),
        Column::new("sd".into(), sd),
        Column::new("ci_low".into(), lo),
        Column::new("ci_high".into(), hi),
        Column::new("states".into(), states),
        Column::new("actions".into(), actions),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_additive_square_has_no_interaction_and_its_effects_are_the_rows_and_columns() {
        // y = 0.5 + α(a) + β(s): α = (−0.2, 0, 0.2), β = (−0.05, 0.05).
        let (alpha, beta) = ([-0.2, 0.0, 0.2], [-0.05, 0.05]);
        let means: BTreeMap<(usize, usize), f64> = (0..2).flat_map(|s| (0..3).map(move |a| ((s, a), 0.5 + alpha[a] + beta[s]))).collect();
        let e = effects(&means).unwrap();
        assert!((e.action - (0.08f64 / 2.0).sqrt()).abs() < 1e-12, "{e:?}");
        assert!((e.state - (0.005f64 / 1.0).sqrt()).abs() < 1e-12, "{e:?}");
        assert!(e.interaction < 1e-12, "{e:?}");
        // One cell off by 0.06: γ spreads it over its row and column, Σγ² = 0.06² · (1/2)(2/3).
        let mut bent = means.clone();
        *bent.get_mut(&(0, 0)).unwrap() += 0.06;
        let e = effects(&bent).unwrap();
        assert!((e.interaction - (0.0036f64 * (1.0 / 2.0) * (2.0 / 3.0) / 2.0).sqrt()).abs() < 1e-12, "{e:?}");
        let mut holed = means;
        holed.remove(&(1, 2));
        assert_eq!(effects(&holed), None, "only a full square");
    }

    #[test]
    fn the_basic_interval_reflects_the_draws_about_the_estimate() {
        let draws: Vec<f64> = (0..=100).map(|i| 1.0 + i as f64 / 100.0).collect(); // 1.0 … 2.0
        let (lo, hi) = basic_interval(1.2, &draws, 0.9).unwrap();
        // 2 · 1.2 − q(0.95) = 2.4 − 1.95, 2 · 1.2 − q(0.05) = 2.4 − 1.05.
        assert!((lo - 0.45).abs() < 1e-12 && (hi - 1.35).abs() < 1e-12, "({lo}, {hi})");
    }
}
