//! The paper's qualitative findings (SPEC §5) tested on a sweep's task-A cells: `claims_<task>.md`.
//!
//! Each finding is a set of comparisons that must all hold, read from the corrected pairwise tests
//! of the summary (`aggregate::improvements`: permutation p-values of the runs' labels within each
//! state, Holm over the task's 21 action pairs per metric). A finding is **confirmed** when every one
//! of its comparisons holds (an intersection–union test: no further correction is needed for "all of
//! them"), **contradicted** when one of them is significantly reversed, and **not shown** otherwise,
//! with the count that held; each comparison quotes P(better > worse) with its score interval
//! (`stats::improvement_score_interval`) and its Holm-corrected p. "The action representation matters more than the state one" compares
//! the spreads of the marginal means along the two axes, with a bootstrap interval of their
//! difference that resamples the seeds within each cell (so it needs two seeds in every cell).

use std::collections::BTreeMap;
use std::fmt::Write;

use super::aggregate::{improvements, spread_of_means, state_name, Axis, Cells};
use super::stats::{mean, parallel_map, resampled_mean, stream_seed, Bootstrap, Improvement, SplitMix64};
use super::decomposition::Unavailable;
use super::vocabulary::{ACTION_ORDER, METRICS};

/// What a finding's comparisons support.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Confirmed,
    Contradicted,
    NotShown,
    /// Why it cannot be tested on these runs (missing representations, cells of one seed).
    NotTestable(String),
}

impl Verdict {
    pub fn text(&self) -> String {
        match self {
            Verdict::Confirmed => "**confirmed**".into(),
            Verdict::Contradicted => "**contradicted**".into(),
            Verdict::NotShown => "**not shown**".into(),
            Verdict::NotTestable(why) => format!("**not testable yet** ({why})"),
        }
    }
}

/// One finding with the evidence for it.
#[derive(Debug, Clone)]
pub struct Claim {
    pub finding: &'static str,
    /// How it is tested, in words.
    pub test: String,
    pub evidence: String,
    /// The verdict, its comparisons corrected over the finding's own (`Family::Finding`).
    pub verdict: Verdict,
    /// The verdict were they corrected over all the metric's action pairs (`Family::AllPairs`);
    /// None for a finding that is not a set of pairwise comparisons.
    pub all_pairs: Option<Verdict>,
}

fn index(names: &[&str], name: &str) -> Option<usize> {
    names.iter().position(|n| *n == name)
}

/// The family a finding's comparisons are corrected over (Holm): its own comparisons — the
/// prespecified primary family (docs/analysis_plan.md), as an intersection–union test needs no more —
/// or every action pair of the metric that shares a state (the summary's family; secondary).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    Finding,
    AllPairs,
}

/// One "x beats y" a finding needs: its test, and its p after Holm over each family.
struct Entry {
    label: String,
    imp: Improvement,
    finding_p: f64,
    all_pairs_p: f64,
}

/// "x beats y" tests a finding needs, with what the corrected tests say about each.
struct Comparisons<'a> {
    found: &'a BTreeMap<(usize, usize), (Improvement, f64)>,
    entries: Vec<Entry>,
    missing: Vec<String>,
}

/// Which of a finding's comparisons hold, show no difference, or are reversed, under one family.
struct Outcome<'e> {
    held: Vec<&'e Entry>,
    open: Vec<&'e Entry>,
    reversed: Vec<&'e Entry>,
}

impl<'a> Comparisons<'a> {
    fn new(found: &'a BTreeMap<(usize, usize), (Improvement, f64)>) -> Self {
        Comparisons { found, entries: Vec::new(), missing: Vec::new() }
    }

