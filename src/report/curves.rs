//! Learning curves (the paper's pick-and-place figure): success rate over env steps for chosen
//! (state, action) combinations, the mean over seeds with its 95 % bootstrap band; on task
//! pickplace the paper's own curves are drawn dashed beside ours. PNG, SVG, and the points as CSV.

use std::collections::BTreeMap;
use std::fmt::{self, Write};
use std::fs;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::{anyhow, Context, Result};
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::font::font_ready;
use super::reference::{paper_curve, CURVES_RUNS, CURVES_TASK};
use super::stats::{mean, parallel_map, Bootstrap, Statistic};
use super::vocabulary::symbol;
use lierl_orientation::{ACTION_REPRESENTATION_NAMES as ACTION_REPRS, REPRESENTATION_NAMES as STATE_REPRS};

/// A state and an action representation, written `state/action` (or one name for both).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Combination {
    pub state: String,
    pub action: String,
}

impl Combination {
    pub fn same(repr: &str) -> Combination {
        Combination { state: repr.into(), action: repr.into() }
    }

    /// The paper's pick-and-place figure: tangent, matrix and quat_plus for state and action.
    pub fn paper_defaults() -> Vec<Combination> {
        ["tangent", "matrix", "quat_plus"].into_iter().map(Combination::same).collect()
    }

    /// "state m (tangent) → action SO(3) (matrix)": the pair, both named, as a legend reads it.
    fn label(&self) -> String {
        format!("state {} → action {}", symbol(&self.state), symbol(&self.action))
    }
}

/// A curve's points up to `x`, ended at `x` by linear interpolation where it goes on beyond.
fn cut_at(points: &[(f64, f64)], x: f64) -> Vec<(f64, f64)> {
    let mut kept: Vec<(f64, f64)> = points.iter().copied().take_while(|p| p.0 <= x).collect();
    if let (Some(&(x0, y0)), Some(&(x1, y1))) = (kept.last(), points.get(kept.len())) {
        if x1 > x0 && x0 < x {
            kept.push((x, y0 + (y1 - y0) * (x - x0) / (x1 - x0)));
        }
    }
    kept
}

impl fmt::Display for Combination {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.state, self.action)
    }
}

impl FromStr for Combination {
    type Err = UnknownCombination;

    fn from_str(s: &str) -> Result<Combination, UnknownCombination> {
        let (state, action) = s.split_once('/').unwrap_or((s, s));
        let (state, action) = (state.trim(), action.trim());
        let unknown = |axis: &'static str, name: &str, known: &'static [&'static str]| UnknownCombination { axis, name: name.into(), given: s.into(), known };
        if !STATE_REPRS.contains(&state) {
            return Err(unknown("state", state, &STATE_REPRS));
        }
        if !ACTION_REPRS.contains(&action) {
            return Err(unknown("action", action, &ACTION_REPRS));
        }
        Ok(Combination { state: state.into(), action: action.into() })
    }
}

/// A `--curves` entry naming a representation there is none of.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {axis} representation \"{name}\" in \"{given}\" (known: {known})", known = .known.join(", "))]
pub struct UnknownCombination {
    /// "state" or "action".
    pub axis: &'static str,
    pub name: String,
    pub given: String,
    pub known: &'static [&'static str],
}

/// One evaluation of one finished job.
#[derive(Debug, Clone)]
pub struct EvalPoint {
    pub task: String,
    pub state: String,
    pub action: String,
    pub env_steps: f64,
    pub success_rate: f64,
}

/// One point of a curve: the mean over seeds and its interval.
#[derive(Debug, Clone, Copy)]
pub struct CurvePoint {
    pub env_steps: f64,
    pub seeds: usize,
    pub mean: f64,
    pub ci: (f64, f64),
    /// The interquartile mean over seeds (rliable's aggregate) and its bootstrap interval.
    pub iqm: f64,
    pub iqm_ci: (f64, f64),
}

