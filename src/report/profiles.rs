//! The score-distribution statistics RL reviewers expect (Agarwal et al. 2021, rliable's formulas),
//! per action representation pooled over the states it ran with, for each of the heatmaps' metrics:
//!
//! - the performance profile: for every threshold τ on the metric's range, the fraction of runs
//!   scoring above τ — each state's cell weighs the same (the mean over cells of the per-cell
//!   fraction) — with a pointwise 95 % band from the bootstrap stratified by cell, every threshold
//!   read off the same resamples (so the band, like each resample's profile, never rises with τ);
//! - the optimality gap: the mean of max(0, best − score), best the upper end of the metric's range
//!   (1 for a success rate, 0 for the reward per step), with the same weighting and band;
//! - the seed-count note: from the spread between seeds of the cells (their pooled standard
//!   deviation), how many seeds per cell a two-sided 5 % test with 80 % power needs to detect a
//!   difference δ between two cells: n = 2 (z₀.₉₇₅ + z₀.₈)² σ² / δ².

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;

use super::aggregate::{action_name, Axis, Cells};
use super::curves::PALETTE;

const _: () = assert!(PALETTE.len() >= super::vocabulary::ACTION_ORDER.len(), "a colour per action representation");
use super::font::font_ready;
use super::vocabulary::{Metric, METRICS};
use super::stats::{parallel_map, Bootstrap, Statistic};
use super::vocabulary::symbol;

/// Thresholds per profile: the metric's range in 40 steps (0.25, 0.5 and 0.75 of it among them).
pub const THRESHOLDS: usize = 41;

/// z-quantiles of the seed-count note: two-sided 5 % and 80 % power.
const Z_ALPHA: f64 = 1.959_963_984_540_054;
const Z_POWER: f64 = 0.841_621_233_572_914_3;

fn thresholds(metric: &Metric) -> Vec<f64> {
    let (lo, hi) = metric.range;
    (0..THRESHOLDS).map(|i| lo + (hi - lo) * i as f64 / (THRESHOLDS - 1) as f64).collect()
}

/// One action representation's profile: (τ, fraction above τ, band). The bands are None where a cell
/// holds one run (`stats::resamplable`).
pub struct Profile {
    pub action: usize,
    pub cells: usize,
    pub runs: usize,
    pub points: Vec<(f64, f64, Option<(f64, f64)>)>,
    /// The optimality gap and its band.
    pub gap: (f64, Option<(f64, f64)>),
}

fn strata_of(cells: &Cells, task: &str, metric: usize, action: usize) -> Vec<Vec<f64>> {
    cells
        .values
        .iter()
        .filter(|((t, _, a), _)| t == task && *a == action)
        .map(|(_, (v, _))| v[metric].clone())
        .filter(|v| !v.is_empty())
        .collect()
}

pub fn profiles(cells: &Cells, task: &str, metric: usize, bootstrap: &Bootstrap) -> Vec<Profile> {
    let m = &METRICS[metric];
    parallel_map(&cells.present(task, Axis::Action), |&action| {
        let strata = strata_of(cells, task, metric, action);
        if strata.is_empty() {
            return None;
        }
        let taus = thresholds(m);
        let views: Vec<&[f64]> = strata.iter().map(|v| v.as_slice()).collect();
        let bands = bootstrap.profile_bands(&views, &taus, &format!("profile/{task}/{}/{}", action_name(action), m.column));
        let mut points = Vec::new();
        for (i, &tau) in taus.iter().enumerate() {
            let above: Vec<Vec<f64>> = strata.iter().map(|s| s.iter().map(|&x| f64::from(u8::from(x > tau))).collect()).collect();
            let views: Vec<&[f64]> = above.iter().map(|v| v.as_slice()).collect();
            let value = Statistic::MeanOfMeans.of(&views).expect("non-empty strata");
            points.push((tau, value, bands.as_ref().map(|b| b[i])));
        }
        let best = m.best();
        let gaps: Vec<Vec<f64>> = strata.iter().map(|s| s.iter().map(|&x| (m.oriented(best) - m.oriented(x)).max(0.0)).collect()).collect();
        let views: Vec<&[f64]> = gaps.iter().map(|v| v.as_slice()).collect();
        let label = format!("gap/{task}/{}/{}", action_name(action), m.column);
        let gap = (
            Statistic::MeanOfMeans.of(&views).expect("non-empty strata"),
            bootstrap.seed_interval(&views, Statistic::MeanOfMeans, &label),
        );
        Some(Profile { action, cells: strata.len(), runs: strata.iter().map(Vec::len).sum(), points, gap })
    })
    .into_iter()
    .flatten()
    .collect()
}