    fn require(&mut self, better: &str, worse: &str) {
        let (Some(x), Some(y)) = (index(&super::vocabulary::ACTION_ORDER, better), index(&super::vocabulary::ACTION_ORDER, worse)) else {
            return;
        };
        let label = format!("{better} > {worse}");
        match self.found.get(&(x, y)) {
            None => self.missing.push(label),
            Some((imp, p)) => self.entries.push(Entry { label, imp: *imp, finding_p: f64::NAN, all_pairs_p: *p }),
        }
        // Holm over the finding's own comparisons, from their exact p-values.
        let adjusted = super::stats::holm(&self.entries.iter().map(|e| e.imp.p_value).collect::<Vec<_>>());
        for (e, p) in self.entries.iter_mut().zip(adjusted) {
            e.finding_p = p;
        }
    }

    fn outcome(&self, family: Family) -> Outcome<'_> {
        let mut out = Outcome { held: Vec::new(), open: Vec::new(), reversed: Vec::new() };
        for e in &self.entries {
            let p = match family {
                Family::Finding => e.finding_p,
                Family::AllPairs => e.all_pairs_p,
            };
            if p >= 0.05 {
                out.open.push(e);
            } else if e.imp.probability > 0.5 {
                out.held.push(e);
            } else {
                out.reversed.push(e);
            }
        }
        out
    }

    /// Every comparison must hold (an intersection–union test).
    fn verdict(&self, family: Family) -> Verdict {
        if !self.missing.is_empty() {
            return Verdict::NotTestable(format!("no run of {}", self.missing.join(", ")));
        }
        let o = self.outcome(family);
        if !o.reversed.is_empty() {
            Verdict::Contradicted
        } else if o.open.is_empty() {
            Verdict::Confirmed
        } else {
            Verdict::NotShown
        }
    }

    fn evidence(&self) -> String {
        let o = self.outcome(Family::Finding);
        let k = self.entries.len();
        let text = |e: &Entry| {
            format!(
                "{}: P = {:.2} {}, Holm p = {} over the finding's {k}, {} over all pairs",
                e.label,
                e.imp.probability,
                super::stats::interval_text(e.imp.score, 2),
                super::stats::p_text(e.finding_p, e.imp.sampled, e.imp.p_value),
                super::stats::p_text(e.all_pairs_p, e.imp.sampled, e.imp.p_value)
            )
        };
        let list = |es: &[&Entry]| es.iter().map(|e| text(e)).collect::<Vec<_>>().join("; ");
        let mut parts = vec![format!("{} of {k} comparisons hold", o.held.len())];
        if !o.reversed.is_empty() {
            parts.push(format!("reversed: {}", list(&o.reversed)));
        }
        if !o.open.is_empty() {
            parts.push(format!("no detectable difference: {}", list(&o.open)));
        }
        if !o.held.is_empty() {
            parts.push(format!("held: {}", list(&o.held)));
        }
        parts.join(". ")
    }
}

/// Action spread − state spread on one metric, with its basic bootstrap interval (each cell's mean
/// drawn from its seeds by `stats::resampled_mean`, which keeps the spread between seeds unbiased; the
/// basic interval, 2θ̂ − the draws' quantiles, because a max − min of noisy means is biased upward and
/// the percentile interval sits on that bias), or why there is none.
pub fn spread_difference(cells: &Cells, task: &str, metric: usize, bootstrap: &Bootstrap) -> Result<(f64, f64, f64, (f64, f64)), Unavailable> {
    let data = super::decomposition::square(cells, task, metric)?;
    let observed: BTreeMap<(usize, usize), f64> = data.iter().map(|(k, v)| (*k, mean(v).expect("non-empty"))).collect();
    let (Some((a, _)), Some((s, _))) = (spread_of_means(&observed, Axis::Action), spread_of_means(&observed, Axis::State)) else {
        return Err(Unavailable("fewer than two representations along an axis".into()));
    };
    let mut rng = SplitMix64::new(stream_seed(bootstrap.seed, &format!("claims/{task}/spread/{}", METRICS[metric].column)));
    let mut draws = Vec::with_capacity(bootstrap.resamples.max(1));
    for _ in 0..bootstrap.resamples.max(1) {
        let resampled: BTreeMap<(usize, usize), f64> = data
            .iter()
            .map(|(k, v)| (*k, resampled_mean(v, &mut rng)))
            .collect();
        let (ra, rs) = (spread_of_means(&resampled, Axis::Action).expect("same cells").0, spread_of_means(&resampled, Axis::State).expect("same cells").0);
        draws.push(ra - rs);
    }
    draws.sort_by(f64::total_cmp);
    let ci = super::decomposition::basic_interval(a - s, &draws, bootstrap.confidence).expect("draws");
    Ok((a, s, a - s, ci))
}