pub struct Curves {
    pub task: String,
    pub sweep: String,
    pub curves: Vec<(Combination, Vec<CurvePoint>)>,
    /// The paper's curves (pickplace only), per combination drawn.
    pub paper: Vec<(Combination, Vec<(f64, f64)>)>,
}

/// Okabe–Ito, colour-blind safe; the first three are the paper's blue, red and green.
pub(crate) const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(230, 159, 0),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
];

impl Curves {
    /// The curves of the chosen combinations that ran in `task`; None if none did.
    pub fn new(sweep: &str, task: &str, chosen: &[Combination], evals: &[EvalPoint], bootstrap: &Bootstrap) -> Option<Curves> {
        let mut curves = Vec::new();
        let mut paper = Vec::new();
        for combo in chosen {
            let mut by_step: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
            for e in evals.iter().filter(|e| e.task == task && e.state == combo.state && e.action == combo.action) {
                if e.success_rate.is_finite() {
                    by_step.entry(e.env_steps as u64).or_default().push(e.success_rate);
                }
            }
            if by_step.is_empty() {
                continue;
            }
            // Each point's bootstraps are seeded by its own label: the same numbers on any thread.
            let points = parallel_map(&by_step.into_iter().collect::<Vec<_>>(), |(steps, values)| {
                let label = format!("curve/{task}/{combo}/{steps}");
                Some(CurvePoint {
                    env_steps: *steps as f64,
                    seeds: values.len(),
                    mean: mean(values)?,
                    ci: bootstrap.interval(&[values], Statistic::MeanOfMeans, &label)?,
                    iqm: Statistic::PooledIqm.of(&[values])?,
                    iqm_ci: bootstrap.interval(&[values], Statistic::PooledIqm, &format!("{label}/iqm"))?,
                })
            })
            .into_iter()
            .flatten()
            .collect();
            if task == CURVES_TASK && combo.state == combo.action {
                if let Some(reference) = paper_curve(&combo.state) {
                    paper.push((combo.clone(), reference));
                }
            }
            curves.push((combo.clone(), points));
        }
        (!curves.is_empty()).then(|| Curves { task: task.into(), sweep: sweep.into(), curves, paper })
    }