/// The pooled standard deviation between seeds over the cells with at least 2 seeds (the square root
/// of the cells' unbiased variances weighted by their degrees of freedom), and the cells it used.
pub fn pooled_sd(cells: &Cells, task: &str, metric: usize) -> Option<(f64, usize)> {
    let (mut ss, mut df, mut used) = (0.0, 0usize, 0usize);
    for ((t, _, _), (v, _)) in &cells.values {
        let x = &v[metric];
        if t != task || x.len() < 2 {
            continue;
        }
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        ss += x.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
        df += x.len() - 1;
        used += 1;
    }
    (df > 0).then(|| ((ss / df as f64).sqrt(), used))
}

/// Seeds per cell for a two-sided 5 % test with 80 % power to detect `delta` at spread `sd`.
pub fn seeds_needed(sd: f64, delta: f64) -> u64 {
    (2.0 * (Z_ALPHA + Z_POWER).powi(2) * sd * sd / (delta * delta)).ceil().max(2.0) as u64
}

/// The Markdown section of the summary for one task and metric.
pub fn markdown(cells: &Cells, task: &str, metric: usize, bootstrap: &Bootstrap) -> String {
    let m = &METRICS[metric];
    let mut md = String::new();
    let profiles = profiles(cells, task, metric, bootstrap);
    if !profiles.is_empty() {
        let best = m.best();
        let _ = writeln!(
            md,
            "Optimality gap (mean of max(0, {best} − score), lower is better; each state's cell weighs the same) and the \
             performance profile at three thresholds (fraction of runs above τ; the whole profile: \
             `profiles_{task}_{}.csv` and `.png`):\n",
            m.column
        );
        let picks: Vec<usize> = [0.25, 0.5, 0.75].iter().map(|q| (q * (THRESHOLDS - 1) as f64).round() as usize).collect();
        let taus: Vec<String> = picks.iter().map(|&i| format!("τ = {:.2}", profiles[0].points[i].0)).collect();
        let _ = writeln!(md, "| action | cells | runs | optimality gap [95 % CI] | {} |", taus.join(" | "));
        let _ = writeln!(md, "|---|---:|---:|---|{}", "---|".repeat(picks.len()));
        for p in &profiles {
            let at: Vec<String> = picks.iter().map(|&i| format!("{:.2}", p.points[i].1)).collect();
            let _ = writeln!(
                md,
                "| {} | {} | {} | {:.3} {} | {} |",
                action_name(p.action),
                p.cells,
                p.runs,
                p.gap.0,
                super::stats::interval_text(p.gap.1, 3),
                at.join(" | ")
            );
        }
        md.push('\n');
    }
    match pooled_sd(cells, task, metric) {
        Some((sd, used)) if sd > 0.0 => {
            let _ = writeln!(
                md,
                "Seeds needed: the spread between seeds within a cell is σ = {sd:.3} (pooled over {used} cells with ≥ 2 \
                 seeds); to detect a difference of 0.05 / 0.1 / 0.2 between two cells (two-sided 5 %, 80 % power) a cell \
                 needs about {} / {} / {} seeds.\n",
                seeds_needed(sd, 0.05),
                seeds_needed(sd, 0.1),
                seeds_needed(sd, 0.2)
            );
        }
        Some(_) => {
            let _ = writeln!(md, "Seeds needed: every cell's seeds agree exactly; no spread to size a seed count from.\n");
        }
        None => {
            let _ = writeln!(md, "Seeds needed: no cell has 2 seeds, so the spread between seeds is unknown.\n");
        }
    }
    md
}

