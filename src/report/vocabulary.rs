//! The report's vocabulary: the metrics of the paper's heatmaps (their column, title, fixed scale
//! and which way is better), the paper's order of the representations in figures and tables, and
//! their symbols. Names, orders and symbols are the orientation crate's (`lierl_orientation`, the
//! owner of the representations); this module only picks them for the report.

use lierl_orientation::{ActionRepresentation, Representation};

/// Which end of a metric's scale is better.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Better {
    Higher,
    Lower,
}

/// The evaluation episodes a success rate counts: a job's Bernoulli trials behind the metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Episodes {
    /// Every evaluation's episodes (episodes × evaluations).
    AllEvaluations,
    /// The last evaluation's.
    LastEvaluation,
}

#[derive(Debug, Clone, Copy)]
pub struct Metric {
    pub column: &'static str,
    pub title: &'static str,
    /// The fixed scale of its figures, (low, high).
    pub range: (f64, f64),
    pub better: Better,
    /// For a success rate, the episodes it counts (an interval over them stands in where the seeds
    /// have no spread); None for a metric that is not a share of episodes.
    pub episodes: Option<Episodes>,
}

impl Metric {
    /// The best value of the scale.
    pub fn best(&self) -> f64 {
        match self.better {
            Better::Higher => self.range.1,
            Better::Lower => self.range.0,
        }
    }

    /// The value turned so that higher is better (what "beats", profiles and colour scales compare).
    pub fn oriented(&self, value: f64) -> f64 {
        match self.better {
            Better::Higher => value,
            Better::Lower => -value,
        }
    }

    /// Where `value` lies on the scale from worst (0) to best (1), clamped.
    pub fn goodness(&self, value: f64) -> f64 {
        let (lo, hi) = self.range;
        let t = ((value - lo) / (hi - lo)).clamp(0.0, 1.0);
        match self.better {
            Better::Higher => t,
            Better::Lower => 1.0 - t,
        }
    }
}

/// The paper's three heatmap metrics (SPEC §5): every one is better higher (the reward per step is
/// in [−1, 0], closer to zero is better).
/// How many metrics the report reads: every per-metric array is this long.
pub const METRIC_COUNT: usize = 3;

pub const METRICS: [Metric; METRIC_COUNT] = [
    Metric { column: "avg_success_rate", title: "average success rate during training", range: (0.0, 1.0), better: Better::Higher, episodes: Some(Episodes::AllEvaluations) },
    Metric { column: "final_success_rate", title: "final success rate", range: (0.0, 1.0), better: Better::Higher, episodes: Some(Episodes::LastEvaluation) },
    Metric { column: "final_mean_reward", title: "average reward per step, final policy", range: (-1.0, 0.0), better: Better::Higher, episodes: None },
];

const fn state_names<const N: usize>(reprs: [Representation; N]) -> [&'static str; N] {
    let mut out = [""; N];
    let mut i = 0;
    while i < N {
        out[i] = reprs[i].name();
        i += 1;
    }
    out
}

const fn action_names<const N: usize>(reprs: [ActionRepresentation; N]) -> [&'static str; N] {
    let mut out = [""; N];
    let mut i = 0;
    while i < N {
        out[i] = reprs[i].name();
        i += 1;
    }
    out
}

/// The paper's figure order of the state representations (its columns).
pub const STATE_ORDER: [&str; Representation::PAPER_ORDER.len()] = state_names(Representation::PAPER_ORDER);
/// The paper's figure order of the action representations (its rows), RM last.
pub const ACTION_ORDER: [&str; ActionRepresentation::PAPER_ORDER.len()] = action_names(ActionRepresentation::PAPER_ORDER);

/// The paper's symbol of a representation, for figure labels (an unknown name is shown as it is).
pub fn symbol(name: &str) -> &str {
    match ActionRepresentation::parse(name) {
        Ok(repr) => repr.symbol(),
        Err(_) => name,
    }
}

/// Whether an action representation has no state of its name (RM: a way to act, not to observe): its
/// row is not one of the diagonal's, and its runs with every state count for it.
pub fn action_only(name: &str) -> bool {
    ActionRepresentation::parse(name).is_ok_and(|repr| repr.state_representation().is_none())
}

/// The paper's LaTeX symbol of a representation (its time table's header).
pub fn latex(name: &str) -> &str {
    match ActionRepresentation::parse(name) {
        Ok(repr) => repr.latex(),
        Err(_) => name,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_order_holds_every_representation_once() {
        let mut states = STATE_ORDER.to_vec();
        states.sort();
        let mut all: Vec<&str> = lierl_orientation::REPRESENTATION_NAMES.to_vec();
        all.sort();
        assert_eq!(states, all);
        assert_eq!(ACTION_ORDER[..6], STATE_ORDER, "actions: the states' order, then RM");
        assert_eq!(ACTION_ORDER[6], "rm");
        assert_eq!(STATE_ORDER[3..5], ["quat_plus", "quat"], "the paper puts S3+ before S3");
        assert_eq!(symbol("quat_plus"), "S3+");
        assert_eq!(symbol("rm"), "RM");
        assert_eq!(latex("r6"), r"$SO_3^{1:2}$");
        assert_eq!(symbol("nonsense"), "nonsense");
        let only: Vec<&str> = ACTION_ORDER.iter().copied().filter(|a| action_only(a)).collect();
        assert_eq!(only, ["rm"]);
        assert!(!action_only("nonsense"));
    }

    #[test]
    fn a_metric_knows_its_better_end() {
        let lower = Metric { column: "x", title: "x", range: (0.0, 2.0), better: Better::Lower, episodes: None };
        assert_eq!(lower.best(), 0.0);
        assert_eq!(lower.goodness(0.5), 0.75);
        assert!(lower.oriented(0.1) > lower.oriented(0.2));
        assert_eq!(METRICS[2].best(), 0.0);
        assert_eq!(METRICS[2].goodness(-0.25), 0.75);
    }
}