    pub fn csv(&self) -> String {
        let mut csv = String::from("source,task,state_repr,action_repr,env_steps,seeds,mean,ci_low,ci_high,iqm,iqm_ci_low,iqm_ci_high\n");
        for (combo, points) in &self.curves {
            for p in points {
                let _ = writeln!(
                    csv,
                    "sweep,{},{},{},{},{},{},{},{},{},{},{}",
                    self.task, combo.state, combo.action, p.env_steps, p.seeds, p.mean, p.ci.0, p.ci.1, p.iqm, p.iqm_ci.0, p.iqm_ci.1
                );
            }
        }
        for (combo, points) in &self.paper {
            for (steps, rate) in points {
                let _ = writeln!(csv, "paper,{},{},{},{steps},{CURVES_RUNS},{rate},,,,,", self.task, combo.state, combo.action);
            }
        }
        csv
    }

    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>> {
        let stem = format!("curves_{}", self.task);
        let csv = dir.join(format!("{stem}.csv"));
        fs::write(&csv, self.csv()).with_context(|| format!("writing {}", csv.display()))?;
        let mut written = vec![csv];
        let figures: Vec<(bool, PathBuf)> = [(false, stem.clone()), (true, format!("curves_iqm_{}", self.task))]
            .into_iter()
            .flat_map(|(iqm, stem)| ["png", "svg"].map(|ext| (iqm, dir.join(format!("{stem}.{ext}")))))
            .collect();
        // Drawn side by side (a PNG, its filtering and compression mostly, is the costliest figure to write).
        let drawn = parallel_map(&figures, |(iqm, path)| {
            font_ready();
            let size = (900, 600);
            match path.extension().and_then(|e| e.to_str()) {
                Some("svg") => self.render(SVGBackend::new(path, size).into_drawing_area(), *iqm),
                _ => self.render(BitMapBackend::new(path, size).into_drawing_area(), *iqm),
            }
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))
        });
        for (done, (_, path)) in drawn.into_iter().zip(figures) {
            done?;
            written.push(path);
        }
        Ok(written)
    }

    /// The mean curves with their bands, or (`iqm`) the interquartile-mean curves with theirs.
    fn render<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>, iqm: bool) -> Result<(), Box<dyn std::error::Error + '_>>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let ours = self.curves.iter().flat_map(|(_, p)| p.iter().map(|p| p.env_steps)).fold(1.0, f64::max);
        let theirs = self.paper.iter().flat_map(|(_, p)| p.iter().map(|p| p.0)).fold(0.0, f64::max);
        // A sweep far shorter than the paper's (200k of 10M steps) would be a sliver at the left of the
        // paper's axis: the axis is the sweep's then, the paper's curves cut at its end, and the title
        // says both budgets.
        let cut = theirs > 5.0 * ours;
        let x_max = if cut { ours } else { ours.max(theirs) };
        let x_desc = match (self.paper.is_empty(), cut) {
            (true, _) => "env steps".to_string(),
            (false, false) => format!("env steps (this sweep: up to {ours:.0}; paper: up to {theirs:.0})"),
            (false, true) => format!("env steps (this sweep: up to {ours:.0}; the paper's curves, to {theirs:.0}, cut here)"),
        };
        let max_seeds = self.curves.iter().flat_map(|(_, p)| p.iter().map(|p| p.seeds)).max().unwrap_or(0);
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{} — task {}: success rate during training ({} over ≤{max_seeds} seeds, 95 % CI band)",
                    self.sweep,
                    self.task,
                    if iqm { "IQM" } else { "mean" }
                ),
                ("sans-serif", 18),
            )
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x_max, 0.0..1.0)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("success rate")
            .x_label_formatter(&|x| match x_max {
                m if m >= 1e6 => format!("{:.1}M", x / 1e6),
                m if m >= 1e4 => format!("{:.0}k", x / 1e3),
                _ => format!("{x:.0}"),
            })
            .label_style(("sans-serif", 14))
            .draw()?;
        for (i, (combo, points)) in self.curves.iter().enumerate() {
            let colour = PALETTE[i]; // at most PALETTE.len() curves: `lierl report --curves` refuses more
            let ci = |p: &CurvePoint| if iqm { p.iqm_ci } else { p.ci };
            let value = |p: &CurvePoint| if iqm { p.iqm } else { p.mean };
            let mut band: Vec<(f64, f64)> = points.iter().map(|p| (p.env_steps, ci(p).1)).collect();
            band.extend(points.iter().rev().map(|p| (p.env_steps, ci(p).0)));
            chart.draw_series(std::iter::once(Polygon::new(band, colour.mix(0.2).filled())))?;
            chart
                .draw_series(LineSeries::new(points.iter().map(|p| (p.env_steps, value(p))), colour.stroke_width(2)))?
                .label(format!("{} (this sweep)", combo.label()))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        }
        for (combo, points) in &self.paper {
            let i = self.curves.iter().position(|(c, _)| c == combo).unwrap_or(0);
            let colour = PALETTE[i];
            chart
                .draw_series(DashedLineSeries::new(cut_at(points, x_max), 6, 4, colour.stroke_width(2)))?
                .label(format!("{} (paper, mean of {CURVES_RUNS} runs)", combo.label()))
                .legend(move |(x, y)| DashedPathElement::new(vec![(x, y), (x + 20, y)], 4, 3, colour.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()?;
        root.present()?;
        Ok(())
    }
}


#[cfg(test)]
mod tests {
    #[test]
    fn a_curve_cut_at_the_axis_ends_there() {
        let points = [(0.0, 0.0), (100.0, 0.2), (1000.0, 0.8)];
        assert_eq!(super::cut_at(&points, 400.0), vec![(0.0, 0.0), (100.0, 0.2), (400.0, 0.4)]);
        assert_eq!(super::cut_at(&points, 1000.0), points.to_vec());
        assert_eq!(super::cut_at(&points, 2000.0), points.to_vec());
    }
}