/// The profiles of every metric of a task as CSV and figures (`profiles_<task>_<metric>.csv/png/svg`).
pub fn write(cells: &Cells, task: &str, sweep: &str, bootstrap: &Bootstrap, dir: &Path) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    for (metric, m) in METRICS.iter().enumerate() {
        let profiles = profiles(cells, task, metric, bootstrap);
        if profiles.is_empty() {
            continue;
        }
        let stem = format!("profiles_{task}_{}", m.column);
        let mut csv = String::from("task,action_repr,metric,threshold,fraction_above,ci_low,ci_high,cells,runs\n");
        for p in &profiles {
            for (tau, v, band) in &p.points {
                let (lo, hi) = band.map_or((String::new(), String::new()), |(lo, hi)| (lo.to_string(), hi.to_string()));
                let _ = writeln!(csv, "{task},{},{},{tau},{v},{lo},{hi},{},{}", action_name(p.action), m.column, p.cells, p.runs);
            }
        }
        let path = dir.join(format!("{stem}.csv"));
        fs::write(&path, csv).with_context(|| format!("writing {}", path.display()))?;
        written.push(path);
        // The PNG (its filtering and compression mostly, the costlier of the two) and the SVG, side by side.
        let drawn: Vec<Result<PathBuf>> = parallel_map(&["png", "svg"], |ext| {
            let path = dir.join(format!("{stem}.{ext}"));
            font_ready();
            let size = (800, 560);
            match *ext {
                "svg" => render(SVGBackend::new(&path, size).into_drawing_area(), &profiles, m, sweep, task),
                _ => render(BitMapBackend::new(&path, size).into_drawing_area(), &profiles, m, sweep, task),
            }
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
            Ok(path)
        });
        for path in drawn {
            written.push(path?);
        }
    }
    Ok(written)
}

fn render<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    profiles: &[Profile],
    m: &Metric,
    sweep: &str,
    task: &str,
) -> Result<(), Box<dyn std::error::Error + 'static>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{sweep} — task {task}: performance profile, {} (95 % band)", m.title), ("sans-serif", 16))
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(56)
        .build_cartesian_2d(m.range.0..m.range.1, 0.0..1.0)?;
    chart
        .configure_mesh()
        .x_desc(format!("threshold τ ({})", m.column))
        .y_desc("fraction of runs above τ")
        .label_style(("sans-serif", 13))
        .draw()?;
    for (i, p) in profiles.iter().enumerate() {
        let colour = PALETTE[i]; // a profile per action representation: the palette holds them all
        // A band only where every cell has two runs or more (none is drawn rather than a false one).
        if p.points.iter().all(|(_, _, b)| b.is_some()) {
            let mut band: Vec<(f64, f64)> = p.points.iter().map(|(t, _, b)| (*t, b.expect("checked").1)).collect();
            band.extend(p.points.iter().rev().map(|(t, _, b)| (*t, b.expect("checked").0)));
            chart.draw_series(std::iter::once(Polygon::new(band, colour.mix(0.15).filled())))?;
        }
        chart
            .draw_series(LineSeries::new(p.points.iter().map(|(t, v, _)| (*t, *v)), colour.stroke_width(2)))?
            .label(format!("{} ({} runs)", symbol(action_name(p.action)), p.runs))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_needed_follows_the_normal_approximation() {
        // σ = 0.2, δ = 0.1: 2 · 2.8016² · 0.04 / 0.01 = 62.79 → 63
        assert_eq!(seeds_needed(0.2, 0.1), 63);
        assert_eq!(seeds_needed(0.0001, 0.5), 2);
    }
}
