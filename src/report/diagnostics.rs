//! `lierl report --diagnostics`: the training diagnostics of each cell, from the jobs' `train.csv`
//! (one row per training call: critic and actor loss, mean Q, the actions' magnitude and saturation,
//! the gradient norms; docs/protocol.md), for looking at a run that does not learn.
//!
//! Per task: `diagnostics_<task>.csv`, each cell's mean over its seeds per training call (the seeds
//! that have the row), and `diagnostics/<task>_<state>_<action>.png/.svg`, a panel per diagnostic with
//! one line per seed. Jobs finished before the worker wrote train.csv have none and are counted.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;

use super::font::font_ready;
use super::panel::{steps_panel, PanelStyle};
use super::vocabulary::symbol;

/// The diagnostics train.csv holds (`contract::DIAGNOSTICS`, in its order), with their panels' titles.
pub const DIAGNOSTICS: [(&str, &str); crate::contract::DIAGNOSTICS.len()] = [
    ("critic_loss", "critic loss (TD)"),
    ("actor_loss", "actor loss (−Q)"),
    ("q_mean", "mean Q"),
    ("action_abs_mean", "mean |action|"),
    ("action_saturated", "saturated fraction (|a| ≥ 0.99)"),
    ("critic_grad_norm", "critic gradient norm"),
    ("actor_grad_norm", "actor gradient norm"),
];

type Cell = (String, String, String); // task, state, action
/// Per seed, its rows: env steps and each diagnostic (None where the row has no value).
type Runs = BTreeMap<u64, Vec<(f64, [Option<f64>; 7])>>;

/// Each finished job's train.csv by cell and seed; and how many finished jobs had none.
fn read(dirs: &[PathBuf]) -> (BTreeMap<Cell, Runs>, usize) {
    let mut cells: BTreeMap<Cell, Runs> = BTreeMap::new();
    let mut without = 0;
    for dir in dirs {
        let job: Option<serde_json::Value> = fs::read_to_string(dir.join("job.json")).ok().and_then(|t| serde_json::from_str(&t).ok());
        let (Some(job), Ok(text)) = (job, fs::read_to_string(dir.join("train.csv"))) else {
            without += 1;
            continue;
        };
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        let at = |name: &str| header.iter().position(|h| *h == name);
        let Some(steps) = at("env_steps") else {
            without += 1;
            continue;
        };
        let columns: Vec<Option<usize>> = DIAGNOSTICS.iter().map(|(name, _)| at(name)).collect();
        let rows: Vec<(f64, [Option<f64>; 7])> = lines
            .filter_map(|line| {
                let fields: Vec<&str> = line.split(',').collect();
                let x = fields.get(steps)?.parse::<f64>().ok()?;
                Some((x, std::array::from_fn(|k| columns[k].and_then(|c| fields.get(c)?.parse::<f64>().ok()).filter(|v| v.is_finite()))))
            })
            .collect();
        let text = |key: &str| job[key].as_str().unwrap_or("?").to_string();
        let cell = (text("task"), text("state_repr"), text("action_repr"));
        cells.entry(cell).or_default().insert(job["seed"].as_u64().unwrap_or(0), rows);
    }
    (cells, without)
}

