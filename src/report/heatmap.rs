//! Heatmaps of one metric over state × action representations (the paper's Fig. "results"):
//! rows are action representations (plus RM), columns state representations, every cell annotated
//! with its mean, 95 % Student-t interval and seed count, on a fixed colour scale with the colour-blind-safe
//! viridis map; a last column and row hold the marginals (per action over the states, per state
//! over the actions).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::colors::colormaps::ViridisRGB;

use super::aggregate::{Spread, Summary};
use super::font::font_ready;
use super::vocabulary::{symbol, Better, Metric, ACTION_ORDER, STATE_ORDER};

/// A cell's aggregate (None where every seed's value is missing) and how many jobs it holds.
type Cell = (Option<Summary>, usize);

pub struct Heatmap {
    sweep: String,
    task: String,
    metric: Metric,
    cells: BTreeMap<(String, String), Cell>,
    action_marginals: BTreeMap<String, Summary>,
    state_marginals: BTreeMap<String, Summary>,
}

const LEFT: i32 = 180;
const TOP: i32 = 70;
const CELL_W: i32 = 104;
const CELL_H: i32 = 84;
/// The gap between the grid and its marginals.
const GAP: i32 = 14;

/// Dark cells get white ink, light ones black.
fn ink(fill: RGBColor) -> RGBColor {
    let luminance = 0.299 * fill.0 as f64 + 0.587 * fill.1 as f64 + 0.114 * fill.2 as f64;
    if luminance < 128.0 { WHITE } else { BLACK }
}

impl Heatmap {
    pub fn new(sweep: &str, task: &str, metric: Metric) -> Heatmap {
        Heatmap {
            sweep: sweep.into(),
            task: task.into(),
            metric,
            cells: BTreeMap::new(),
            action_marginals: BTreeMap::new(),
            state_marginals: BTreeMap::new(),
        }
    }

    pub fn set(&mut self, state: &str, action: &str, summary: Option<Summary>, jobs: usize) {
        self.cells.insert((state.into(), action.into()), (summary, jobs));
    }

    /// The marginal of an action representation over the states (the last column).
    pub fn set_action_marginal(&mut self, action: &str, summary: Summary) {
        self.action_marginals.insert(action.into(), summary);
    }

    /// The marginal of a state representation over the actions (the last row).
    pub fn set_state_marginal(&mut self, state: &str, summary: Summary) {
        self.state_marginals.insert(state.into(), summary);
    }

    fn axes(&self) -> (Vec<&'static str>, Vec<&'static str>) {
        let states = STATE_ORDER.iter().copied().filter(|s| self.cells.keys().any(|(st, _)| st == s)).collect();
        let actions = ACTION_ORDER.iter().copied().filter(|a| self.cells.keys().any(|(_, ac)| ac == a)).collect();
        (states, actions)
    }

    /// Write the figure; the format follows the extension (png or svg).
    pub fn draw(&self, path: &Path) -> Result<()> {
        font_ready();
        let (states, actions) = self.axes();
        let width = LEFT + (states.len() as i32 + 1) * CELL_W + GAP + 130;
        let height = TOP + (actions.len() as i32 + 1) * CELL_H + GAP + 128;
        let size = (width.max(720) as u32, height as u32);
        match path.extension().and_then(|e| e.to_str()) {
            Some("svg") => self.render(SVGBackend::new(path, size).into_drawing_area()),
            _ => self.render(BitMapBackend::new(path, size).into_drawing_area()),
        }
        .map_err(|e| anyhow!("drawing {}: {e}", path.display()))
    }

    fn colour(&self, v: f64) -> RGBColor {
        // The better end of the scale is the bright end of viridis.
        ViridisRGB::get_color_normalized(self.metric.goodness(v) as f32, 0.0, 1.0)
    }

