//! The report's probability of improvement at the paper's scale, its ranked path timed against the
//! sorting path it replaced, side by side in one process: one comparison of two actions over the 6
//! states, 100 seeds a cell each side (the paper's task A), success rates in 160ths (an evaluation's
//! 160 episodes, so with ties), the report's 2,000 resamples and as many permutations. Both paths
//! must give the same numbers to the last bit; it exits 1 if they do not.
//!
//! Run by `python_workers/benchmarks/bench_report.py` (`make bench`), which puts the line it prints
//! (JSON) into `benchmarks/results/amd-avx2/report.md`; `cargo run --example bench_statistics [REPEATS]`.

use std::time::Instant;

use lierl::report::stats::{Bootstrap, SplitMix64};

const STATES: usize = 6;
const SEEDS: usize = 100;

fn main() {
    let repeats: usize = std::env::args().nth(1).map_or(3, |a| a.parse().expect("REPEATS is a whole number"));
    let mut rng = SplitMix64::new(7);
    let mut runs = |level: f64| -> Vec<f64> {
        (0..SEEDS).map(|_| ((level + (rng.below(1000) as f64 / 1000.0 - 0.5) * 0.6).clamp(0.0, 1.0) * 160.0).round() / 160.0).collect()
    };
    let cells: Vec<(Vec<f64>, Vec<f64>)> = (0..STATES).map(|s| (runs(0.8 - 0.02 * s as f64), runs(0.7))).collect();
    let pairs: Vec<(&[f64], &[f64])> = cells.iter().map(|(x, y)| (x.as_slice(), y.as_slice())).collect();
    let bootstrap = Bootstrap::default();
    // Best of `repeats`; each repeat under its own label, as `improvement` remembers what it computed.
    let (mut ranked, mut sorting) = (f64::INFINITY, f64::INFINITY);
    let mut identical = true;
    for r in 0..repeats.max(1) {
        let label = format!("bench/{r}");
        let start = Instant::now();
        let fast = bootstrap.improvement(&pairs, &label).expect("both sides have runs");
        ranked = ranked.min(start.elapsed().as_secs_f64());
        let start = Instant::now();
        let general = bootstrap.improvement_by_sorting(&pairs, &label).expect("both sides have runs");
        sorting = sorting.min(start.elapsed().as_secs_f64());
        let bits = |i: &lierl::report::stats::Improvement| {
            (i.probability.to_bits(), i.p_value.to_bits(), i.ci.map(|(a, b)| (a.to_bits(), b.to_bits())))
        };
        identical &= bits(&fast) == bits(&general);
    }
    println!(
        "{{\"strata\": {STATES}, \"seeds\": {SEEDS}, \"resamples\": {}, \"repeats\": {}, \"ranked_seconds\": {ranked:.6}, \"sorting_seconds\": {sorting:.6}, \"identical\": {identical}}}",
        bootstrap.resamples,
        repeats.max(1)
    );
    if !identical {
        eprintln!("bench_statistics: the ranked and the sorting paths gave different numbers");
        std::process::exit(1);
    }
}