/// Writes the diagnostics of the finished jobs `dirs` into `target`; returns the files and a note.
pub fn write(dirs: &[PathBuf], target: &Path) -> Result<(Vec<PathBuf>, Option<String>)> {
    let (cells, without) = read(dirs);
    let note = (without > 0).then(|| format!("--diagnostics: {without} finished job(s) have no train.csv (they ran before the worker wrote it)"));
    let mut files = Vec::new();
    if cells.is_empty() {
        return Ok((files, note));
    }
    let tasks: Vec<&String> = cells.keys().map(|c| &c.0).collect::<std::collections::BTreeSet<_>>().into_iter().collect();
    let figures = target.join("diagnostics");
    fs::create_dir_all(&figures).with_context(|| format!("creating {}", figures.display()))?;
    for task in tasks {
        let mut csv = String::from("task,state_repr,action_repr,env_steps,seeds");
        for (name, _) in DIAGNOSTICS {
            let _ = write!(csv, ",{name}");
        }
        csv.push('\n');
        for ((t, state, action), runs) in cells.iter().filter(|(c, _)| &c.0 == task) {
            // Per training call (by env steps), the mean over the seeds that have it.
            let mut by_step: BTreeMap<u64, Vec<&[Option<f64>; 7]>> = BTreeMap::new();
            for rows in runs.values() {
                for (x, values) in rows {
                    by_step.entry(*x as u64).or_default().push(values);
                }
            }
            for (x, rows) in &by_step {
                let _ = write!(csv, "{t},{state},{action},{x},{}", rows.len());
                for k in 0..DIAGNOSTICS.len() {
                    let values: Vec<f64> = rows.iter().filter_map(|r| r[k]).collect();
                    if values.is_empty() {
                        csv.push(',');
                    } else {
                        let _ = write!(csv, ",{}", values.iter().sum::<f64>() / values.len() as f64);
                    }
                }
                csv.push('\n');
            }
            for ext in ["png", "svg"] {
                let path = figures.join(format!("{t}_{state}_{action}.{ext}"));
                font_ready();
                let size = (960, 1000);
                let title = format!("{t} {} → {}: training diagnostics per training call, one line per seed ({})", symbol(state), symbol(action), runs.len());
                match ext {
                    "svg" => render(SVGBackend::new(&path, size).into_drawing_area(), &title, runs),
                    _ => render(BitMapBackend::new(&path, size).into_drawing_area(), &title, runs),
                }
                .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
                files.push(path);
            }
        }
        let path = target.join(format!("diagnostics_{task}.csv"));
        fs::write(&path, csv).with_context(|| format!("writing {}", path.display()))?;
        files.push(path);
    }
    // A cell an earlier report drew and this one did not (its jobs gone) is removed, nothing else.
    super::prune_stale(&figures, &files)?;
    Ok((files, note))
}

const COLOURS: [RGBColor; 6] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189), RGBColor(255, 127, 14), RGBColor(23, 190, 207)];

fn render<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, title: &str, runs: &Runs) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (head, body) = root.split_vertically(36);
    head.titled(title, ("sans-serif", 16))?;
    let x_max = runs.values().flatten().map(|r| r.0).fold(1.0, f64::max);
    for (k, panel) in body.split_evenly((4, 2)).into_iter().enumerate().take(DIAGNOSTICS.len()) {
        let values: Vec<f64> = runs.values().flatten().filter_map(|r| r.1[k]).collect();
        let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        let (lo, hi) = if lo.is_finite() { if hi > lo { (lo, hi) } else { (lo - 0.5, hi + 0.5) } } else { (0.0, 1.0) };
        let pad = (hi - lo) * 0.05;
        let style = PanelStyle { caption_size: 13, label_size: 10, ticks: (4, 4), label_areas: (30, 56) };
        let mut chart = steps_panel(&panel, DIAGNOSTICS[k].1, x_max, (lo - pad)..(hi + pad), "", Some(&|y| format!("{y:.3}")), &style)?;
        for (i, (seed, rows)) in runs.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let series = chart.draw_series(LineSeries::new(rows.iter().filter_map(|r| Some((r.0, r.1[k]?))), colour.stroke_width(1)))?;
            if k == 0 {
                series.label(format!("seed {seed}")).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], colour));
            }
        }
        if k == 0 {
            chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).label_font(("sans-serif", 10)).draw()?;
        }
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_panels_are_the_contracts_diagnostics_in_its_order() {
        let names: Vec<&str> = super::DIAGNOSTICS.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, crate::contract::DIAGNOSTICS);
    }
}
