//! `summary.md`: per task and metric the marginals with their intervals, the spread along each
//! axis ("the action representation matters more"), the probability-of-improvement matrix with its
//! corrected verdicts, and the profiles' optimality gaps and seed-count note.

use super::aggregate::{action_name, improvements, spread, verdict, Axis, Cells, Spread, Summary};
use super::stats::Bootstrap;
use super::vocabulary::METRICS;

/// The Markdown summary: the marginals side by side, the spread along each axis, and the
/// probability-of-improvement matrix of the action representations.
pub fn summary_markdown(sweep: &str, cells: &Cells, bootstrap: &Bootstrap, counts: &str) -> String {
    use std::fmt::Write;
    let mut md = format!("# {sweep}: aggregates over seeds\n\n{counts}\n\n");
    let _ = writeln!(
        md,
        "Means over seeds with {:.0} % stratified bootstrap intervals ({} resamples, seed {}); IQM = \
         interquartile mean. A marginal averages its cells' means (each cell weighs the same) and \
         resamples seeds within each cell, so it has an interval only where every cell it averages has \
         two seeds or more (a single run has no spread to resample). At 2–5 seeds a cell the percentile \
         bootstrap covers less than its level (measured: ~85 % for a marginal over 6 cells of 3 seeds, ~75 % \
         for one such cell; a cell of 2 seeds gets their range, ~50 %), so the Student-t interval with \
         Welch–Satterthwaite degrees of freedom over the cells (within the metric's range; exact for normal \
         seeds of equal spread, a little below its level where one noisy cell of few seeds dominates) stands \
         beside it: read that one at few seeds. A cell's Student-t interval (cells.csv's `_t_low`, `_t_high`; \
         the heatmaps) is exact for normal seeds and wide at few of them (± 12.7 s/√2 at 2 seeds, ± 4.3 s/√3 \
         at 3); its bootstrap interval (cells.csv's `_ci_low`, `_ci_high`) is the spread of its seeds rather \
         than a 95 % interval. \"X beats Y\" is a permutation test of the runs' labels within each state, valid at any seed \
         count, its p-value exact (every relabelling counted, not sampled; the metrics compared as the counts \
         of episodes they are, so equal counts tie); P(X beats Y) has Newcombe's score interval (averaged over the states; it does not collapse where \
         every run of X beats every run of Y, as a bootstrap of 3 runs a side does to [1.00, 1.00]; \
         probability_of_improvement.csv's `score_low`, `score_high`, beside rliable's stratified bootstrap, \
         `ci_low`, `ci_high`). Where every cell's seeds scored alike (at the ceiling, say) an interval over the \
         seeds would be [x, x]; a success rate then shows the Clopper–Pearson interval of the pooled evaluation \
         episodes (its successes out of its episodes; `_t_source` = `episodes` in cells.csv), another metric none.\n",
        bootstrap.confidence * 100.0,
        bootstrap.resamples,
        bootstrap.seed
    );
    let fmt = |s: Option<Summary>| match s {
        Some(s) if s.seeds == 1 => format!("{:.3} (1 seed: no interval)", s.mean),
        // One seed in every cell: the stratified bootstrap has nothing to resample.
        Some(s) if s.seeds == s.cells => format!("{:.3} (IQM {:.3}, {} cells of 1 seed: no interval)", s.mean, s.iqm, s.cells),
        Some(s) if s.spread != Spread::Seeds => {
            format!("{:.3} (IQM {:.3}, {} cells, {} seeds; no spread across the seeds)", s.mean, s.iqm, s.cells, s.seeds)
        }
        Some(Summary { ci: Some((lo, hi)), .. }) => {
            let s = s.expect("matched");
            format!("{:.3} [{lo:.3}, {hi:.3}] (IQM {:.3}, {} cells, {} seeds)", s.mean, s.iqm, s.cells, s.seeds)
        }
        Some(s) => format!(
            "{:.3} (IQM {:.3}, {} cells, {} seeds; no interval: {} of the cells have 1 seed)",
            s.mean, s.iqm, s.cells, s.seeds, s.single_run_cells
        ),
        None => "–".into(),
    };
    for task in cells.tasks() {
        let _ = writeln!(md, "## Task {task}\n");
        let pairs_only = cells.is_diagonal(&task);
        if pairs_only {
            let _ = writeln!(
                md,
                "Each state of this sweep ran with one action only (a diagonal, `pairs = \"same\"`): a state and its action \
                 cannot be told apart, so there are no marginals, spreads or probabilities of improvement; each pair is one \
                 cell, compared as it is.\n"
            );
        }
        for (m, metric) in METRICS.iter().enumerate() {
            let _ = writeln!(md, "### {} (`{}`)\n", metric.title, metric.column);
            if pairs_only {
                let _ = writeln!(md, "| pair (state → action) | seeds | mean | 95 % t interval |\n|---|---:|---:|---|");
                let mut rows: Vec<(f64, String)> = cells
                    .cell_keys(&task)
                    .into_iter()
                    .filter_map(|(s, a)| {
                        let c = cells.cell(&task, m, s, a, bootstrap)?;
                        let interval = match c {
                            Summary { seeds: 1, .. } => "– (1 seed)".to_string(),
                            Summary { t: Some(t), spread: Spread::Episodes, .. } => format!("{} (Clopper–Pearson over the episodes)", super::stats::interval_text(Some(t), 3)),
                            Summary { spread: Spread::None, .. } => "none (no spread across the seeds)".to_string(),
                            Summary { t, .. } => super::stats::interval_text(t, 3),
                        };
                        let row = format!("| {} → {} | {} | {:.3} | {interval} |", super::aggregate::state_name(s), action_name(a), c.seeds, c.mean);
                        Some((metric.oriented(c.mean), row))
                    })
                    .collect();
                rows.sort_by(|x, y| y.0.total_cmp(&x.0));
                for (_, row) in rows {
                    let _ = writeln!(md, "{row}");
                }
                md.push('\n');
                continue;
            }
            let action_spread = spread(cells, &task, m, Axis::Action);
            let state_spread = spread(cells, &task, m, Axis::State);
            match (action_spread, state_spread) {
                (Some((a, na)), Some((s, ns))) => {
                    // Spreads within a few hundredths of each other (on a [0, 1] or [-1, 0] scale) are
                    // no finding either way; say so instead of naming a winner.
                    let verdict = if (a - s).abs() < 0.02 {
                        "no clear difference between the two at this budget"
                    } else if a > s {
                        "the action representation matters more"
                    } else {
                        "the state representation matters as much or more"
                    };
                    let _ = writeln!(
                        md,
                        "Spread of the marginal means: {a:.3} over {na} action representations, {s:.3} over {ns} state \
                         representations (over the 6 × 6 square: the RM action's cells left out): {verdict}.\n"
                    );
                }
                _ => {
                    let _ = writeln!(md, "Too few representations along an axis to compare the spreads.\n");
                }
            }
            if let Ok(d) = super::decomposition::decompose(cells, &task, m, bootstrap) {
                let part = |i: usize, v: f64| format!("{v:.3} [{:.3}, {:.3}]", d.intervals[i].0, d.intervals[i].1);
                let _ = writeln!(
                    md,
                    "Two-way decomposition of the {} × {} cell means (state × action, RM's cells left out; standard deviations on \
                     their degrees of freedom, 95 % basic bootstrap intervals over the seeds in each cell): action effects {}, \
                     state effects {}, interaction {} (what neither explains, the cells' seed noise included).\n",
                    d.states,
                    d.actions,
                    part(0, d.estimate.action),
                    part(1, d.estimate.state),
                    part(2, d.estimate.interaction)
                );
            }
            let _ = writeln!(md, "| marginal | representation | mean [95 % bootstrap CI] | 95 % t interval (Welch) |\n|---|---|---|---|");
            for axis in [Axis::Action, Axis::State] {
                for i in cells.present(&task, axis) {
                    let label = if axis == Axis::Action { "action, over states" } else { "state, over actions" };
                    let marginal = cells.marginal(&task, m, axis, i, bootstrap);
                    let welch = match marginal {
                        Some(Summary { t: Some((lo, hi)), spread: Spread::Episodes, .. }) => format!("[{lo:.3}, {hi:.3}] (Clopper–Pearson over the episodes)"),
                        Some(Summary { spread: Spread::None, .. }) => "none (no spread across the seeds)".to_string(),
                        Some(Summary { t: Some((lo, hi)), .. }) => format!("[{lo:.3}, {hi:.3}]"),
                        _ => "–".to_string(),
                    };
                    let _ = writeln!(md, "| {label} | {} | {} | {welch} |", axis.name(i), fmt(marginal));
                }
            }
            let actions = cells.present(&task, Axis::Action);
            let found = improvements(cells, &task, m, bootstrap);
            if actions.len() > 1 {
                let _ = writeln!(md, "\nProbability of improvement, P(row action beats column action), averaged over the states both ran with \
                                       (* where the difference holds after Holm's correction over the {} pairs, family-wise 5 %):\n",
                                 found.len() / 2);
                let header: Vec<&str> = actions.iter().map(|&a| action_name(a)).collect();
                let _ = writeln!(md, "| action | {} | vs all others |", header.join(" | "));
                let _ = writeln!(md, "|---|{}---|", "---|".repeat(actions.len()));
                for &x in &actions {
                    let mut row = Vec::new();
                    let mut others = Vec::new();
                    for &y in &actions {
                        if x == y {
                            row.push("–".to_string());
                        } else if let Some((imp, p_holm)) = found.get(&(x, y)) {
                            others.push(imp.probability);
                            let mark = if *p_holm < 0.05 { "*" } else { "" };
                            row.push(format!("{:.2}{mark}", imp.probability));
                        } else {
                            row.push("n/a".to_string());
                        }
                    }
                    let all = super::stats::mean(&others).map_or("n/a".to_string(), |p| format!("{p:.2}"));
                    let _ = writeln!(md, "| {} | {} | {all} |", action_name(x), row.join(" | "));
                }
                let mut held: Vec<String> = Vec::new();
                let mut open = 0;
                for (&(x, y), (imp, p_holm)) in &found {
                    if x > y {
                        continue; // each unordered pair once
                    }
                    let v = verdict(action_name(x), action_name(y), imp, *p_holm);
                    if v == "no detectable difference" {
                        open += 1;
                    } else {
                        // The probability is the winner's: P(winner > loser), as the verdict reads.
                        let (w, l, imp) = match found.get(&(y, x)) {
                            Some((reverse, _)) if imp.probability < 0.5 => (y, x, reverse),
                            _ => (x, y, imp),
                        };
                        held.push(format!(
                            "{v} (P({} > {}) = {:.2} {}, Holm p = {})",
                            action_name(w),
                            action_name(l),
                            imp.probability,
                            super::stats::interval_text(imp.score, 2),
                            super::stats::p_text(*p_holm, imp.sampled, imp.p_value)
                        ));
                    }
                }
                let _ = writeln!(
                    md,
                    "\nAfter Holm's correction: {}; {open} pair(s) with no detectable difference.",
                    if held.is_empty() { "no pair differs detectably".to_string() } else { held.join("; ") }
                );
                // The same pairs, paired by seed: the design's blocks (same seed, same goals in every cell).
                let pairs = super::aggregate::paired(cells, &task, m);
                if !pairs.is_empty() {
                    let mut differ = Vec::new();
                    let (mut only_paired, mut only_unpaired, mut total) = (0, 0, 0);
                    for (&(x, y), p) in pairs.iter().filter(|((x, y), _)| x < y) {
                        total += 1;
                        let unpaired = found.get(&(x, y)).is_some_and(|(_, h)| *h < 0.05);
                        if p.p_holm < 0.05 {
                            let (w, l, d) = if p.difference >= 0.0 { (x, y, p.difference) } else { (y, x, -p.difference) };
                            differ.push(format!("{} > {} by {d:.3} (Holm p = {})", action_name(w), action_name(l), super::stats::p_text(p.p_holm, None, p.p_value)));
                            only_paired += usize::from(!unpaired);
                        } else {
                            only_unpaired += usize::from(unpaired);
                        }
                    }
                    let blocks = pairs.values().map(|p| p.blocks).max().unwrap_or(0);
                    let _ = writeln!(
                        md,
                        "\nPaired by seed (the runs of one seed in one state share their torch seed and goals: an exact sign-flip test \
                         of the mean paired difference over up to {blocks} state × seed pairs, Holm over the {total} pairs): {} differ — {}; \
                         {only_paired} of them not detected unpaired, {only_unpaired} detected unpaired only.",
                        differ.len(),
                        if differ.is_empty() { "none".to_string() } else { differ.join("; ") }
                    );
                }
            }
            md.push('\n');
            md.push_str(&super::profiles::markdown(cells, &task, m, bootstrap));
        }
    }
    md
}