/// Whether `task`'s cells make a heatmap the findings can be read from: several states, more than
/// three actions, and actions that share a state (a diagonal compares pairs, not actions).
pub fn has_heatmap(cells: &Cells, task: &str) -> bool {
    cells.present(task, Axis::State).len() > 1 && cells.present(task, Axis::Action).len() > 3 && !cells.is_diagonal(task)
}

/// The findings of SPEC §5 on `task`'s cells.
pub fn claims(cells: &Cells, task: &str, bootstrap: &Bootstrap) -> Vec<Claim> {
    let metric = |column: &str| METRICS.iter().position(|m| m.column == column).expect("a metric");
    let (avg, fin, reward) = (metric("avg_success_rate"), metric("final_success_rate"), metric("final_mean_reward"));
    let found: Vec<_> = (0..METRICS.len()).map(|m| improvements(cells, task, m, bootstrap)).collect();
    let mut out = Vec::new();

    // 1. The action representation matters more than the state one.
    let mut lines = Vec::new();
    let mut verdicts = Vec::new();
    let spreads = parallel_map(&(0..METRICS.len()).collect::<Vec<_>>(), |&m| spread_difference(cells, task, m, bootstrap));
    for (met, spread) in METRICS.iter().zip(spreads) {
        match spread {
            Ok((a, s, d, (lo, hi))) => {
                lines.push(format!("{}: action spread {a:.3} − state spread {s:.3} = {d:+.3} [{lo:+.3}, {hi:+.3}]", met.title));
                verdicts.push(if lo > 0.0 { Verdict::Confirmed } else if hi < 0.0 { Verdict::Contradicted } else { Verdict::NotShown });
            }
            Err(why) => verdicts.push(Verdict::NotTestable(why.0)),
        }
    }
    let verdict = if let Some(v) = verdicts.iter().find(|v| matches!(v, Verdict::NotTestable(_))) {
        v.clone()
    } else if verdicts.contains(&Verdict::Contradicted) {
        Verdict::Contradicted
    } else if verdicts.iter().all(|v| *v == Verdict::Confirmed) {
        Verdict::Confirmed
    } else {
        Verdict::NotShown
    };
    out.push(Claim {
        finding: "The action representation matters more than the state representation",
        test: "on each of the three metrics, the spread of the action marginals exceeds that of the state marginals (both over the 6 × 6 square, RM left out)\
               : the 95 % interval of the difference (basic bootstrap over the seeds in each cell) lies above 0 (all three must hold); \
               beside it the two-way decomposition of the cell means (summary.md, decomposition.csv)"
            .into(),
        evidence: if lines.is_empty() { "–".into() } else { lines.join("; ") },
        verdict,
        all_pairs: None,
    });

    // 2–6: pairwise findings on the actions.
    let good = ["tangent", "matrix", "r6", "quat_plus"];
    let mut finding = |finding: &'static str, m: usize, test: String, pairs: &[(&str, &str)]| {
        let mut c = Comparisons::new(&found[m]);
        for (x, y) in pairs {
            c.require(x, y);
        }
        out.push(Claim { finding, test, evidence: c.evidence(), verdict: c.verdict(Family::Finding), all_pairs: Some(c.verdict(Family::AllPairs)) });
    };
    let others: Vec<(&str, &str)> = ACTION_ORDER.iter().filter(|y| **y != "tangent").map(|y| ("tangent", *y)).collect();
    finding("Tangent actions train fastest", avg, "tangent beats each other action on average success during training".into(), &others);
    let pairs: Vec<(&str, &str)> = ["matrix", "r6", "quat_plus"].iter().flat_map(|x| ["quat", "euler"].map(move |y| (*x, y))).collect();
    finding("matrix, r6 and quat_plus are good", fin, "each of matrix, r6, quat_plus beats quat and euler on final success".into(), &pairs);
    let pairs: Vec<(&str, &str)> = good.iter().flat_map(|x| ["quat", "euler"].map(move |y| (*x, y))).collect();
    finding("euler and quat are worst", fin, "each of tangent, matrix, r6, quat_plus beats quat and euler on final success".into(), &pairs);
    let pairs: Vec<(&str, &str)> = good.iter().map(|x| (*x, "rm")).collect();
    finding("RM actions perform poorly", fin, "each of tangent, matrix, r6, quat_plus beats rm on final success".into(), &pairs);

    // 6. Tangent's final reward is slightly lower: one of the good others beats it on final reward.
    let mut c = Comparisons::new(&found[reward]);
    for y in ["matrix", "r6", "quat_plus"] {
        c.require(y, "tangent");
    }
    // At least one must hold (a union of the three, so corrected over them too).
    let at_least_one = |family: Family| {
        let o = c.outcome(family);
        if !c.missing.is_empty() {
            c.verdict(family)
        } else if !o.held.is_empty() {
            Verdict::Confirmed
        } else if o.reversed.len() == 3 {
            Verdict::Contradicted
        } else {
            Verdict::NotShown
        }
    };
    let (verdict, all_pairs) = (at_least_one(Family::Finding), Some(at_least_one(Family::AllPairs)));
    out.push(Claim {
        finding: "Tangent actions' final reward is slightly lower (box-bound action scale)",
        test: "at least one of matrix, r6, quat_plus beats tangent on the final policy's reward per step (contradicted if \
               tangent beats all three)"
            .into(),
        evidence: c.evidence(),
        verdict,
        all_pairs,
    });
    out
}

