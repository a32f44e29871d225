//! The paper's published numbers, kept in the repository (`reference/`, with their source in
//! `reference/README.md`) and drawn or tabulated beside a sweep's own results: the time table of
//! task A and the pick-and-place success curves of task C.

const TIME_TABLE: &str = include_str!("reference/paper_time_table.csv");
const PICKPLACE_CURVES: &str = include_str!("reference/pickplace_success_curves.csv");

/// The task the paper's time table was measured on, and its budget.
pub const TIME_TABLE_TASK: &str = "direct";
pub const TIME_TABLE_STEPS: u64 = 200_000;
/// The task of the paper's success-curve figure, and how many runs its curves average.
pub const CURVES_TASK: &str = "pickplace";
pub const CURVES_RUNS: usize = 5;

/// The paper's (train, rollout) seconds for a representation (state = action, or the RM action).
pub fn paper_times(repr: &str) -> Option<(f64, f64)> {
    TIME_TABLE.lines().skip(1).find_map(|line| {
        let mut fields = line.split(',');
        (fields.next()? == repr).then_some(())?;
        Some((fields.next()?.parse().ok()?, fields.next()?.parse().ok()?))
    })
}

/// The paper's pick-and-place curve for a representation (same for state and action):
/// (env steps, success rate) points, or None where the figure has no such curve.
pub fn paper_curve(repr: &str) -> Option<Vec<(f64, f64)>> {
    let mut lines = PICKPLACE_CURVES.lines();
    let header: Vec<&str> = lines.next()?.split(',').collect();
    let name = match repr {
        "tangent" => "lie_algebra",
        "matrix" => "so3_matrix",
        "quat_plus" => "quat_plus",
        _ => return None,
    };
    let column = header.iter().position(|h| *h == name)?;
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|line| {
            let fields: Vec<&str> = line.split(',').collect();
            Some((fields.first()?.parse().ok()?, fields.get(column)?.parse().ok()?))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_numbers_are_there() {
        assert_eq!(paper_times("tangent"), Some((18.8, 19.5)));
        assert_eq!(paper_times("rm"), Some((28.9, 32.7)));
        assert_eq!(paper_times("nope"), None);
        let tangent = paper_curve("tangent").unwrap();
        assert_eq!(tangent.len(), 80);
        assert_eq!(tangent[0], (6400.0, 0.0));
        // SPEC §5: final success ≈ 0.68 (tangent), 0.33 (matrix), 0.49 (quat_plus).
        assert!((tangent.last().unwrap().1 - 0.68).abs() < 0.01);
        assert!((paper_curve("matrix").unwrap().last().unwrap().1 - 0.33).abs() < 0.01);
        assert!((paper_curve("quat_plus").unwrap().last().unwrap().1 - 0.49).abs() < 0.01);
        assert!(paper_curve("euler").is_none());
    }
}