    /// One annotated box: the mean, the interval, and a line under it (seeds, or cells for a marginal).
    fn draw_box<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
        (x, y): (i32, i32),
        summary: Option<&Summary>,
        note: &str,
    ) -> Result<(), Box<dyn std::error::Error + '_>>
    where
        DB::ErrorType: 'static,
    {
        let (fill, value, interval) = match summary {
            // One seed has no interval to show (a bootstrap of one value is [x, x]): say so.
            Some(s) if s.seeds == 1 => (self.colour(s.mean), format!("{:.2}", s.mean), "1 seed".to_string()),
            Some(s) if s.seeds == s.cells => (self.colour(s.mean), format!("{:.2}", s.mean), "1 seed per cell".to_string()),
            // The seeds alike: a success rate's interval over its pooled episodes (CP), else none.
            Some(Summary { mean, t: Some((lo, hi)), spread: Spread::Episodes, .. }) => (self.colour(*mean), format!("{mean:.2}"), format!("CP [{lo:.2}, {hi:.2}]")),
            Some(Summary { mean, spread: Spread::None, .. }) => (self.colour(*mean), format!("{mean:.2}"), "seeds alike".to_string()),
            Some(Summary { mean, t: Some((lo, hi)), .. }) => (self.colour(*mean), format!("{mean:.2}"), format!("[{lo:.2}, {hi:.2}]")),
            Some(s) => (self.colour(s.mean), format!("{:.2}", s.mean), format!("{} of {} cells: 1 seed", s.single_run_cells, s.cells)),
            None => (RGBColor(220, 220, 220), "–".to_string(), "missing".to_string()),
        };
        root.draw(&Rectangle::new([(x, y), (x + CELL_W - 2, y + CELL_H - 2)], fill.filled()))?;
        let ink = ink(fill);
        let centred = |size: u32| TextStyle::from(("sans-serif", size).into_font()).color(&ink).pos(Pos::new(HPos::Center, VPos::Center));
        let cx = x + CELL_W / 2;
        root.draw(&Text::new(value, (cx, y + CELL_H / 2 - 18), centred(19)))?;
        root.draw(&Text::new(interval, (cx, y + CELL_H / 2 + 5), centred(12)))?;
        root.draw(&Text::new(note.to_string(), (cx, y + CELL_H / 2 + 23), centred(12)))?;
        Ok(())
    }

    fn render<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>) -> Result<(), Box<dyn std::error::Error + '_>>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let (states, actions) = self.axes();
        let max_seeds = self.cells.values().map(|(_, n)| *n).max().unwrap_or(0);
        let title = TextStyle::from(("sans-serif", 20).into_font()).color(&BLACK);
        root.draw(&Text::new(format!("{} — task {}: {}", self.sweep, self.task, self.metric.title), (20, 20), title))?;
        let label = TextStyle::from(("sans-serif", 15).into_font()).color(&BLACK).pos(Pos::new(HPos::Center, VPos::Center));
        let row_label = TextStyle::from(("sans-serif", 15).into_font()).color(&BLACK).pos(Pos::new(HPos::Right, VPos::Center));
        let marginal_x = LEFT + states.len() as i32 * CELL_W + GAP;
        let marginal_y = TOP + actions.len() as i32 * CELL_H + GAP;
        for (r, action) in actions.iter().enumerate() {
            let y = TOP + r as i32 * CELL_H;
            root.draw(&Text::new(symbol(action).to_string(), (LEFT - 10, y + CELL_H / 2), row_label.clone()))?;
            for (c, state) in states.iter().enumerate() {
                let x = LEFT + c as i32 * CELL_W;
                let (summary, n) = match self.cells.get(&(state.to_string(), action.to_string())) {
                    Some((summary, n)) => (summary.as_ref(), *n),
                    None => (None, 0),
                };
                let note = if n == 0 { "no run".to_string() } else { format!("n={n}{}", if n < max_seeds { "*" } else { "" }) };
                self.draw_box(&root, (x, y), summary, &note)?;
            }
            if let Some(m) = self.action_marginals.get(*action) {
                self.draw_box(&root, (marginal_x, y), Some(m), &format!("{} states", m.cells))?;
            }
        }
        if !self.state_marginals.is_empty() {
            root.draw(&Text::new("all actions".to_string(), (LEFT - 10, marginal_y + CELL_H / 2), row_label.clone()))?;
            for (c, state) in states.iter().enumerate() {
                if let Some(m) = self.state_marginals.get(*state) {
                    let x = LEFT + c as i32 * CELL_W;
                    self.draw_box(&root, (x, marginal_y), Some(m), &format!("{} actions", m.cells))?;
                }
            }
        }
        let bottom = marginal_y + if self.state_marginals.is_empty() { 0 } else { CELL_H };
        for (c, state) in states.iter().enumerate() {
            let x = LEFT + c as i32 * CELL_W + CELL_W / 2;
            root.draw(&Text::new(symbol(state).to_string(), (x, bottom + 16), label.clone()))?;
        }
        if !self.action_marginals.is_empty() {
            root.draw(&Text::new("all states".to_string(), (marginal_x + CELL_W / 2, bottom + 16), label.clone()))?;
        }
        root.draw(&Text::new(
            "state representation".to_string(),
            (LEFT + states.len() as i32 * CELL_W / 2, bottom + 42),
            label.clone(),
        ))?;
        let vertical = TextStyle::from(("sans-serif", 15).into_font().transform(FontTransform::Rotate270))
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Center));
        root.draw(&Text::new("action representation".to_string(), (28, TOP + actions.len() as i32 * CELL_H / 2), vertical))?;
        root.draw(&Text::new(
            "cells: mean over seeds, [95 % t interval], n = seeds (* fewer than the fullest cell); grey: missing".to_string(),
            (20, bottom + 66),
            TextStyle::from(("sans-serif", 13).into_font()).color(&BLACK),
        ))?;
        let marginals = if self.action_marginals.is_empty() && self.state_marginals.is_empty() {
            "no marginals: a diagonal (each state ran with one action only), so a marginal would repeat its cell"
        } else {
            "last row and column: marginals (mean of the cells' means, Welch's t interval over the cells)"
        };
        root.draw(&Text::new(marginals.to_string(), (20, bottom + 84), TextStyle::from(("sans-serif", 13).into_font()).color(&BLACK)))?;
        root.draw(&Text::new(
            "where the seeds scored alike: CP [Clopper–Pearson interval of their pooled evaluation episodes], else \"seeds alike\"".to_string(),
            (20, bottom + 102),
            TextStyle::from(("sans-serif", 13).into_font()).color(&BLACK),
        ))?;
        // Colour bar, on the metric's fixed range.
        let (lo, hi) = self.metric.range;
        let bar_x = marginal_x + if self.action_marginals.is_empty() { 0 } else { CELL_W } + 24;
        let bar_h = actions.len().max(1) as i32 * CELL_H;
        for i in 0..bar_h {
            let t = 1.0 - i as f32 / bar_h as f32;
            let t = if self.metric.better == Better::Higher { t } else { 1.0 - t };
            let colour = ViridisRGB::get_color_normalized(t, 0.0, 1.0);
            root.draw(&Rectangle::new([(bar_x, TOP + i), (bar_x + 20, TOP + i + 1)], colour.filled()))?;
        }
        let tick = TextStyle::from(("sans-serif", 13).into_font()).color(&BLACK).pos(Pos::new(HPos::Left, VPos::Center));
        for k in 0..=4 {
            let v = hi - (hi - lo) * k as f64 / 4.0;
            let y = TOP + bar_h * k / 4;
            root.draw(&Text::new(format!("{v:.2}"), (bar_x + 26, y), tick.clone()))?;
        }
        root.present()?;
        Ok(())
    }
}