/// "3 confirmed, 1 contradicted, 2 not shown, 0 not testable yet": the verdicts of `claims`, counted.
pub fn tally(claims: &[Claim]) -> String {
    let count = |f: &dyn Fn(&Verdict) -> bool| claims.iter().filter(|c| f(&c.verdict)).count();
    format!(
        "{} confirmed, {} contradicted, {} not shown, {} not testable yet",
        count(&|v| *v == Verdict::Confirmed),
        count(&|v| *v == Verdict::Contradicted),
        count(&|v| *v == Verdict::NotShown),
        count(&|v| matches!(v, Verdict::NotTestable(_)))
    )
}

/// `claims_<task>.md`.
pub fn markdown(sweep: &str, task: &str, cells: &Cells, claims: &[Claim]) -> String {
    let states = cells.present(task, Axis::State).len();
    let (lo, hi) = cells.seed_range(task);
    let n_cells = cells.values.keys().filter(|k| k.0 == task).count();
    // The Holm family: the action pairs that share a state (only those are compared).
    let actions = cells.present(task, Axis::Action);
    let with = |a: usize| -> std::collections::BTreeSet<usize> { cells.values.keys().filter(|k| k.0 == task && k.2 == a).map(|k| k.1).collect() };
    let pairs = actions.iter().enumerate().flat_map(|(i, &x)| actions[i + 1..].iter().map(move |&y| (x, y))).filter(|&(x, y)| !with(x).is_disjoint(&with(y))).count();
    let mut md = format!("# {sweep}: the paper's findings (SPEC §5), task {task}\n\n");
    let _ = writeln!(
        md,
        "Written by `lierl report` from the finished runs: {} cells over {states} state representation(s), {lo}–{hi} seeds \
         per cell. Each pairwise comparison is the summary's: P(X beats Y) averaged over the states both ran with, an \
         exact permutation test of the runs' labels within each state (every relabelling counted). \
         A finding is confirmed when all its comparisons hold, contradicted when one is significantly reversed, not \
         shown otherwise. The verdict corrects its comparisons by Holm over the finding's own (the prespecified primary \
         family, docs/analysis_plan.md: an intersection–union test needs no more); the next column gives the verdict \
         were they corrected over all the {pairs} action pair(s) of the metric that share a state, as the summary's table is. \
         States: {}.\n",
        n_cells,
        cells.present(task, Axis::State).iter().map(|&s| state_name(s)).collect::<Vec<_>>().join(", ")
    );
    md.push_str("| finding | test | verdict (Holm over the finding's comparisons) | over all pairs | evidence |\n|---|---|---|---|---|\n");
    for c in claims {
        let all = c.all_pairs.as_ref().map_or("–".to_string(), |v| if *v == c.verdict { "the same".to_string() } else { v.text() });
        let _ = writeln!(md, "| {} | {} | {} | {all} | {} |", c.finding, c.test, c.verdict.text(), c.evidence);
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::aggregate::action_name;
    use crate::report::JobRow;

    #[test]
    fn the_verdict_is_the_findings_family_and_all_pairs_stand_beside_it() {
        let imp = |probability: f64, p_value: f64| Improvement { probability, strata: 6, ci: None, score: None, p_value, sampled: None };
        let (tangent, matrix, r6) = (0, 1, 2);
        // Raw p 0.02 and 0.001; Holm over all 21 pairs made them 0.2 and 0.01.
        let found: BTreeMap<(usize, usize), (Improvement, f64)> =
            [((tangent, matrix), (imp(0.8, 0.02), 0.2)), ((tangent, r6), (imp(0.9, 0.001), 0.01))].into_iter().collect();
        let mut c = Comparisons::new(&found);
        c.require("tangent", "matrix");
        c.require("tangent", "r6");
        // Holm over the finding's two: 0.02 · 1 and 0.001 · 2, both below 0.05.
        assert_eq!((c.entries[0].finding_p, c.entries[1].finding_p), (0.02, 0.002));
        assert_eq!(c.verdict(Family::Finding), Verdict::Confirmed);
        assert_eq!(c.verdict(Family::AllPairs), Verdict::NotShown);
        assert!(c.evidence().contains("tangent > matrix: P = 0.80 [no interval: a cell of one run], Holm p = 0.020 over the finding's 2, 0.200 over all pairs"), "{}", c.evidence());
        // A reversal within the finding contradicts it there and only there.
        let found: BTreeMap<(usize, usize), (Improvement, f64)> = [((tangent, matrix), (imp(0.1, 0.01), 0.1))].into_iter().collect();
        let mut c = Comparisons::new(&found);
        c.require("tangent", "matrix");
        assert_eq!((c.verdict(Family::Finding), c.verdict(Family::AllPairs)), (Verdict::Contradicted, Verdict::NotShown));
    }

    /// A task-A grid where the actions differ (by `spread` × a fixed ladder) and the states barely.
    fn cells(seeds: usize, spread: f64) -> Cells {
        let mut jobs = Vec::new();
        let states = ["tangent", "matrix", "r6", "quat_plus", "quat", "euler"];
        let actions = ["tangent", "matrix", "r6", "quat_plus", "quat", "euler", "rm"];
        let level = [0.9, 0.8, 0.75, 0.7, 0.3, 0.2, 0.1];
        for (si, s) in states.iter().enumerate() {
            for (ai, a) in actions.iter().enumerate() {
                for seed in 0..seeds {
                    let noise = 0.01 * ((seed * 7 + si * 3 + ai) % 5) as f64;
                    let v = level[ai] * spread + noise;
                    jobs.push(JobRow {
                        task: "direct".into(),
                        state: s.to_string(),
                        action: a.to_string(),
                        metrics: [Some(v), Some(v), Some(v - 1.0)],
                        episodes: [None; 3],
                        seed: None,
                        train_seconds: None,
                        rollout_seconds: None,
                        total_steps: None,
                        torch_threads: None,
                        machine: None,
                    });
                }
            }
        }
        Cells::new(&jobs)
    }

    #[test]
    fn a_diagonal_is_compared_by_pair_and_has_no_findings() {
        let full = cells(2, 1.0);
        assert!(!full.is_diagonal("direct") && has_heatmap(&full, "direct"));
        let diagonal = Cells {
            values: full.values.iter().filter(|(k, _)| k.1 == k.2).map(|(k, v)| (k.clone(), v.clone())).collect(),
            episodes: Default::default(),
            seeds: Default::default(),
        };
        assert!(diagonal.is_diagonal("direct") && !has_heatmap(&diagonal, "direct"), "a diagonal answers no finding");
        let md = crate::report::summary::summary_markdown("d", &diagonal, &Bootstrap::default(), "");
        assert!(md.contains("| pair (state → action) | seeds | mean | 95 % t interval |") && md.contains("| tangent → tangent | 2 |"), "{md}");
        assert!(!md.contains("Spread of the marginal means") && !md.contains("Probability of improvement"), "{md}");
        // One action over several states is no diagonal: its marginal over the states means something.
        let column = Cells {
            values: full.values.iter().filter(|(k, _)| k.2 == 0).map(|(k, v)| (k.clone(), v.clone())).collect(),
            episodes: Default::default(),
            seeds: Default::default(),
        };
        assert!(!column.is_diagonal("direct"));
    }

    #[test]
    fn clear_action_effects_confirm_the_findings_and_one_seed_tests_nothing() {
        let b = Bootstrap::default();
        let clear = claims(&cells(3, 1.0), "direct", &b);
        assert_eq!(clear.len(), 6);
        assert_eq!(clear[0].verdict, Verdict::Confirmed, "{:?}", clear[0]);
        for c in &clear[1..5] {
            assert_eq!(c.verdict, Verdict::Confirmed, "{c:?}");
        }
        // Each comparison quotes P(better > worse) with its score interval and its corrected p.
        // 3 runs beating 3 in each of 6 states: the score interval, not the bootstrap's point [1.00, 1.00].
        assert!(clear[1].evidence.contains("tangent > matrix: P = 1.00 [0.87, 1.00], Holm p = "), "{}", clear[1].evidence);
        // Tangent has the best reward here: the "slightly lower" finding is contradicted.
        assert_eq!(clear[5].verdict, Verdict::Contradicted, "{:?}", clear[5]);
        // One seed per cell: the spread has no interval, and no pairwise comparison survives Holm.
        let one = claims(&cells(1, 1.0), "direct", &b);
        assert!(matches!(one[0].verdict, Verdict::NotTestable(_)), "{:?}", one[0]);
        for c in &one[1..5] {
            assert_eq!(c.verdict, Verdict::NotShown, "{c:?}");
        }
        // A grid without r6 actions cannot test the findings that name r6, and says so.
        let mut partial = cells(3, 1.0);
        partial.values.retain(|k, _| action_name(k.2) != "r6");
        let some = claims(&partial, "direct", &b);
        assert!(matches!(&some[2].verdict, Verdict::NotTestable(why) if why.contains("r6 > quat")), "{:?}", some[2]);
        assert_eq!(some[4].verdict, Verdict::NotTestable("no run of r6 > rm".into()));
        // The spreads compare only over a full square: a missing cell (a diagonal, a grid of some
        // pairs) leaves the marginals over different cells, and the finding says so.
        let mut holed = cells(3, 1.0);
        holed.values.retain(|k, _| !(state_name(k.1) == "quat" && action_name(k.2) == "euler"));
        let holed = claims(&holed, "direct", &b);
        assert!(matches!(&holed[0].verdict, Verdict::NotTestable(why) if why == "1 of the 36 cells of its 6 × 6 square of states and actions have no run"), "{:?}", holed[0]);
        assert_eq!(holed[1].verdict, Verdict::Confirmed, "the pairwise findings need no full square: {:?}", holed[1]);
        // No effect at all: nothing is confirmed.
        let flat = claims(&cells(3, 0.0), "direct", &b);
        assert!(flat.iter().all(|c| c.verdict != Verdict::Confirmed), "{flat:?}");
    }
}
